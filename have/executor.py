"""One interface for "run a pure function over a list of work items, in parallel, deterministically".

Every parallel stage (rollouts, dataset shards, evaluation) goes through :func:`run_tasks` /
:func:`map_tasks` (docs/method.md, "Running at scale"). Two backends share one contract:

* ``local`` (default): a :class:`concurrent.futures.ProcessPoolExecutor` on this machine, or a plain
  in-process loop when ``workers <= 1`` (for debugging: breakpoints work, items are not pickled;
  a failure is the same :class:`TaskError`, with the original exception chained).
* ``ray``: one Ray task per item, on a local Ray or a cluster (``ray.init(address=...)``).

Contract, whatever the backend and worker count:

* ``fn`` is a module-level (picklable) function of one item; items are picklable. ``fn`` must be
  pure: anything random comes from a seed carried by the item (use :func:`derive_seed` with the
  stage seed and the item's stable keys), never from worker-local state, so results do not depend
  on which worker ran an item or in which order.
* :func:`run_tasks` yields ``(index, result)`` as items finish (completion order varies; the index
  tells the caller which item it is, e.g. to write per-item outputs at once); :func:`map_tasks`
  returns the results in input order.
* A failing item raises :class:`TaskError` in the caller naming the item index, with the worker's
  original traceback text; remaining work is cancelled.
* Each worker runs with ``threads_per_worker`` torch/BLAS threads, so that workers x threads does
  not oversubscribe the cores (docs/method.md, "Running at scale").

Why the ``spawn`` start method (not ``fork`` / ``forkserver``): a forked child inherits the parent's
threads' locks (torch's and OpenBLAS' thread pools, tqdm's monitor thread) and any PyBullet/GL
connection, which can deadlock or corrupt; ``forkserver`` avoids that too, but its server process is
started once per interpreter with the ``sys.path``/environment of that moment and is shared by all
later pools, so the thread-count environment we set per pool would not reach it. ``spawn`` gives
every worker a fresh interpreter that inherits the environment at pool creation, behaves the same
on Linux and macOS, and costs one interpreter start (~1-2 s with torch) per worker per pool, which
is negligible next to the minutes a shard or rollout batch takes.
"""

from __future__ import annotations

import concurrent.futures as cf
import hashlib
import logging
import multiprocessing as mp
import os
import pickle
import sys
import traceback
import warnings
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Callable, Iterator, Literal, Sequence, TypeVar

T = TypeVar("T")
R = TypeVar("R")

log = logging.getLogger(__name__)

# Environment variables read by the BLAS / OpenMP runtimes when they start (numpy's OpenBLAS at
# import, torch's OpenMP pool at first use). They must be set before those libraries load.
_THREAD_ENV_VARS = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS",
                    "NUMEXPR_NUM_THREADS", "VECLIB_MAXIMUM_THREADS")


@dataclass(frozen=True)
class ExecutorConfig:
    """How a stage runs its work items (params.yaml ``executor:`` section of a stage)."""

    backend: Literal["local", "ray"] = "local"  # "local": process pool on this machine; "ray": Ray tasks
    workers: int = 1  # local backend: worker processes; 0 or 1 = serial, in-process (debugging)
    ray_address: str = ""  # ray backend: cluster address; "" = $RAY_ADDRESS, else start a local Ray
    num_cpus: float = 1.0  # ray backend: CPUs reserved per task (Ray's scheduling unit)
    threads_per_worker: int = 1  # torch/BLAS threads inside each worker: keep workers x threads <= cores

    def __post_init__(self) -> None:
        # Validated here (not only by have.config) so that configs built in code fail early too.
        if self.backend not in ("local", "ray"):
            raise ValueError(f"executor config: backend must be 'local' or 'ray', got {self.backend!r}")
        if isinstance(self.workers, bool) or not isinstance(self.workers, int) or self.workers < 0:
            raise ValueError(f"executor config: workers must be an int >= 0, got {self.workers!r}")
        if not isinstance(self.ray_address, str):
            raise ValueError(f"executor config: ray_address must be a string, got {self.ray_address!r}")
        if isinstance(self.num_cpus, bool) or not isinstance(self.num_cpus, (int, float)) or self.num_cpus <= 0:
            raise ValueError(f"executor config: num_cpus must be a number > 0, got {self.num_cpus!r}")
        if (isinstance(self.threads_per_worker, bool) or not isinstance(self.threads_per_worker, int)
                or self.threads_per_worker < 1):
            raise ValueError(
                f"executor config: threads_per_worker must be an int >= 1, got {self.threads_per_worker!r}")


class TaskError(RuntimeError):
    """A work item failed; carries its index and the worker's traceback text."""

    def __init__(self, index: int, desc: str, summary: str, remote_traceback: str) -> None:
        self.index = index
        self.summary = summary
        self.remote_traceback = remote_traceback
        super().__init__(f"{desc}: item {index} failed: {summary}\n"
                         f"--- traceback in the worker ---\n{remote_traceback.rstrip()}")

    def __reduce__(self):  # picklable, so that callers can pass it on (e.g. from a nested pool)
        return (_rebuild_task_error, (self.index, str(self), self.summary, self.remote_traceback))


def _rebuild_task_error(index: int, message: str, summary: str, tb: str) -> TaskError:
    err = TaskError.__new__(TaskError)
    RuntimeError.__init__(err, message)
    err.index, err.summary, err.remote_traceback = index, summary, tb
    return err


# --------------------------------------------------------------------------------------------
# seeds
# --------------------------------------------------------------------------------------------

_KEY_INT, _KEY_STR = 0, 1  # type tags: make the key encoding unambiguous (0 vs "0", (1, 2) vs (12,))


def _key_words(key: int | str) -> list[int]:
    """Encode one key as uint32 words, prefix-free: [tag, fixed-length payload]."""
    if isinstance(key, str):
        # A stable digest, never Python's hash() (salted per process by PYTHONHASHSEED).
        digest = hashlib.blake2b(key.encode("utf-8"), digest_size=16).digest()
        return [_KEY_STR, *(int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4))]
    if isinstance(key, bool) or not hasattr(key, "__index__"):
        raise TypeError(f"seed keys must be ints or strings, got {key!r} ({type(key).__name__})")
    k = int(key)  # accepts numpy integers
    if not 0 <= k < 2**64:
        raise ValueError(f"integer seed keys must be in [0, 2**64), got {k}")
    return [_KEY_INT, k & 0xFFFFFFFF, k >> 32]


def seed_sequence(root_seed: int, *keys: int | str) -> "np.random.SeedSequence":  # noqa: F821
    """The :class:`numpy.random.SeedSequence` of one work item: the stage seed plus stable keys.

    Keys identify the item (object id, split, episode number, "history", ...), never its position
    in a worker's queue, so the stream does not depend on worker count or order. Different key
    tuples give independent streams; equal ones give equal streams in every process.
    """
    import numpy as np  # lazy: keeps `import have.executor` light in freshly spawned workers

    if isinstance(root_seed, bool) or not hasattr(root_seed, "__index__") or int(root_seed) < 0:
        raise ValueError(f"root seed must be an int >= 0, got {root_seed!r}")
    words = [w for key in keys for w in _key_words(key)]
    # SeedSequence pads the entropy to its pool size when a spawn key is present, so the root seed
    # and the keys can never be confused with each other.
    return np.random.SeedSequence(entropy=int(root_seed), spawn_key=tuple(words))


def derive_seed(root_seed: int, *keys: int | str, bits: int = 63) -> int:
    """An integer seed for one work item (see :func:`seed_sequence`), in ``[0, 2**bits)``.

    63 bits by default: fits a signed int64 (HDF5/JSON attributes, ``torch.manual_seed``); pass
    ``bits=32`` for APIs that want 32-bit seeds (legacy ``np.random.seed``, PyBullet).
    """
    if not 1 <= bits <= 64:
        raise ValueError(f"bits must be in [1, 64], got {bits}")
    state = seed_sequence(root_seed, *keys).generate_state(2, dtype="uint32")
    value = int(state[0]) | (int(state[1]) << 32)
    return value >> (64 - bits)


# --------------------------------------------------------------------------------------------
# worker side
# --------------------------------------------------------------------------------------------


@dataclass
class _Failure:
    """What a worker sends back instead of raising: exceptions may not pickle, text always does."""

    summary: str  # "ValueError: bad item"
    traceback: str  # formatted traceback, from the worker


def _set_thread_env(threads: int) -> None:
    for var in _THREAD_ENV_VARS:
        os.environ[var] = str(threads)


def _apply_torch_threads(threads: int) -> None:
    # Only if torch is already loaded: importing it (~1 s, ~300 MB) just to set a number would tax
    # workers that never use it; a later import of torch reads OMP_NUM_THREADS, set above.
    torch = sys.modules.get("torch")
    if torch is not None and torch.get_num_threads() != threads:
        torch.set_num_threads(threads)


def _init_worker(threads: int) -> None:
    """Process-pool initializer: pin torch/BLAS threads in this worker."""
    _set_thread_env(threads)
    _apply_torch_threads(threads)


def _call(fn: Callable[[Any], Any], item: Any, threads: int) -> Any:
    """Run one item in a worker; a failure comes back as :class:`_Failure` (never raised)."""
    _apply_torch_threads(threads)  # cheap; catches torch imported by an earlier item or by fn
    try:
        return fn(item)
    except Exception as e:  # noqa: BLE001 - any failure of fn is reported, with its traceback
        return _Failure(f"{type(e).__name__}: {e}", traceback.format_exc())


def _ray_call(fn: Callable[[Any], Any], item: Any, threads: int) -> Any:
    """Ray task body: Ray starts its workers itself, so threads are pinned per task."""
    _set_thread_env(threads)
    return _call(fn, item, threads)


# --------------------------------------------------------------------------------------------
# driver side
# --------------------------------------------------------------------------------------------


def _check_picklable(fn: Callable) -> None:
    try:
        pickle.dumps(fn)
    except Exception as e:  # noqa: BLE001 - any pickling failure means the same thing
        raise TypeError(f"fn must be a picklable module-level function (no lambda/closure), got {fn!r}: {e}") from e


def _usable_cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # macOS
        return os.cpu_count() or 1


@contextmanager
def _thread_env(threads: int) -> Iterator[None]:
    """Set the BLAS/OpenMP env in this process while a pool spawns, so workers start with it.

    A spawned worker imports numpy (and whatever the main module imports) before the pool
    initializer runs, and OpenBLAS sizes its thread pool at import: the variables must already
    be in the environment the worker inherits. The parent's own runtimes are already initialised,
    so this does not change its thread counts; the old values are restored afterwards.
    """
    old = {var: os.environ.get(var) for var in _THREAD_ENV_VARS}
    _set_thread_env(threads)
    try:
        yield
    finally:
        for var, value in old.items():
            if value is None:
                os.environ.pop(var, None)
            else:
                os.environ[var] = value


def _progress(total: int, desc: str, enabled: bool):
    from tqdm.auto import tqdm

    return tqdm(total=total, desc=desc, disable=not enabled, dynamic_ncols=True)


def _unwrap(index: int, result: Any, desc: str) -> Any:
    if isinstance(result, _Failure):
        raise TaskError(index, desc, result.summary, result.traceback)
    return result


def run_tasks(fn: Callable[[T], R], items: Sequence[T], cfg: ExecutorConfig, desc: str = "tasks",
              progress: bool = True) -> Iterator[tuple[int, R]]:
    """Run ``fn(item)`` for every item; yield ``(index, result)`` as items finish.

    Completion order depends on the backend and timing; results do not (``fn`` is pure). Stop
    iterating early (or let a :class:`TaskError` propagate) and pending work is cancelled.
    ``fn`` is checked for picklability here, before any work starts, in every mode (so a lambda
    fails in the serial debugging mode too, not only later on the cluster).
    """
    items = list(items)
    _check_picklable(fn)
    if not items:
        return iter(())
    if cfg.backend == "ray":
        return _run_ray(fn, items, cfg, desc, progress)
    if cfg.workers <= 1:
        return _run_serial(fn, items, cfg, desc, progress)
    return _run_pool(fn, items, cfg, desc, progress)


def map_tasks(fn: Callable[[T], R], items: Sequence[T], cfg: ExecutorConfig, desc: str = "tasks",
              progress: bool = True) -> list[R]:
    """``[fn(item) for item in items]``, in input order, run by :func:`run_tasks`."""
    items = list(items)
    out: list[Any] = [None] * len(items)
    for index, result in run_tasks(fn, items, cfg, desc=desc, progress=progress):
        out[index] = result
    return out


def _run_serial(fn, items, cfg, desc, progress):
    torch = sys.modules.get("torch")
    old_threads = torch.get_num_threads() if torch is not None else None
    try:
        with _progress(len(items), desc, progress) as bar:
            for index, item in enumerate(items):
                _apply_torch_threads(cfg.threads_per_worker)
                try:
                    result = fn(item)
                except Exception as e:
                    # Same error as the pool, and the original chained: a post-mortem debugger
                    # (pytest --pdb, %debug) lands in fn's frames.
                    raise TaskError(index, desc, f"{type(e).__name__}: {e}", traceback.format_exc()) from e
                bar.update(1)
                yield index, result
    finally:
        torch = sys.modules.get("torch")
        if torch is not None and old_threads is not None:
            torch.set_num_threads(old_threads)  # give the caller its own thread count back


def _warn_oversubscription(total_threads: int, what: str) -> None:
    cores = _usable_cores()
    if total_threads > cores:
        warnings.warn(f"{what} = {total_threads} threads on {cores} cores: workers will compete for CPU "
                      "(lower workers or threads_per_worker)", RuntimeWarning, stacklevel=4)


def _run_pool(fn, items, cfg, desc, progress):
    workers = min(cfg.workers, len(items))
    _warn_oversubscription(workers * cfg.threads_per_worker, f"{workers} workers x {cfg.threads_per_worker}")
    ctx = mp.get_context("spawn")  # why spawn: see the module docstring
    with _thread_env(cfg.threads_per_worker):
        pool = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_init_worker,
                                      initargs=(cfg.threads_per_worker,))
        try:
            futures = {pool.submit(_call, fn, item, cfg.threads_per_worker): i for i, item in enumerate(items)}
            with _progress(len(items), desc, progress) as bar:
                for fut in cf.as_completed(futures):
                    index = futures[fut]
                    try:
                        result = fut.result()
                    except cf.process.BrokenProcessPool as e:
                        # The worker died (segfault, OOM kill): no Python traceback exists.
                        lost = sorted(futures[f] for f in futures if f.done() and not f.cancelled()
                                      and isinstance(f.exception(), cf.process.BrokenProcessPool))
                        raise TaskError(index, desc, f"a worker process died ({e}); the item that killed it "
                                        f"is among the unfinished items {lost[:20]}{' ...' if len(lost) > 20 else ''}",
                                        "".join(traceback.format_exception(e))) from e
                    except Exception as e:  # noqa: BLE001 - e.g. an unpicklable result
                        raise TaskError(index, desc, f"{type(e).__name__}: {e}",
                                        "".join(traceback.format_exception(e))) from e
                    result = _unwrap(index, result, desc)
                    bar.update(1)
                    yield index, result
        finally:
            # Also reached when the caller stops iterating or a TaskError propagates.
            pool.shutdown(wait=True, cancel_futures=True)


def _import_ray():
    try:
        import ray
    except ImportError as e:
        raise ImportError("executor backend 'ray' needs Ray, an optional extra: pip install 'have[ray]' "
                          "(or set executor.backend: local)") from e
    return ray


def _ensure_ray(cfg: ExecutorConfig):
    ray = _import_ray()
    if not ray.is_initialized():
        address = cfg.ray_address or os.environ.get("RAY_ADDRESS") or None
        if address is None:
            # A local Ray on this machine; the dashboard is skipped (slow start, a port, no use here).
            ray.init(include_dashboard=False, log_to_driver=True)
        else:
            ray.init(address=address, log_to_driver=True)
        log.info("ray initialised: %s", ray.cluster_resources())
    return ray


def _run_ray(fn, items, cfg, desc, progress):
    ray = _ensure_ray(cfg)
    remote = ray.remote(_ray_call).options(num_cpus=cfg.num_cpus)
    fn_ref = ray.put(fn)  # shipped once, not once per task
    pending = {remote.remote(fn_ref, item, cfg.threads_per_worker): i for i, item in enumerate(items)}
    try:
        with _progress(len(items), desc, progress) as bar:
            while pending:
                ready, _ = ray.wait(list(pending), num_returns=1)
                ref = ready[0]
                index = pending.pop(ref)
                try:
                    result = ray.get(ref)
                except Exception as e:  # noqa: BLE001 - worker crash, node loss, unpicklable result
                    raise TaskError(index, desc, f"{type(e).__name__}: {e}",
                                    "".join(traceback.format_exception(e))) from e
                result = _unwrap(index, result, desc)
                bar.update(1)
                yield index, result
    finally:
        for ref in pending:  # early stop or failure: do not leave work running on the cluster
            ray.cancel(ref)
