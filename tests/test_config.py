"""have.config: the real params.yaml validates, and bad files fail naming the key."""

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import pytest
import yaml

from have.config import ConfigError, flatten, load_params, parse, to_dict

ROOT = Path(__file__).resolve().parents[1]


@dataclass
class Inner:
    rate: float  # a float; ints are accepted
    mode: Literal["a", "b"]  # one of two strings


@dataclass
class Outer:
    steps: int  # an int; bools are not
    flag: bool  # true/false
    grid: list[int]  # a list of ints
    inner: Inner  # a nested section


GOOD = {"steps": 3, "flag": True, "grid": [1, 2], "inner": {"rate": 1, "mode": "a"}}


def test_parse_good_values_and_roundtrip():
    cfg = parse(Outer, GOOD)
    assert cfg == Outer(3, True, [1, 2], Inner(1.0, "a"))
    assert isinstance(cfg.inner.rate, float)
    assert to_dict(cfg) == {**GOOD, "inner": {"rate": 1.0, "mode": "a"}}
    assert flatten(to_dict(cfg))["inner.mode"] == "a"


def test_unknown_key_is_named_with_valid_keys():
    bad = {**GOOD, "inner": {"rate": 1, "mode": "a", "no_such_key": 1}}
    with pytest.raises(ConfigError) as e:
        parse(Outer, bad)
    assert "inner.no_such_key" in str(e.value)
    assert "rate" in str(e.value) and "mode" in str(e.value)


def test_missing_key_is_named():
    bad = {k: v for k, v in GOOD.items() if k != "grid"}
    with pytest.raises(ConfigError, match=r"missing key grid"):
        parse(Outer, bad)


@pytest.mark.parametrize(
    "key, value, expect",
    [
        ("steps", "3", "steps: expected an integer"),
        ("steps", True, "steps: expected an integer"),
        ("steps", 2.5, "steps: expected an integer"),
        ("flag", 1, "flag: expected true/false"),
        ("grid", [1, "x"], r"grid\[1\]: expected an integer"),
    ],
)
def test_wrong_type_is_named(key, value, expect):
    with pytest.raises(ConfigError, match=expect):
        parse(Outer, {**GOOD, key: value})


def test_literal_rejects_other_values():
    with pytest.raises(ConfigError, match="inner.mode"):
        parse(Outer, {**GOOD, "inner": {"rate": 1.0, "mode": "c"}})


def test_repo_params_yaml_is_valid():
    params = load_params(ROOT / "params.yaml")
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    # every section of the file is typed, and nothing typed is missing from the file
    assert set(raw) == set(to_dict(params))


def test_typo_in_repo_params_fails_naming_it(tmp_path):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["theory"]["no_such_key"] = 1
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="theory.no_such_key"):
        load_params(tmp_path / "params.yaml")


def test_unknown_section_and_missing_file(tmp_path):
    raw = yaml.safe_load((ROOT / "params.yaml").read_text())
    raw["verifer"] = {"samples": 30}
    (tmp_path / "params.yaml").write_text(yaml.safe_dump(raw))
    with pytest.raises(ConfigError, match="unknown key verifer"):
        load_params(tmp_path / "params.yaml")
    with pytest.raises(ConfigError, match="not found"):
        load_params(tmp_path / "nope.yaml")
