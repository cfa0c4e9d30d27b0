"""The ``have`` console script: rollout --json and render, and its error handling."""

from __future__ import annotations

import json

import numpy as np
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


# -- every evaluation policy by name, with the pipeline's checkpoints -----------------------------


def test_every_policy_name_is_accepted(capsys):
    from have.eval.policies import POLICY_NAMES

    from have.cli import build_parser

    for name in POLICY_NAMES:
        args = build_parser().parse_args(["rollout", "--object", "x.urdf", "--policy", name])
        assert args.policy == name
        # past the policy check: the run fails on the (missing) object, not on the name
        assert main(["rollout", "--object", "/definitely/not/here.urdf", "--policy", name]) == 2
        err = capsys.readouterr().err
        assert "here.urdf" in err and "unknown policy" not in err
    assert main(["policies"]) == 0
    listed = [line.split()[0] for line in capsys.readouterr().out.splitlines()]
    assert listed == list(POLICY_NAMES)


@pytest.mark.parametrize("policy", ["have", "classifier_guidance"])
def test_learned_policy_runs_with_trained_checkpoints(policy, tiny_models, cabinet_urdf, capsys):
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "drawer_slide", "--policy", policy, "--steps", "2",
               "--models", str(tiny_models), "--samples", "3", "--device", "cpu", "--json"])
    out = capsys.readouterr().out
    assert rc == 0
    report = json.loads(out)
    assert report["policy"] == policy and report["samples"] == 3 and report["task"] == "fullset"
    assert report["checkpoints"] == {
        "generator": str(tiny_models / "generator" / "fullset" / "checkpoint.pt"),
        "verifier:have": str(tiny_models / "verifier" / "fullset" / "have" / "model.pt"),
    }
    (e,) = report["episodes"]
    assert e["joint"] == "drawer_slide" and e["policy"] == policy
    assert e["steps"] == 2 or (e["success"] and e["steps"] == 1)
    assert len(e["opened"]) == len(e["step_times"]) == e["steps"]
    assert all(t["decision_s"] >= t["generator_s"] > 0 for t in e["step_times"])


def test_learned_policy_text_output(tiny_models, cabinet_urdf, capsys):
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "door_hinge", "--policy", "generator_only",
               "--steps", "2", "--models", str(tiny_models), "--device", "cpu"])
    out = capsys.readouterr().out
    assert rc == 0
    assert "door_hinge" in out and "generator: " in out and "step  1  at (" in out and "opened" in out and "s/step" in out


def test_missing_checkpoint_is_one_clear_line(tmp_path, cabinet_urdf, capsys):
    rc = main(["rollout", "--object", cabinet_urdf, "--policy", "generator_only", "--models",
               str(tmp_path / "none"), "--task", "doors", "--steps", "1"])
    err = capsys.readouterr().err
    assert rc == 2
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert str(tmp_path / "none" / "generator" / "doors" / "checkpoint.pt") in err
    assert "train_generator@doors" in err  # the dvc stage that makes it


def test_checkpoint_override_is_used(tiny_models, tmp_path, cabinet_urdf, capsys):
    import shutil

    other = tmp_path / "elsewhere" / "my_verifier.pt"
    other.parent.mkdir()
    shutil.copy(tiny_models / "verifier" / "fullset" / "have" / "model.pt", other)
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "drawer_slide", "--policy", "have", "--steps", "1",
               "--models", str(tiny_models), "--checkpoint", f"verifier:have={other}",
               "--checkpoint", "flowbot3d=/not/used.pt", "--device", "cpu", "--json"])
    captured = capsys.readouterr()
    assert rc == 0
    used = json.loads(captured.out)["checkpoints"]
    assert used["verifier:have"] == str(other)
    assert used["generator"] == str(tiny_models / "generator" / "fullset" / "checkpoint.pt")
    assert "flowbot3d" in captured.err and "not used" in captured.err  # an override the policy ignores


@pytest.mark.parametrize("spec, needle", [("nonsense", "KIND=PATH"), ("decoder=/x.pt", "KIND=PATH"),
                                          ("generator=NOFILE", "checkpoint override"),
                                          ("generator=GARBAGE", "garbage.pt (23 bytes) is not a readable checkpoint"),
                                          ("generator=TRUNCATED", "half.pt"),
                                          ("verifier:have=TEXT", "notes.txt"),
                                          ("generator=VERIFIER", "model.pt: not a usable generator checkpoint"),
                                          ("generator=FLOWBOT", "checkpoint.pt: not a usable generator checkpoint "
                                                                "(ValueError: checkpoint holds a FlowBot3D")])
def test_bad_checkpoint_overrides_exit_2(spec, needle, tiny_models, tmp_path, cabinet_urdf, capsys):
    garbage = tmp_path / "garbage.pt"
    garbage.write_bytes(b"not a checkpoint at all")
    whole = (tiny_models / "generator" / "fullset" / "checkpoint.pt").read_bytes()
    (tmp_path / "half.pt").write_bytes(whole[: len(whole) // 2])  # a copy killed half way
    (tmp_path / "notes.txt").write_text("epoch 3: loss 0.2\n" * 20)
    spec = (spec.replace("NOFILE", str(tmp_path / "missing.pt")).replace("GARBAGE", str(garbage))
            .replace("TRUNCATED", str(tmp_path / "half.pt")).replace("TEXT", str(tmp_path / "notes.txt"))
            .replace("VERIFIER", str(tiny_models / "verifier" / "fullset" / "have" / "model.pt"))
            .replace("FLOWBOT", str(tiny_models / "flowbot3d" / "fullset" / "checkpoint.pt")))
    policy = "have" if spec.startswith("verifier") else "generator_only"
    rc = main(["rollout", "--object", cabinet_urdf, "--policy", policy, "--steps", "1",
               "--models", str(tiny_models), "--checkpoint", spec, "--device", "cpu"])
    err = capsys.readouterr().err
    assert rc == 2 and needle in err and "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_samples_default_comes_from_the_params_file(tmp_path, cabinet_urdf, capsys):
    from pathlib import Path

    import yaml

    data = yaml.safe_load((Path(__file__).parents[1] / "params.yaml").read_text())
    data["verifier"]["samples"] = 7
    params = tmp_path / "params.yaml"
    params.write_text(yaml.safe_dump(data))
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "drawer_slide", "--steps", "1", "--params",
               str(params), "--json"])
    report = json.loads(capsys.readouterr().out)
    assert rc == 0 and report["samples"] == 7 and report["params"] == str(params)
    assert report["checkpoints"] == {}  # the oracle loads no model
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "drawer_slide", "--steps", "1", "--params",
               str(params), "--samples", "4", "--json"])
    assert rc == 0 and json.loads(capsys.readouterr().out)["samples"] == 4


# -- watching an episode, and the small things a user trips over ----------------------------------


def test_rollout_streams_each_step_and_writes_a_gif(cabinet_urdf, tmp_path, capsys):
    from PIL import Image

    video = tmp_path / "ep.gif"
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "door_hinge", "--policy", "random", "--steps", "3",
               "--video", str(video)])
    out = capsys.readouterr().out
    assert rc == 0
    steps = [ln for ln in out.splitlines() if ln.strip().startswith("step ")]
    assert len(steps) == 3 and all(" at (" in ln and " dir (" in ln and "opened" in ln for ln in steps)
    assert f"wrote {video}" in out
    with Image.open(video) as im:
        assert im.format == "GIF" and im.n_frames == 4  # the state of every decision, then the final one
        im.seek(1)
        frame = np.asarray(im.convert("RGB"))
    assert frame.std() > 5  # a rendered scene, not a blank frame


def test_rollout_video_of_several_joints_names_one_file_each(cabinet_urdf, tmp_path, capsys):
    assert main(["rollout", "--object", cabinet_urdf, "--steps", "1", "--json", "--video", str(tmp_path / "e.gif")]) == 0
    report = json.loads(capsys.readouterr().out)
    assert sorted(e["video"] for e in report["episodes"]) == [str(tmp_path / "e_door_hinge.gif"),
                                                              str(tmp_path / "e_drawer_slide.gif")]
    assert main(["rollout", "--object", cabinet_urdf, "--video", str(tmp_path / "e.mp4")]) == 2
    assert ".gif" in capsys.readouterr().err


@pytest.mark.parametrize("argv, needle", [
    (["--opened", "2"], "--opened must be in [0, 1]"),
    (["--opened", "-0.5"], "--opened must be in [0, 1]"),
    (["--out", "TMP"], "is a folder"),
    (["--out", "TMP/render.jpg"], "must name a .png file"),
])
def test_render_checks_its_arguments_before_rendering(cabinet_urdf, tmp_path, capsys, argv, needle):
    argv = [str(tmp_path) if a == "TMP" else a.replace("TMP", str(tmp_path)) for a in argv]
    if "--out" not in argv:
        argv += ["--out", str(tmp_path / "r.png")]
    assert main(["render", "--object", cabinet_urdf, *argv]) == 2
    assert needle in capsys.readouterr().err
    assert not list(tmp_path.glob("*.png"))


def test_version_help_defaults_and_debug(cabinet_urdf, tmp_path, capsys, monkeypatch):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and capsys.readouterr().out.startswith("have ")
    with pytest.raises(SystemExit):
        main(["rollout", "--help"])
    help_text = capsys.readouterr().out
    assert "30, or 5 for --task uneven" in help_text and "oracle (the default)" in help_text
    assert "(default tax3d_verifier)" in " ".join(help_text.split())
    bad = ["rollout", "--object", "/definitely/not/here.urdf"]
    assert main(bad) == 2 and "--debug" in capsys.readouterr().err
    with pytest.raises((OSError, ValueError, KeyError)):
        main(["--debug", *bad])
    monkeypatch.setenv("HAVE_DEBUG", "1")
    with pytest.raises((OSError, ValueError, KeyError)):
        main(bad)


def test_index_defaults_to_the_pipeline_assets_when_present(tmp_path, capsys, monkeypatch):
    from have.sim.index import write_index

    monkeypatch.chdir(tmp_path)
    assert main(["rollout", "--object", "cabinet", "--steps", "1"]) == 2  # no ./data/assets: no index to look in
    assert "no index" in capsys.readouterr().err
    assets = tmp_path / "data" / "assets"
    assets.mkdir(parents=True)
    cab = write_cabinet(assets / "cabinet")
    write_index(assets / "index.json", [cab], {"fullset": {"train": [], "test": ["cabinet"]}})
    assert main(["rollout", "--object", "cabinet", "--joint", "drawer_slide", "--steps", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["object"] == "cabinet"


def test_rollout_closed_overrides_the_closed_value(cabinet_urdf, capsys):
    """`--closed JOINT=VALUE` moves the closed state: the drawer starts 0.15 m out, which now counts
    as closed, and the oracle opens it from there; a bad value is one line naming the option."""
    rc = main(["rollout", "--object", cabinet_urdf, "--joint", "drawer_slide", "--closed", "drawer_slide=0.15",
               "--steps", "3", "--json"])
    report = json.loads(capsys.readouterr().out)
    (ep,) = report["episodes"]
    assert rc == 0 and ep["joint"] == "drawer_slide" and ep["success"]
    assert main(["rollout", "--object", cabinet_urdf, "--closed", "drawer_slide=half"]) == 2
    assert "--closed 'drawer_slide=half': expected JOINT=VALUE" in capsys.readouterr().err
    assert main(["rollout", "--object", cabinet_urdf, "--closed", "drawer_slide=0.5"]) == 2
    assert "outside its limits [0.0, 0.3]" in capsys.readouterr().err
