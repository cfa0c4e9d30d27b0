"""Every closed-loop evaluation test runs torch on one thread (tests/conftest.py ``one_thread``),
as the evaluation's workers do."""

import pytest


@pytest.fixture(autouse=True)
def _one_thread(one_thread):
    yield
