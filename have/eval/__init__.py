"""Closed-loop evaluation: policies (have.eval.interface, have.eval.policies), episodes and
their parallel runs (have.eval.rollout), metrics (have.eval.metrics) and analyses."""
