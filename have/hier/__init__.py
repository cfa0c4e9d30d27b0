"""Hierarchical sub-goal verification on robosuite (paper App. "Generation-Verification for
Hierarchical Policy Learning"; docs/hierarchical.md).

Modules: :mod:`~have.hier.tasks` (Square D2, Nut Assembly D0, Threading D2), :mod:`~have.hier.objects`
(the Threading needle and tripod), :mod:`~have.hier.clouds` (point clouds from geom poses),
:mod:`~have.hier.scripted` (waypoint demos from simulator state), :mod:`~have.hier.demos` (the demo
HDF5 files and their sub-goals), :mod:`~have.hier.reach` (the goal-reaching low level). The sub-goal
models are :mod:`have.models.subgoal`, their training :mod:`have.train.hier_train`, the closed loop
:mod:`have.eval.hier_eval`.
"""
