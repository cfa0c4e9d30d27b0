"""Closed-loop evaluation tests run torch on one thread: what the evaluation's workers do, and
the 2 cores are shared with the simulator."""

import pytest
import torch


@pytest.fixture(autouse=True)
def _one_thread():
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)
