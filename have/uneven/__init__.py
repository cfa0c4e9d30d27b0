"""Uneven-object pick-up (paper Sec. 6.2): objects with an unknown centre of mass, lifted by a spatula.

Modules: :mod:`~have.uneven.config` (params, no pybullet), :mod:`~have.uneven.objects` (shapes and
URDFs), :mod:`~have.uneven.assets` (the object sets and their index), :mod:`~have.uneven.env` (the
PyBullet scene), :mod:`~have.uneven.interval` (what the tilts seen so far say about the CoM, and the
verifier labels). See docs/uneven.md.
"""
