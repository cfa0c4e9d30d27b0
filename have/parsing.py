"""Strict parsing of plain YAML data into typed dataclasses, and the pipeline's task vocabulary.

A leaf: it imports nothing of ``have``, so every package's configuration module can use it
without an import circle. :func:`parse` builds a dataclass (or a supported type) from YAML data
and raises :class:`ConfigError` naming the key on an unknown key (what DVC writes when ``-S`` is
mistyped), a missing key or a value of the wrong type; :func:`to_dict` is its inverse.
:class:`TaskOverrides` is the per-task replacement of a section's keys. The params schema itself
is assembled in :mod:`have.config`.
"""


import dataclasses
import types
import typing
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar, Union, get_args, get_origin

import yaml

T = TypeVar("T")

TASKS = ("fullset", "heldout", "doors", "uneven")  # the pipeline's tasks: the asset indexes' splits, the dvc.yaml matrices
UNEVEN = "uneven"  # the pick-up task (have.uneven): its own asset index and environment


class ConfigError(ValueError):
    """A params file that does not match the schema; the message names the offending key."""


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def parse(cls: type[T], data: Any, where: str = "") -> T:
    """Build `cls` (a dataclass or a supported type) from plain YAML data, strictly.

    Supported: dataclasses, int, float (ints accepted), bool, str, Path, Literal[...],
    list[X], tuple[X, ...], dict[str, X], X | None. `where` is the dotted key path for messages.
    """
    origin, args = get_origin(cls), get_args(cls)
    label = where or "<root>"

    if dataclasses.is_dataclass(cls):
        if not isinstance(data, dict):
            raise ConfigError(f"{label}: expected a mapping with keys {_field_names(cls)}, got {data!r}")
        hints = typing.get_type_hints(cls)
        fields = [f for f in dataclasses.fields(cls) if f.init]
        names = [f.name for f in fields]
        unknown = [k for k in data if k not in names]
        if unknown:
            raise ConfigError(
                f"unknown key{'s' if len(unknown) > 1 else ''} "
                f"{', '.join(_join(where, str(k)) for k in unknown)}; valid keys of {label}: {', '.join(names)}"
            )
        values = {}
        for f in fields:
            key = _join(where, f.name)
            if f.name not in data:  # even a field with a default: params.yaml spells out every key
                raise ConfigError(f"missing key {key}; keys of {label}: {', '.join(names)}")
            values[f.name] = parse(hints[f.name], data[f.name], key)
        try:
            return cls(**values)
        except (ValueError, TypeError) as e:  # a section's own range checks (__post_init__)
            raise ConfigError(f"{label}: {e}") from e

    if origin in (Union, types.UnionType):
        if data is None and type(None) in args:
            return None  # type: ignore[return-value]
        errors = []
        for a in args:
            if a is type(None):
                continue
            try:
                return parse(a, data, where)
            except ConfigError as e:
                errors.append(str(e))
        raise ConfigError(f"{label}: {data!r} matches none of {_type_name(cls)} ({'; '.join(errors)})")
    if origin is Literal:
        if data not in args:
            raise ConfigError(f"{label}: {data!r} is not one of {', '.join(map(repr, args))}")
        return data
    if origin is list:
        if not isinstance(data, list):
            raise ConfigError(f"{label}: expected a list, got {data!r}")
        return [parse(args[0], v, f"{label}[{i}]") for i, v in enumerate(data)]  # type: ignore[return-value]
    if origin is tuple:
        if not isinstance(data, (list, tuple)):
            raise ConfigError(f"{label}: expected a list, got {data!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            return tuple(parse(args[0], v, f"{label}[{i}]") for i, v in enumerate(data))  # type: ignore[return-value]
        if len(args) != len(data):
            raise ConfigError(f"{label}: expected {len(args)} values, got {len(data)}")
        return tuple(parse(a, v, f"{label}[{i}]") for i, (a, v) in enumerate(zip(args, data)))  # type: ignore[return-value]
    if origin is dict:
        if not isinstance(data, dict):
            raise ConfigError(f"{label}: expected a mapping, got {data!r}")
        return {parse(args[0], k, label): parse(args[1], v, _join(where, str(k))) for k, v in data.items()}  # type: ignore[return-value]

    # Scalars. bool is an int subclass in Python, so it is checked first and never accepted as a number.
    if cls is bool:
        if not isinstance(data, bool):
            raise ConfigError(f"{label}: expected true/false, got {data!r}")
        return data  # type: ignore[return-value]
    if cls is int:
        if isinstance(data, bool) or not isinstance(data, int):
            raise ConfigError(f"{label}: expected an integer, got {data!r}")
        return data  # type: ignore[return-value]
    if cls is float:
        if isinstance(data, bool) or not isinstance(data, (int, float)):
            raise ConfigError(f"{label}: expected a number, got {data!r}")
        return float(data)  # type: ignore[return-value]
    if cls is str:
        if not isinstance(data, str):
            raise ConfigError(f"{label}: expected a string, got {data!r}")
        return data  # type: ignore[return-value]
    if cls is Path:
        if not isinstance(data, str):
            raise ConfigError(f"{label}: expected a path string, got {data!r}")
        return Path(data)  # type: ignore[return-value]
    if cls is Any:
        return data
    raise TypeError(f"{label}: unsupported config type {cls!r}")


@dataclass(frozen=True)
class TaskOverrides:
    """Per-task replacements for some keys of one params section, e.g. ``verifier.train_overrides``:
    ``{fullset: {}, heldout: {}, doors: {lr: 0.001}}``. A task's stages declare only their own entry
    in dvc.yaml, so changing the doors entry re-runs the doors stages alone. One field per name of
    :data:`TASKS`, in its order."""

    fullset: dict[str, Any]  # keys of the section that the fullset task uses instead; {} = the section as it is
    heldout: dict[str, Any]  # the same for the heldout task
    doors: dict[str, Any]  # the same for the doors task
    uneven: dict[str, Any]  # the same for the uneven-object pick-up task

    def apply(self, task: str, cfg: T, where: str) -> T:
        """``cfg`` (a section dataclass) with ``task``'s replacements, checked like params.yaml:
        an unknown key or a bad value raises ConfigError naming ``where.<task>.<key>``."""
        tasks = [f.name for f in dataclasses.fields(self)]
        if task not in tasks:
            raise ConfigError(f"unknown task {task!r}; valid: {', '.join(tasks)}")
        changes = getattr(self, task)
        return parse(type(cfg), {**to_dict(cfg), **changes}, _join(where, task)) if changes else cfg

    def check(self, cfg: Any, where: str) -> None:
        """Apply every task's replacements once, so that a bad one fails when params.yaml loads."""
        for f in dataclasses.fields(self):
            self.apply(f.name, cfg, where)


def _join(where: str, key: str) -> str:
    return f"{where}.{key}" if where else key


def _field_names(cls: type) -> str:
    return ", ".join(f.name for f in dataclasses.fields(cls))


def to_dict(cfg: Any) -> Any:
    """Plain-data form of a config (the inverse of :func:`parse`), e.g. for logging."""
    if dataclasses.is_dataclass(cfg):
        return {f.name: to_dict(getattr(cfg, f.name)) for f in dataclasses.fields(cfg)}
    if isinstance(cfg, (list, tuple)):
        return [to_dict(v) for v in cfg]
    if isinstance(cfg, dict):
        return {k: to_dict(v) for k, v in cfg.items()}
    if isinstance(cfg, Path):
        return str(cfg)
    return cfg


def flatten(d: dict, prefix: str = "") -> dict[str, Any]:
    """``{"a": {"b": 1}} -> {"a.b": 1}`` (lists are kept whole)."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        key = _join(prefix, str(k))
        if isinstance(v, dict):
            out.update(flatten(v, key))
        else:
            out[key] = v
    return out


def read_yaml(path: Path) -> dict:
    """`yaml.safe_load` of a params file, with a clear error for a missing or non-mapping file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"params file not found: {path}")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{path} is not valid YAML: {e}") from e
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top level")
    return data
