"""Every stage runs the code of the checkout it runs in, not an installed copy of ``have``."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]


def _commands() -> list[str]:
    stages = yaml.safe_load((REPO / "dvc.yaml").read_text())["stages"]
    return [" ".join((s.get("do") or s)["cmd"].split()) for s in stages.values()]


def test_every_stage_command_runs_its_module_from_the_repository_root():
    cmds = _commands()
    assert cmds and all(c.startswith("python -m stages.") for c in cmds), cmds
    for c in cmds:  # the module exists
        assert (REPO / "stages" / f"{c.split()[2].removeprefix('stages.')}.py").is_file(), c


def test_a_stage_in_a_copy_imports_the_copys_have(tmp_path):
    copy = tmp_path / "checkout"
    shutil.copytree(REPO / "stages", copy / "stages", ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copytree(REPO / "have", copy / "have", ignore=shutil.ignore_patterns("__pycache__"))
    init = copy / "have" / "__init__.py"
    init.write_text(init.read_text() + "\nraise SystemExit('the copy of have was imported')\n")
    # the theory stage's command, as dvc runs it: from the copy's root
    cmd = [sys.executable, "-m", "stages.theory", "--help"]
    out = subprocess.run(cmd, cwd=copy, capture_output=True, text=True, timeout=120)
    assert out.returncode != 0 and "the copy of have was imported" in out.stderr
    # and the unchanged checkout runs as usual
    ok = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=120)
    assert ok.returncode == 0 and "usage" in ok.stdout
