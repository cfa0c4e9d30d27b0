"""have.executor: same results for every backend and worker count, stable seeds, clear errors."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from have.config import ConfigError, parse
from have.executor import ExecutorConfig, TaskError, derive_seed, map_tasks, run_tasks, seed_sequence

TESTS_DIR = str(Path(__file__).resolve().parent)


# Module-level task functions: workers import this module (spawn / Ray) to unpickle them.

def noisy_square(x: int) -> tuple[int, float]:
    """A pure function whose result depends on a seed derived from the item, not on the worker."""
    rng = np.random.default_rng(derive_seed(1234, "noisy_square", x))
    return x * x, float(rng.normal())


def fail_on_three(x: int) -> int:
    if x == 3:
        raise ValueError(f"bad item {x}")
    return x


def seed_of(key: tuple) -> int:
    return derive_seed(*key)


def thread_info(_: int) -> tuple[str | None, int]:
    import torch  # imported by the task, after the pool started: the per-task pin must still apply

    return os.environ.get("OMP_NUM_THREADS"), torch.get_num_threads()


ITEMS = list(range(7))
SERIAL = [noisy_square(x) for x in ITEMS]


@pytest.mark.parametrize("workers", [0, 1, 2])
def test_map_equals_serial_map(workers: int) -> None:
    cfg = ExecutorConfig(workers=workers)
    assert map_tasks(noisy_square, ITEMS, cfg, progress=False) == SERIAL
    # run_tasks yields every index exactly once, each with its own item's result.
    pairs = list(run_tasks(noisy_square, ITEMS, cfg, progress=False))
    assert sorted(i for i, _ in pairs) == ITEMS
    assert all(r == SERIAL[i] for i, r in pairs)


def test_empty_items() -> None:
    assert map_tasks(noisy_square, [], ExecutorConfig(workers=2), progress=False) == []


KEYS = [(7, "obj_a", 0), (7, "obj_a", 1), (7, "obj_b", 0), (7, 0), (7, "0"), (7, 1, 2), (7, 12), (8, "obj_a", 0)]


def test_derived_seeds_independent_of_order_workers_and_process() -> None:
    here = [derive_seed(*k) for k in KEYS]
    assert len(set(here)) == len(KEYS)  # distinct keys (also 0 vs "0", (1, 2) vs (12,)) -> distinct seeds
    assert [derive_seed(*k) for k in reversed(KEYS)] == here[::-1]  # order of derivation is irrelevant
    # Computed inside worker processes, in whatever order they pick items up.
    assert map_tasks(seed_of, KEYS, ExecutorConfig(workers=2), progress=False) == here
    # A fresh interpreter with another string-hash salt (Python's hash() would differ here).
    code = ("from have.executor import derive_seed; import json, sys; "
            f"print(json.dumps([derive_seed(*k) for k in {KEYS!r}]))")
    env = {**os.environ, "PYTHONHASHSEED": "987"}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    assert json.loads(out.stdout) == here


def test_derive_seed_golden_value_and_range() -> None:
    # Pinned: a change to the derivation would silently change every dataset made from a seed.
    assert derive_seed(0, "a", 1) == 5533333157419475376
    assert all(0 <= derive_seed(5, i) < 2**63 for i in range(50))
    assert all(0 <= derive_seed(5, i, bits=32) < 2**32 for i in range(50))
    ss = seed_sequence(5, "x", 3)
    assert isinstance(ss, np.random.SeedSequence)
    assert np.random.default_rng(seed_sequence(5, "x", 3)).integers(1 << 30) == np.random.default_rng(ss).integers(1 << 30)
    with pytest.raises(TypeError):
        derive_seed(5, 1.5)  # type: ignore[arg-type]
    with pytest.raises(ValueError):
        derive_seed(-1, 0)


@pytest.mark.parametrize("workers", [0, 2])
def test_worker_exception_names_item_index(workers: int) -> None:
    with pytest.raises(TaskError) as info:
        map_tasks(fail_on_three, ITEMS, ExecutorConfig(workers=workers), desc="unit", progress=False)
    err = info.value
    assert err.index == 3
    assert "unit: item 3 failed: ValueError: bad item 3" in str(err)
    # The original traceback text, from where it was raised.
    assert "fail_on_three" in err.remote_traceback and "raise ValueError" in err.remote_traceback


def test_lambda_is_rejected_before_any_work() -> None:
    with pytest.raises(TypeError, match="picklable"):
        map_tasks(lambda x: x, ITEMS, ExecutorConfig(workers=0), progress=False)


def test_threads_per_worker_pinned_in_workers_and_restored_in_parent() -> None:
    import torch

    before = torch.get_num_threads()
    out = map_tasks(thread_info, [0, 1], ExecutorConfig(workers=2, threads_per_worker=1), progress=False)
    assert out == [("1", 1), ("1", 1)]
    serial = map_tasks(thread_info, [0], ExecutorConfig(workers=0, threads_per_worker=1), progress=False)
    assert serial[0][1] == 1
    assert torch.get_num_threads() == before  # the serial mode gives the caller its thread count back


def test_parent_thread_env_restored() -> None:
    before = {k: os.environ.get(k) for k in ("OMP_NUM_THREADS", "MKL_NUM_THREADS")}
    map_tasks(noisy_square, [1, 2], ExecutorConfig(workers=2, threads_per_worker=1), progress=False)
    assert {k: os.environ.get(k) for k in before} == before


def test_config_parses_from_yaml_and_rejects_bad_values() -> None:
    cfg = parse(ExecutorConfig, {"backend": "ray", "workers": 2, "ray_address": "", "num_cpus": 1,
                                 "threads_per_worker": 1})
    assert cfg == ExecutorConfig(backend="ray", workers=2, num_cpus=1.0)
    with pytest.raises(ConfigError, match="backend"):
        parse(ExecutorConfig, {"backend": "dask"})
    with pytest.raises(ValueError, match="threads_per_worker"):
        ExecutorConfig(threads_per_worker=0)
    with pytest.raises(ValueError, match="workers"):
        ExecutorConfig(workers=-1)


def test_ray_backend_matches_local(monkeypatch: pytest.MonkeyPatch) -> None:
    ray = pytest.importorskip("ray")
    # Ray workers import this test module to unpickle the task functions: make it importable there.
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([TESTS_DIR, os.environ.get("PYTHONPATH", "")]))
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    try:
        cfg = ExecutorConfig(backend="ray", num_cpus=1)
        assert map_tasks(noisy_square, ITEMS, cfg, progress=False) == SERIAL
        assert map_tasks(seed_of, KEYS, cfg, progress=False) == [derive_seed(*k) for k in KEYS]
        with pytest.raises(TaskError) as info:
            map_tasks(fail_on_three, ITEMS, cfg, progress=False)
        assert info.value.index == 3 and "bad item 3" in str(info.value)
        assert "fail_on_three" in info.value.remote_traceback
    finally:
        if started:
            ray.shutdown()
