"""The import graph of `have/` and `stages/` (docs/architecture.md).

Every `import have.x` / `from have.x import y` of every module counts, at the top or inside a
function, so an import moved into a function to dodge a circle still shows here.

* No circle among the modules of `have/`.
* Every module a stage imports is among that stage's `deps` in dvc.yaml. A stage's code is the
  import closure of its `python -m stages.<name>` module; each module of it must be listed in the
  stage's deps, itself or through a folder, so that editing it marks the stage stale. Exempt are
  the modules that only describe or check params.yaml or log runs (`config.py` / `configs.py` of
  each package, `have/config.py`, `have/parsing.py`, `have/theory_config.py`, `have/tracking.py`):
  the values they check are the stage's declared params, and a code change to them that changed
  an output would show in the deps of the stages that use the configured code.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
EXEMPT = {"config.py", "configs.py", "parsing.py", "theory_config.py", "tracking.py", "__init__.py"}


def _modules() -> dict[str, Path]:
    """Dotted name -> file of every module of have/ and stages/."""
    out = {}
    for p in list((ROOT / "have").rglob("*.py")) + list((ROOT / "stages").glob("*.py")):
        parts = p.relative_to(ROOT).with_suffix("").parts
        out[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = p
    return out


MODULES = _modules()


def _imports(name: str) -> set[str]:
    """The modules of MODULES that module `name` imports (a package's own name included)."""
    out = set()
    for node in ast.walk(ast.parse(MODULES[name].read_text(), str(MODULES[name]))):
        if isinstance(node, ast.Import):
            out |= {a.name for a in node.names} & MODULES.keys()
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out |= {node.module} & MODULES.keys()
            out |= {f"{node.module}.{a.name}" for a in node.names} & MODULES.keys()
    return out - {name}


def _graph() -> dict[str, set[str]]:
    """have/'s import graph; an import of a package (its __init__) is not an edge."""
    have = {m for m in MODULES if m.split(".")[0] == "have"}
    return {m: {t for t in _imports(m) if t in have and MODULES[t].name != "__init__.py"} for m in have}


def _circles(graph: dict[str, set[str]]) -> list[set[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = set()
            while True:
                w = stack.pop()
                on.discard(w)
                comp.add(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(comp)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_no_import_circle():
    circles = [sorted(c) for c in _circles(_graph())]
    assert not circles, f"import circles: {circles}"


def test_the_graph_sees_a_circle():
    # the check itself: a made-up two-module loop is found
    assert _circles({"a": {"b"}, "b": {"a"}, "c": {"a"}}) == [{"a", "b"}]


# docs/architecture.md, "Layers": a package imports only from lower layers (the same layer only
# within itself). Sub-package configuration modules are read by have.config, the layer above all.
LAYERS = {
    "have.parsing": 0, "have.io": 0, "have.executor": 0, "have.theory_config": 0,
    "have.nn": 1, "have.theory": 1, "have.tracking": 1,
    "have.models": 2, "have.sim": 2,
    "have.uneven": 3, "have.hier": 3,
    "have.envs": 4,
    "have.data": 5,
    "have.train": 6,
    "have.eval": 7,
    "have.reporting": 8, "have.config": 8,
    "have.plan": 9,
    "have.cli": 10,
    "have": 0,  # the package's __init__: its version, nothing of have
}


def _package(module: str) -> str:
    return ".".join(module.split(".")[:2])


def test_no_import_runs_up_a_layer():
    g = _graph()
    assert {_package(m) for m in g} <= set(LAYERS), sorted({_package(m) for m in g} - set(LAYERS))
    upward = sorted(f"{a} -> {b}" for a, bs in g.items() for b in bs
                    if _package(a) != _package(b) and LAYERS[_package(a)] <= LAYERS[_package(b)])
    assert not upward, upward


def test_parsing_is_a_leaf():
    assert _graph()["have.parsing"] == set()


def closure(name: str) -> set[str]:
    seen, todo = set(), [name]
    while todo:
        m = todo.pop()
        if m not in seen:
            seen.add(m)
            todo += _imports(m)
    return seen


def _stages() -> dict[str, dict]:
    """Stages whose code DVC must track; an ``always_changed`` stage (the params check) runs on
    every repro whatever its deps, so it has none."""
    out = {}
    for name, st in yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"].items():
        body = st.get("do", st)
        if body.get("always_changed"):
            assert not body.get("outs") and not body.get("deps"), f"{name}: an always-changed stage with outputs"
            continue
        out[name] = {"module": body["cmd"].split("python -m ", 1)[1].split()[0], "deps": body.get("deps", [])}
    return out


@pytest.mark.parametrize("stage", sorted(_stages()))
def test_stage_deps_cover_its_import_closure(stage):
    st = _stages()[stage]
    deps = [d.rstrip("/") for d in st["deps"]]
    missing = []
    for m in sorted(closure(st["module"])):
        path = MODULES[m].relative_to(ROOT).as_posix()
        if MODULES[m].name in EXEMPT:
            continue
        if not any(path == d or path.startswith(d + "/") for d in deps):
            missing.append(path)
    assert not missing, f"{stage}: imports {missing}, which its deps in dvc.yaml do not list"


def test_the_closure_follows_imports_inside_functions():
    # have.eval.analysis imports its analyses' modules; the closure of the analysis stage has them
    assert {"have.eval.analysis_valid", "have.sim.articulated"} <= closure("stages.analysis")
