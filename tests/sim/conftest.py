"""Fixtures for the environment tests: small hand-written URDFs (independent of the procedural
object generator) and an environment per test module."""

from __future__ import annotations

import pytest

from have.sim.articulated import ArticulatedEnv, EnvConfig
from have.sim.fixtures import write_cabinet


@pytest.fixture(scope="session")
def cabinet_upper(tmp_path_factory):
    """The same cabinet, but the door is closed at its UPPER limit and opens towards lower."""
    return write_cabinet(tmp_path_factory.mktemp("cabinet_upper"), closed_upper=True)


@pytest.fixture
def cfg():
    return EnvConfig(points=384, image_size=128)


@pytest.fixture
def env(cfg):
    with ArticulatedEnv(cfg) as e:
        yield e
