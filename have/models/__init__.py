"""Models: generators and baselines, the HAVE verifier and its ablations, action fields.

Kept import-light on purpose (no torch at package import): import the submodule you need, e.g.
``from have.models.verifier import VerifierConfig, build_verifier, load_verifier``.
"""
