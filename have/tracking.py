"""MLflow bookkeeping: one run per DVC stage, and tracking trouble never costs pipeline work.

The default store is ``sqlite:///<workspace>/mlflow.db`` with artifacts in ``<workspace>/mlruns``,
both absolute, so that a stage run by ``dvc exp run --temp`` or ``--queue`` (which DVC executes in a
copy under ``<workspace>/.dvc/tmp/exps/``) still lands in the workspace's store, where a plain
``mlflow ui`` started at the workspace root finds it. ``MLFLOW_TRACKING_URI`` overrides the store.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator

from have.parsing import flatten, to_dict

EXPERIMENT = "have"  # every stage logs into this one experiment (MLFLOW_EXPERIMENT_NAME overrides)
_EXPS_MARKER = (".dvc", "tmp", "exps")  # where DVC runs temporary and queued experiments


def workspace_root(start: str | Path | None = None) -> Path:
    """The DVC workspace a stage belongs to: nearest ancestor with ``dvc.yaml``, seen through
    DVC's temporary experiment copies (``<ws>/.dvc/tmp/exps/<name>/...`` -> ``<ws>``)."""
    here = Path(start or os.getcwd()).resolve()
    parts = here.parts
    for i in range(len(parts) - len(_EXPS_MARKER) + 1):
        if parts[i : i + len(_EXPS_MARKER)] == _EXPS_MARKER:
            return Path(*parts[:i])
    for d in (here, *here.parents):
        if (d / "dvc.yaml").exists():
            return d
    return here


def tracking_uri(root: Path | None = None) -> str:
    """``MLFLOW_TRACKING_URI`` if set, else the workspace's absolute sqlite store."""
    env = os.environ.get("MLFLOW_TRACKING_URI")
    if env:
        return env
    return f"sqlite:///{(root or workspace_root()) / 'mlflow.db'}"


def git_commit(cwd: Path | None = None) -> str | None:
    """HEAD of the git repository at `cwd`, or None outside git."""
    try:
        out = subprocess.run(
            ["git", "rev-parse", "HEAD"], cwd=cwd, capture_output=True, text=True, timeout=10, check=True
        )
        return out.stdout.strip() or None
    except (OSError, subprocess.SubprocessError):
        return None


class StageRun:
    """Logging handle of one stage. Every method is a no-op once tracking has failed."""

    def __init__(self, stage: str) -> None:
        self.stage = stage
        self.started = time.perf_counter()
        self.run_id: str | None = None
        self._client: Any = None
        self._warned = False

    # -- failure handling -------------------------------------------------------------------------
    def _disable(self, what: str, err: BaseException) -> None:
        self._client = None
        if not self._warned:
            self._warned = True
            print(
                f"WARNING [have.tracking] MLflow store {tracking_uri()!r} unavailable while {what} "
                f"({type(err).__name__}: {err}); stage '{self.stage}' goes on and writes its outputs "
                "without tracking.",
                file=sys.stderr,
                flush=True,
            )

    def _call(self, what: str, fn, *args, **kwargs) -> None:
        if self._client is None:
            return
        try:
            fn(*args, **kwargs)
        except Exception as err:  # tracking must never cost the pipeline its work
            self._disable(what, err)

    # -- public API -------------------------------------------------------------------------------
    @property
    def elapsed(self) -> float:
        """Seconds since the stage started (its wall time so far, for its metrics file)."""
        return time.perf_counter() - self.started

    @property
    def active(self) -> bool:
        """Whether runs are being recorded."""
        return self._client is not None

    def log_params(self, params: dict[str, Any]) -> None:
        """Log (already flat) params; MLflow takes at most 100 per request."""
        from mlflow.entities import Param

        items = [Param(k, str(v)[:6000]) for k, v in sorted(params.items())]
        for i in range(0, len(items), 100):
            self._call("logging params", self._client_call, "log_batch", params=items[i : i + 100])

    def log_metrics(self, metrics: dict[str, float], step: int = 0) -> None:
        """Log numeric metrics (non-numbers and NaN are skipped: MLflow rejects them)."""
        from mlflow.entities import Metric

        now = int(time.time() * 1000)
        items = [
            Metric(k, float(v), now, step)
            for k, v in sorted(flatten(metrics).items())
            if isinstance(v, (int, float)) and not isinstance(v, bool) and v == v
        ]
        for i in range(0, len(items), 1000):
            self._call("logging metrics", self._client_call, "log_batch", metrics=items[i : i + 1000])

    def log_artifact(self, path: str | Path, artifact_path: str | None = None) -> None:
        """Copy a file or a folder into the run's artifacts."""
        path = Path(path)
        method = "log_artifacts" if path.is_dir() else "log_artifact"
        self._call(f"logging {path}", self._client_call, method, str(path), artifact_path)

    def _client_call(self, method: str, *args, **kwargs) -> None:
        getattr(self._client, method)(self.run_id, *args, **kwargs)


def _usable(uri: str) -> None:
    """Fail fast, with one OSError, on a store MLflow could not write: an HTTP server that does not
    answer, or a sqlite file that cannot be created or written (its folder must take sqlite's
    journal beside it). MLflow's own retries on such a store take up to minutes and print dozens of
    lines (measured: 104 s and 39 lines for a store on a read-only file system)."""
    if uri.startswith(("http://", "https://")):
        import urllib.request

        with urllib.request.urlopen(uri.rstrip("/") + "/health", timeout=5) as r:
            r.read()
    elif uri.startswith("sqlite:///"):
        path = Path(uri[len("sqlite:///"):])
        path.parent.mkdir(parents=True, exist_ok=True)
        probe = path.parent / f".{path.name}.probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        if path.exists():
            with open(path, "r+b"):
                pass


@contextmanager
def stage_run(stage: str, params: Any = None) -> Iterator[StageRun]:
    """One MLflow run for one stage: params flattened, tags (stage, DVC experiment, git commit),
    and the wall time as the metric ``wall_time_s``. The run is marked FAILED if the block raises."""
    run = StageRun(stage)
    root = workspace_root()
    uri = tracking_uri(root)
    try:
        _usable(uri)
        from mlflow.tracking import MlflowClient

        client = MlflowClient(tracking_uri=uri)
        name = os.environ.get("MLFLOW_EXPERIMENT_NAME", EXPERIMENT)
        exp = client.get_experiment_by_name(name)
        if exp is None:
            location = (root / "mlruns").as_uri() if uri.startswith("sqlite:") else None
            exp_id = client.create_experiment(name, artifact_location=location)
        else:
            exp_id = exp.experiment_id
        from mlflow.tracking.context.registry import resolve_tags

        # MLflow's own context tags (mlflow.user, mlflow.source.name / .type), as mlflow.start_run
        # sets them, so the UI's "Created by" and "Source" columns are filled
        tags = resolve_tags({"stage": stage, "mlflow.runName": stage})
        commit = git_commit()
        if commit:
            tags["git_commit"] = tags["mlflow.source.git.commit"] = commit
        if os.environ.get("DVC_EXP_NAME"):
            tags["dvc_exp"] = os.environ["DVC_EXP_NAME"]
        run.run_id = client.create_run(exp_id, tags=tags, run_name=stage).info.run_id
        run._client = client
    except Exception as err:
        run._disable("starting the run", err)

    if params is not None:
        run.log_params(flatten(to_dict(params)))
    status = "FAILED"
    try:
        yield run
        status = "FINISHED"
    finally:
        run.log_metrics({"wall_time_s": run.elapsed})
        if run.active:
            run._call("closing the run", run._client.set_terminated, run.run_id, status)
