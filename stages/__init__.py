"""The DVC stages, one module each, run as ``python -m stages.<name>`` from the repository root so
that a stage imports the ``have`` package of the checkout it runs in (not whichever one is installed)."""
