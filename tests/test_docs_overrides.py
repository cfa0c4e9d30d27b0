"""Every `dvc exp run -S key=value` the README and docs/ show (the paper-scale lists among them) is
a valid override of today's params.yaml: the key exists and the value has its type, so a copied
command does not fail on a key renamed since the docs were written."""

from __future__ import annotations

import copy
import io
import re
from pathlib import Path

import pytest
import yaml
from ruamel.yaml import YAML

from have.config import ConfigError, Params, parse

ROOT = Path(__file__).resolve().parents[1]
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
# -S '?(++|+)?key=value'?  (DVC's forms: ++ adds or sets a key, + adds one)
OVERRIDE = re.compile(r"-S\s+'?(\+{0,2})([a-z_][a-z0-9_.]*)=([^'\s`\"]+)'?")
MEANT_TO_FAIL = {"theory.no_such_key"}  # the README's example of a mistyped key


def _overrides() -> list[tuple[str, str, str, str, tuple]]:
    """(file, prefix, dotted key, value, the other overrides of its command) of every override in
    the docs, each once. A command is one line once backslash continuations are joined: its
    overrides are applied together (``assets.source=partnet`` needs the ``partnet_root`` beside it)."""
    seen, out = set(), []
    for doc in DOCS:
        for line in doc.read_text().replace("\\\n", " ").splitlines():
            found = [o for o in OVERRIDE.findall(line) if o[1] not in MEANT_TO_FAIL]
            for prefix, key, value in found:
                if (key, value) in seen:
                    continue
                seen.add((key, value))
                out.append((doc.name, prefix, key, value, tuple((k, v) for _, k, v in found if k != key)))
    return out


def _apply(raw: dict, key: str, value: str) -> dict:
    """params with key = value, the value read as DVC reads it (YAML 1.2: 1e-3 is a number)."""
    out = copy.deepcopy(raw)
    *path, last = key.split(".")
    node = out
    for part in path:
        node = node.setdefault(part, {})
    node[last] = YAML(typ="safe").load(io.StringIO(value))
    return out


RAW = yaml.safe_load((ROOT / "params.yaml").read_text())
CASES = _overrides()


def test_the_docs_show_overrides():
    assert len(CASES) > 50  # the paper-scale lists alone hold more; a broken pattern would find none


@pytest.mark.parametrize("doc,prefix,key,value,others", CASES, ids=[f"{c[2]}={c[3]}" for c in CASES])
def test_documented_override_is_valid(doc, prefix, key, value, others):
    if not prefix:  # a plain -S must name a key params.yaml already has
        node = RAW
        for part in key.split("."):
            assert isinstance(node, dict) and part in node, f"{doc}: -S {key}: no such key in params.yaml"
            node = node[part]
    raw = RAW
    for k, v in others:
        raw = _apply(raw, k, v)
    try:
        parse(Params, _apply(raw, key, value))
    except ValueError as err:  # ConfigError (the schema) or a value a config check refuses
        pytest.fail(f"{doc}: -S {prefix}{key}={value} is rejected: {err}")


def test_the_mistyped_example_is_rejected():
    with pytest.raises(ConfigError, match="no_such_key"):
        parse(Params, _apply(RAW, "theory.no_such_key", "1"))
