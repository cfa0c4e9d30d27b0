"""have.tracking against a real MLflow server, the default sqlite store, and an unreachable store."""

import json
import socket
import subprocess
import sys
import time
import urllib.parse
import urllib.request
from pathlib import Path

import pytest

from have.tracking import stage_run, tracking_uri, workspace_root


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _get(base: str, endpoint: str, **query) -> dict:
    url = f"{base}{endpoint}?{urllib.parse.urlencode(query)}"
    with urllib.request.urlopen(url, timeout=30) as r:
        return json.loads(r.read())


def _post(base: str, path: str, body: dict) -> dict:
    req = urllib.request.Request(
        f"{base}{path}", data=json.dumps(body).encode(), headers={"Content-Type": "application/json"}
    )
    with urllib.request.urlopen(req, timeout=30) as r:
        return json.loads(r.read())


@pytest.fixture(scope="module")
def mlflow_server(tmp_path_factory):
    """A real `mlflow server` on a free loopback port, stopped after the module."""
    d = tmp_path_factory.mktemp("mlflow")
    port = _free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "mlflow", "server", "--host", "127.0.0.1", "--port", str(port),
         "--backend-store-uri", f"sqlite:///{d / 'store.db'}", "--artifacts-destination", str(d / "art"),
         "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )
    base = f"http://127.0.0.1:{port}"
    deadline = time.time() + 120
    while time.time() < deadline:
        try:
            urllib.request.urlopen(base + "/health", timeout=2).read()
            break
        except OSError:
            if proc.poll() is not None:
                pytest.fail("mlflow server exited at start")
            time.sleep(0.5)
    else:
        proc.kill()
        pytest.fail("mlflow server did not answer within 120 s")
    yield base
    proc.terminate()
    proc.wait(timeout=30)


def test_stage_run_lands_on_server(mlflow_server, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    monkeypatch.setenv("DVC_EXP_NAME", "exp-unit")
    monkeypatch.chdir(tmp_path)
    artifact = tmp_path / "table.tex"
    artifact.write_text("x")
    with stage_run("unit_stage", {"sec": {"a": 1, "grid": [1, 2]}}) as run:
        assert run.active
        run.log_metrics({"score": 0.5, "nested": {"m": 2}})
        run.log_artifact(artifact, "tables")
        run_id = run.run_id

    got = _get(mlflow_server, "/api/2.0/mlflow/runs/get", run_id=run_id)["run"]
    tags = {t["key"]: t["value"] for t in got["data"]["tags"]}
    params = {p["key"]: p["value"] for p in got["data"]["params"]}
    metrics = {m["key"]: m["value"] for m in got["data"]["metrics"]}
    assert tags["stage"] == "unit_stage" and tags["dvc_exp"] == "exp-unit"
    assert tags["mlflow.user"] and tags["mlflow.source.name"] and tags["mlflow.source.type"] == "LOCAL"
    assert got["info"]["status"] == "FINISHED"
    assert params == {"sec.a": "1", "sec.grid": "[1, 2]"}
    assert metrics["score"] == 0.5 and metrics["nested.m"] == 2 and metrics["wall_time_s"] >= 0
    exp = _get(mlflow_server, "/api/2.0/mlflow/experiments/get-by-name", experiment_name="have")
    found = _post(mlflow_server, "/api/2.0/mlflow/runs/search",
                  {"experiment_ids": [exp["experiment"]["experiment_id"]]})
    assert run_id in [r["info"]["run_id"] for r in found["runs"]]
    listed = _get(mlflow_server, "/api/2.0/mlflow/artifacts/list", run_id=run_id, path="tables")
    assert [f["path"] for f in listed["files"]] == ["tables/table.tex"]


def test_failed_stage_is_marked_failed(mlflow_server, tmp_path, monkeypatch):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", mlflow_server)
    monkeypatch.chdir(tmp_path)
    with pytest.raises(RuntimeError):
        with stage_run("boom") as run:
            run_id = run.run_id
            raise RuntimeError("stage failed")
    got = _get(mlflow_server, "/api/2.0/mlflow/runs/get", run_id=run_id)["run"]
    assert got["info"]["status"] == "FAILED"


def test_unreachable_store_warns_once_and_work_survives(tmp_path, monkeypatch, capfd):
    monkeypatch.setenv("MLFLOW_TRACKING_URI", f"http://127.0.0.1:{_free_port()}")  # a refused port
    monkeypatch.chdir(tmp_path)
    with stage_run("offline", {"a": 1}) as run:
        run.log_metrics({"x": 1.0})
        (tmp_path / "out.txt").write_text("done")
    assert not run.active
    assert (tmp_path / "out.txt").read_text() == "done"
    out = capfd.readouterr()
    lines = [line for line in (out.err + out.out).splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("WARNING [have.tracking]") and "offline" in lines[0]


@pytest.mark.parametrize("where", ["under_a_file", "read_only_fs"])
def test_unwritable_sqlite_store_is_one_warning_and_work_survives(tmp_path, monkeypatch, capfd, where):
    if where == "read_only_fs":
        if not Path("/proc/self").is_dir():
            pytest.skip("needs Linux's read-only /proc")
        uri = "sqlite:////proc/have_test_mlflow.db"  # a file system nobody may create files on, root included
    else:
        (tmp_path / "plain_file").write_text("x")
        uri = f"sqlite:///{tmp_path}/plain_file/mlflow.db"  # its folder would have to be a file
    monkeypatch.setenv("MLFLOW_TRACKING_URI", uri)
    monkeypatch.chdir(tmp_path)
    with stage_run("unwritable", {"a": 1}) as run:
        run.log_metrics({"x": 1.0})
        (tmp_path / "out.txt").write_text("done")
    assert not run.active and (tmp_path / "out.txt").read_text() == "done"
    out = capfd.readouterr()
    lines = [line for line in (out.err + out.out).splitlines() if line.strip()]
    # exactly the project's one line: MLflow never got to retry and print its own errors
    assert len(lines) == 1 and lines[0].startswith("WARNING [have.tracking]") and "unwritable" in lines[0]


def test_default_store_is_absolute_sqlite_at_workspace_root(tmp_path, monkeypatch):
    monkeypatch.delenv("MLFLOW_TRACKING_URI", raising=False)
    (tmp_path / "dvc.yaml").write_text("stages: {}\n")
    sub = tmp_path / "stages"
    sub.mkdir()
    monkeypatch.chdir(sub)
    assert tracking_uri() == f"sqlite:///{tmp_path.resolve() / 'mlflow.db'}"
    with stage_run("local") as run:
        run.log_artifact(tmp_path / "dvc.yaml")
    assert run.active and (tmp_path / "mlflow.db").exists()
    assert list((tmp_path / "mlruns").rglob("dvc.yaml"))  # artifacts beside the store


def test_temp_experiment_copies_map_to_the_workspace(tmp_path):
    ws = tmp_path / "ws"
    copy = ws / ".dvc" / "tmp" / "exps" / "tmpabc123"
    copy.mkdir(parents=True)
    (copy / "dvc.yaml").write_text("stages: {}\n")
    assert workspace_root(copy) == ws.resolve()
    assert workspace_root(copy / "stages") == ws.resolve()
