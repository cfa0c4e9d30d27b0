"""Every module a stage imports is among that stage's `deps` in dvc.yaml.

A stage's code is the import closure of its `python -m stages.<name>` module (every `have`
import, at the top or inside a function). Each module of it must be listed in the stage's deps,
itself or through a folder, so that editing it marks the stage stale. Exempt are the modules
that only describe or check params.yaml or log runs (`config.py` / `configs.py` of each package,
`have/config.py`, `have/parsing.py`, `have/theory_config.py`, `have/tracking.py`): the values
they check are the stage's declared params, and a code change to them that changed an output
would show in the deps of the stages that use the configured code.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
EXEMPT = {"config.py", "configs.py", "parsing.py", "theory_config.py", "tracking.py", "__init__.py"}


def _modules() -> dict[str, Path]:
    out = {}
    for p in list((ROOT / "have").rglob("*.py")) + list((ROOT / "stages").glob("*.py")):
        parts = p.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


MODULES = _modules()


def _imports(name: str) -> set[str]:
    out = set()
    for node in ast.walk(ast.parse(MODULES[name].read_text())):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names if a.name in MODULES}
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out |= {node.module} & MODULES.keys()
            out |= {f"{node.module}.{a.name}" for a in node.names} & MODULES.keys()
    return out


def closure(name: str) -> set[str]:
    seen, todo = set(), [name]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += _imports(m)
    return seen


def _stages() -> dict[str, dict]:
    out = {}
    for name, st in yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"].items():
        body = st.get("do", st)
        out[name] = {"module": body["cmd"].split("python -m ", 1)[1].split()[0], "deps": body.get("deps", [])}
    return out


@pytest.mark.parametrize("stage", sorted(_stages()))
def test_stage_deps_cover_its_import_closure(stage):
    st = _stages()[stage]
    deps = [d.rstrip("/") for d in st["deps"]]
    missing = []
    for m in sorted(closure(st["module"])):
        path = MODULES[m].relative_to(ROOT).as_posix()
        if MODULES[m].name in EXEMPT or path.startswith("stages/__init__"):
            continue
        if not any(path == d or path.startswith(d + "/") for d in deps):
            missing.append(path)
    assert not missing, f"{stage}: imports {missing}, which its deps in dvc.yaml do not list"


def test_the_closure_follows_imports_inside_functions():
    # have.eval.analysis imports its analyses' modules; the closure of the analysis stage has them
    assert {"have.eval.analysis_valid", "have.sim.articulated"} <= closure("stages.analysis")
