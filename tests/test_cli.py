"""The ``have`` console script: rollout --json and render, and its error handling."""

from __future__ import annotations

import json

import pytest

from have.cli import main
from have.sim.fixtures import write_cabinet


@pytest.fixture(scope="module")
def cabinet_urdf(tmp_path_factory):
    return str(write_cabinet(tmp_path_factory.mktemp("cli")).urdf)


def test_rollout_json(cabinet_urdf, capsys):
    rc = main(["rollout", "--object", cabinet_urdf, "--policy", "oracle", "--steps", "30",
               "--seed", "0", "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    report = json.loads(out)  # exactly one JSON object on stdout, nothing else
    assert report["object"] == "cabinet" and report["policy"] == "oracle"
    eps = {e["joint"]: e for e in report["episodes"]}
    assert set(eps) == {"door_hinge", "drawer_slide"}  # every movable joint by default
    for e in eps.values():
        assert e["success"] is True
        assert len(e["opened"]) == e["steps"] <= 30
        assert e["opened"][-1] >= 0.9
    assert report["success_rate"] == 1.0


def test_rollout_one_joint_text(cabinet_urdf, capsys):
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "drawer_slide", "--steps", "3"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "drawer_slide" in out and "door_hinge" not in out and "success" in out


def test_render_writes_png(cabinet_urdf, tmp_path, capsys):
    out = tmp_path / "figs" / "cabinet.png"
    rc = main(["render", "--object", cabinet_urdf, "--out", str(out), "--joint", "door_hinge",
               "--seed", "1", "--viewpoint", "random"])
    assert rc == 0
    data = out.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 10_000


def test_unknown_policy_lists_valid_ones(cabinet_urdf, capsys):
    with pytest.raises(SystemExit) as e:
        main(["rollout", "--object", cabinet_urdf, "--policy", "telepathy"])
    assert e.value.code == 2
    err = capsys.readouterr().err
    assert "telepathy" in err and "oracle" in err and "random" in err


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["rollout", "--object", "/definitely/not/here.urdf"], "not/here.urdf"),
        (["rollout", "--object", "OBJECT_PLACEHOLDER", "--joint", "nope"], "door_hinge"),
        (["render", "--object", "/definitely/not/here.urdf", "--out", "x.png"], "here.urdf"),
    ],
)
def test_bad_objects_exit_2_without_traceback(cabinet_urdf, capsys, argv, needle):
    argv = [cabinet_urdf if a == "OBJECT_PLACEHOLDER" else a for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "error" in err and needle in err and "Traceback" not in err


def test_broken_urdf_exits_2(tmp_path, capsys):
    bad = tmp_path / "broken.urdf"
    bad.write_text("<robot name='x'><link name='base'>")  # truncated XML
    assert main(["rollout", "--object", str(bad)]) == 2
    assert "Traceback" not in capsys.readouterr().err
