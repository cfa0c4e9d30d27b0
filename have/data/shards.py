"""Sharded, resumable, crash-safe HDF5 store: one file per unit of work (docs/method.md, "Training data" and "Running at scale").

A store is a folder of ``<name>.h5`` files. A file with a final name is complete by construction:

* it is written under a temporary name in the same folder (``.<name>.h5.<random>.tmp``, from
  :func:`have.io.atomic_path`), fsynced, and renamed onto ``<name>.h5`` only after it was closed
  cleanly, so a killed writer leaves at most a temp file, which no reader lists and
  :meth:`ShardStore.remove_stale_temps` deletes;
* it carries, written last, the completion marker ``attrs["complete"] = True`` plus the number of
  datasets and a SHA-256 of their contents, so a file that did not come through this path (a
  truncated copy, a file written by other code, bit rot) is detected by :meth:`ShardStore.validate`
  (the marker and the dataset count always, the checksum with ``deep=True``).

Files are byte-identical for the same content, whoever writes them and whenever: no timestamps
(object time tracking is off for the root group, every group and every dataset), objects and
attributes are written in sorted order, the file format is pinned (``libver`` earliest..v110), and
the only compression offered (gzip, optional) is deterministic for a given zlib and chunk shape
(chunks are derived from the array shape).

Content representation (:class:`ShardData`): a flat mapping from slash-separated dataset paths to
numpy arrays (groups are implied by the paths), and attributes per object path (``""`` = the file
root)::

    ShardData(arrays={"data/demo_0/points": pts, "data/demo_0/actions": act},
              attrs={"": {"seed": 123}, "data/demo_0": {"num_samples": 17}})

:func:`build_shards` is the generic driver: skip complete shards (resume), report and regenerate
bad ones, compute the rest through :mod:`have.executor`, write each in the parent process.
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import re
import warnings
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Iterator, Literal, Mapping, Sequence

import h5py
import numpy as np

from have.executor import ExecutorConfig, run_tasks
from have.io import atomic_path

log = logging.getLogger(__name__)

SUFFIX = ".h5"
# Root attributes owned by the store; callers and workers may not set them.
MARKER = "complete"  # True, written last: the file was closed cleanly by ShardStore
NUM_ARRAYS = "num_arrays"  # how many datasets the file holds
CHECKSUM = "content_sha256"  # SHA-256 over dataset paths, dtypes, shapes and bytes (see _content_digest)
RESERVED_ATTRS = (MARKER, NUM_ARRAYS, CHECKSUM)

_NAME_RE = re.compile(r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
_PART_RE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.-]*$")
_ARRAY_KINDS = "biufcS"  # bool, ints, floats, complex, fixed-length bytes (h5py-native, fixed size)


class CorruptShardError(Exception):
    """A shard file that must not be read: truncated, not HDF5, unmarked, inconsistent or stale."""

    def __init__(self, name: str, reason: str) -> None:
        self.name = name
        self.reason = reason
        super().__init__(f"shard {name!r}: {reason}")


@dataclass
class ShardData:
    """The content of one shard, as a worker returns it (picklable, no open files)."""

    arrays: dict[str, np.ndarray]  # "group/sub/dataset" -> array; groups are created from the paths
    attrs: dict[str, dict[str, Any]] = field(default_factory=dict)  # object path ("" = root) -> attributes


# --------------------------------------------------------------------------------------------
# deterministic HDF5 primitives
# --------------------------------------------------------------------------------------------


def _file_props() -> tuple[h5py.h5p.PropFAID, h5py.h5p.PropFCID]:
    fapl = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
    # Pinned format: the same objects encode the same way, and HDF5 >= 1.10 readers open the file.
    fapl.set_libver_bounds(h5py.h5f.LIBVER_EARLIEST, h5py.h5f.LIBVER_V110)
    fcpl = h5py.h5p.create(h5py.h5p.FILE_CREATE)
    fcpl.set_obj_track_times(False)  # no timestamp in the root group's header
    return fapl, fcpl


def _create_file(path: Path) -> h5py.File:
    fapl, fcpl = _file_props()
    fid = h5py.h5f.create(os.fsencode(path), h5py.h5f.ACC_TRUNC, fapl=fapl, fcpl=fcpl)
    return h5py.File(fid)


def require_group(parent: h5py.Group, path: str) -> h5py.Group:
    """Get or create the group ``path`` below ``parent``, every level without timestamps."""
    gcpl = h5py.h5p.create(h5py.h5p.GROUP_CREATE)
    gcpl.set_obj_track_times(False)
    group = parent
    for part in (p for p in path.split("/") if p):
        if part not in group:
            # h5py's create_group has no track_times switch; the low-level call takes a gcpl.
            h5py.h5g.create(group.id, part.encode("utf-8"), gcpl=gcpl)
        group = group[part]
        if not isinstance(group, h5py.Group):
            raise ValueError(f"{path!r}: {group.name!r} is a dataset, not a group")
    return group


def write_array(parent: h5py.Group, path: str, array: np.ndarray, compression: str | None = None,
                gzip_level: int = 4) -> h5py.Dataset:
    """Create dataset ``path`` (intermediate groups included) with fixed, timestamp-free properties."""
    array = np.asarray(array)
    group_path, _, leaf = path.rpartition("/")
    group = require_group(parent, group_path)
    kwargs: dict[str, Any] = {}
    if compression == "gzip" and array.ndim > 0 and array.size > 0:  # scalars cannot be chunked
        # Chunk shape guessed by h5py from shape and dtype only: deterministic.
        kwargs = dict(compression="gzip", compression_opts=gzip_level, shuffle=True, chunks=True)
    return group.create_dataset(leaf, data=array, track_times=False, **kwargs)


def attr_value(value: Any) -> Any:
    """Normalise an attribute value to what HDF5 stores, the same way on every write.

    str -> UTF-8 string; bool/int/float -> numpy bool/int64/float64; numeric lists and arrays ->
    arrays; a dict (or a list of non-numbers) -> its JSON text, keys sorted (e.g. params).
    """
    if isinstance(value, str):
        return value
    if isinstance(value, (bool, np.bool_)):
        return np.bool_(value)
    if isinstance(value, (int, np.integer)):
        return np.int64(value)
    if isinstance(value, (float, np.floating)):
        return np.float64(value)
    if isinstance(value, np.ndarray) or (isinstance(value, (list, tuple)) and value
                                         and all(isinstance(v, (bool, int, float, np.number)) for v in value)):
        arr = np.asarray(value)
        if arr.dtype.kind not in _ARRAY_KINDS:
            raise TypeError(f"attribute array of dtype {arr.dtype} is not storable")
        return arr
    if isinstance(value, (dict, list, tuple)):
        return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False)
    raise TypeError(f"attribute value {value!r} ({type(value).__name__}) is not storable")


def _attr_equal(got: Any, want: Any) -> bool:
    if isinstance(want, str) or isinstance(got, (str, bytes)):
        got = got.decode("utf-8") if isinstance(got, bytes) else got
        return isinstance(got, str) and isinstance(want, str) and got == want
    got, want = np.asarray(got), np.asarray(want)
    return got.shape == want.shape and got.dtype.kind == want.dtype.kind and bool(np.array_equal(got, want))


def _set_attrs(obj: h5py.HLObject, attrs: Mapping[str, Any]) -> None:
    for key in sorted(attrs):  # sorted: attribute storage order is part of the bytes
        obj.attrs[key] = attr_value(attrs[key])


def _datasets(f: h5py.File) -> list[tuple[str, h5py.Dataset]]:
    found: list[tuple[str, h5py.Dataset]] = []
    f.visititems(lambda name, obj: found.append((name, obj)) if isinstance(obj, h5py.Dataset) else None)
    return sorted(found, key=lambda t: t[0])


def _content_digest(f: h5py.File) -> tuple[int, str]:
    """(dataset count, SHA-256 over each dataset's path, dtype, shape and C-order bytes, sorted by path)."""
    h = hashlib.sha256()
    datasets = _datasets(f)
    for name, ds in datasets:
        data = np.ascontiguousarray(ds[()])
        h.update(f"{name}\0{data.dtype.str}\0{data.shape}\0".encode("utf-8"))
        h.update(data.tobytes())
    return len(datasets), h.hexdigest()


def _fsync(path: Path, directory: bool = False) -> None:
    try:
        fd = os.open(path, os.O_RDONLY | (getattr(os, "O_DIRECTORY", 0) if directory else 0))
    except OSError:
        return  # e.g. a folder that cannot be opened on this platform: best effort
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def _check_path(path: str, what: str) -> None:
    parts = path.split("/")
    if not path or not all(_PART_RE.match(p) for p in parts):
        raise ValueError(f"{what} {path!r}: use slash-separated names of [A-Za-z0-9_.-], no leading '/'")


# --------------------------------------------------------------------------------------------
# the store
# --------------------------------------------------------------------------------------------


class ShardStore:
    """A folder of ``<name>.h5`` shards, each written atomically and checked before it is trusted."""

    def __init__(self, root: str | Path, compression: Literal["gzip"] | None = None, gzip_level: int = 4) -> None:
        if compression not in (None, "gzip"):
            raise ValueError(f"compression must be None or 'gzip', got {compression!r}")
        self.root = Path(root)
        self.compression = compression  # None: contiguous raw data; "gzip": chunked, shuffled, deflated
        self.gzip_level = gzip_level

    # -- names and paths ---------------------------------------------------------------------

    def path(self, name: str) -> Path:
        """Final path of shard ``name``."""
        if not _NAME_RE.match(name) or name.endswith(".tmp"):
            raise ValueError(f"shard name {name!r}: use [A-Za-z0-9_.-], starting with a letter or digit")
        return self.root / f"{name}{SUFFIX}"

    def names(self) -> list[str]:
        """Names of all final shard files present (complete or not), sorted; temp files excluded."""
        if not self.root.is_dir():
            return []
        return sorted(p.name[: -len(SUFFIX)] for p in self.root.iterdir()
                      if p.name.endswith(SUFFIX) and not p.name.startswith(".") and p.is_file())

    def temp_files(self) -> list[Path]:
        """Temp files left by writers (killed ones, or one running right now)."""
        if not self.root.is_dir():
            return []
        # atomic_path names them ".<name>.h5.<random>.tmp": hidden, so never listed by names().
        return sorted(p for p in self.root.iterdir()
                      if p.name.startswith(".") and p.name.endswith(".tmp") and f"{SUFFIX}." in p.name)

    # -- checking ------------------------------------------------------------------------------

    def validate(self, name: str, deep: bool = False, expect_attrs: Mapping[str, Any] | None = None) -> None:
        """Raise :class:`CorruptShardError` unless shard ``name`` is complete and trustworthy.

        Always: the file exists, opens as HDF5 (a truncated file fails here: its stored end of file
        lies past the real one), carries the completion marker, and holds the recorded number of
        datasets. ``deep``: also re-hash every dataset against the recorded checksum (reads all
        data). ``expect_attrs``: root attributes that must match (e.g. params, seed, version), so a
        shard made with other params is treated as stale, not silently mixed in.
        """
        path = self.path(name)
        if not path.is_file():
            raise CorruptShardError(name, f"missing: {path}")
        try:
            with h5py.File(path, "r") as f:
                attrs = f.attrs
                if not bool(attrs.get(MARKER, False)):
                    raise CorruptShardError(name, f"no completion marker attrs[{MARKER!r}] (unfinished write?): {path}")
                if NUM_ARRAYS not in attrs or CHECKSUM not in attrs:
                    raise CorruptShardError(name, f"marker without {NUM_ARRAYS!r}/{CHECKSUM!r}: {path}")
                if deep:
                    count, digest = _content_digest(f)
                    if digest != attrs[CHECKSUM]:
                        raise CorruptShardError(name, f"content checksum mismatch (corrupt data): {path}")
                else:
                    count = len(_datasets(f))
                if count != int(attrs[NUM_ARRAYS]):
                    raise CorruptShardError(name, f"{count} datasets, marker says {int(attrs[NUM_ARRAYS])}: {path}")
                for key, want in (expect_attrs or {}).items():
                    if key not in attrs:
                        raise CorruptShardError(name, f"stale: attribute {key!r} missing: {path}")
                    if not _attr_equal(attrs[key], attr_value(want)):
                        raise CorruptShardError(name, f"stale: attribute {key!r} differs from this run's: {path}")
        except CorruptShardError:
            raise
        except Exception as e:  # noqa: BLE001 - OSError (truncated, not HDF5), KeyError in broken metadata, ...
            raise CorruptShardError(name, f"unreadable ({type(e).__name__}: {e}): {path}") from e

    def is_complete(self, name: str, deep: bool = False, expect_attrs: Mapping[str, Any] | None = None) -> bool:
        """Whether :meth:`validate` passes."""
        try:
            self.validate(name, deep=deep, expect_attrs=expect_attrs)
        except CorruptShardError:
            return False
        return True

    def scan(self, deep: bool = False, expect_attrs: Mapping[str, Any] | None = None
             ) -> tuple[list[str], list[tuple[str, str]]]:
        """Check every shard file present: (complete names, [(bad name, reason), ...]), both sorted."""
        complete, bad = [], []
        for name in self.names():
            try:
                self.validate(name, deep=deep, expect_attrs=expect_attrs)
                complete.append(name)
            except CorruptShardError as e:
                bad.append((name, e.reason))
        return complete, bad

    def remove_stale_temps(self) -> list[Path]:
        """Delete temp files of killed writers; returns them. Call only while no writer runs."""
        removed = self.temp_files()
        for p in removed:
            p.unlink(missing_ok=True)
        return removed

    # -- writing and reading -------------------------------------------------------------------

    @contextmanager
    def open_for_write(self, name: str) -> Iterator[h5py.File]:
        """Yield a new HDF5 file under a temp name; on clean exit mark it complete and rename it.

        Inside the block write datasets with :func:`write_array` and groups with
        :func:`require_group` (h5py's own ``create_group`` adds timestamps only with newer
        formats, but these helpers keep the bytes reproducible by construction). If the block
        raises, the temp file is deleted and any previous ``<name>.h5`` is left untouched.
        """
        final = self.path(name)
        with atomic_path(final) as tmp:
            f = _create_file(tmp)
            try:
                yield f
                count, digest = _content_digest(f)  # read back: hashes what is really in the file
                f.attrs[NUM_ARRAYS] = np.int64(count)
                f.attrs[CHECKSUM] = digest
                f.attrs[MARKER] = np.bool_(True)  # last: a file with the marker was fully written
            finally:
                f.close()
            _fsync(tmp)  # data on disk before the rename makes it visible (power loss safety)
        _fsync(final.parent, directory=True)  # and the rename itself

    def write(self, name: str, data: ShardData, attrs: Mapping[str, Any] | None = None) -> Path:
        """Atomically write ``data`` as shard ``name``; ``attrs`` are added to the root attributes."""
        if not isinstance(data, ShardData):
            raise TypeError(f"shard {name!r}: expected ShardData, got {type(data).__name__}")
        root_attrs = dict(data.attrs.get("", {}))
        for key, value in (attrs or {}).items():
            if key in root_attrs and not _attr_equal(attr_value(root_attrs[key]), attr_value(value)):
                raise ValueError(f"shard {name!r}: root attribute {key!r} set both by the caller and the worker")
            root_attrs[key] = value
        bad = [k for k in root_attrs if k in RESERVED_ATTRS]
        if bad:
            raise ValueError(f"shard {name!r}: attribute names {bad} are reserved by the store")
        arrays = {}
        for path, array in data.arrays.items():
            _check_path(path, f"shard {name!r}: dataset")
            arr = np.asarray(array)
            if arr.dtype.kind not in _ARRAY_KINDS:
                raise TypeError(f"shard {name!r}: dataset {path!r} has dtype {arr.dtype}; "
                                f"use numeric, bool or fixed-length bytes arrays")
            arrays[path] = arr
        for path in data.attrs:
            if path:
                _check_path(path, f"shard {name!r}: attribute owner")

        with self.open_for_write(name) as f:
            for path in sorted(arrays):  # sorted: object creation order is part of the bytes
                write_array(f, path, arrays[path], self.compression, self.gzip_level)
            for path in sorted(data.attrs):
                if not path:
                    continue
                if path not in f:
                    raise ValueError(f"shard {name!r}: attributes for {path!r}, which is no dataset or group")
                _set_attrs(f[path], data.attrs[path])
            _set_attrs(f, root_attrs)
        return self.path(name)

    def read(self, name: str, deep: bool = False) -> ShardData:
        """Validate and load a whole shard (for tests, tools, small shards)."""
        self.validate(name, deep=deep)
        with h5py.File(self.path(name), "r") as f:
            arrays = {p: ds[()] for p, ds in _datasets(f)}
            attrs: dict[str, dict[str, Any]] = {"": {k: v for k, v in f.attrs.items() if k not in RESERVED_ATTRS}}
            f.visititems(lambda p, obj: attrs.__setitem__(p, dict(obj.attrs)) if len(obj.attrs) else None)
        return ShardData(arrays=arrays, attrs=attrs)


# --------------------------------------------------------------------------------------------
# the driver
# --------------------------------------------------------------------------------------------


@dataclass
class BuildReport:
    """What :func:`build_shards` did (all lists sorted by name)."""

    built: list[str]  # computed and written by this run
    skipped: list[str]  # already complete and matching the attrs: resumed, not recomputed
    regenerated: list[tuple[str, str]]  # (name, reason): bad shards found, deleted, rebuilt (also in built)
    removed_temps: list[str]  # temp files left by killed writers, deleted
    unexpected: list[str]  # shard files in the folder that are not among this run's units (left alone)


def build_shards(store: ShardStore, units: Sequence[tuple[str, Any]], worker_fn: Callable[[Any], ShardData],
                 executor_cfg: ExecutorConfig, attrs: Mapping[str, Any], *, deep_verify: bool = True,
                 desc: str = "shards", progress: bool = True) -> BuildReport:
    """Make sure every ``(name, item)`` unit has a complete shard ``name`` = ``worker_fn(item)``.

    Resume: complete shards whose root attributes match ``attrs`` and whose content matches its
    recorded checksum (``deep_verify``, default) are skipped. Every other file found for a unit
    (truncated, unmarked, corrupt, stale) is reported by name with a warning, deleted and regenerated. The rest runs through the executor; each result is written as soon
    as it arrives, so a run killed at any point loses only the shards in flight.

    Who writes: the parent process. Workers only compute and return arrays, so (1) a Ray worker on
    another node needs no access to the store's folder (the driver's workspace, a DVC output),
    (2) exactly one process ever writes into the folder (no HDF5 locking between writers, temp
    cleanup is safe), and (3) the write path is the same for every backend and worker count, which
    keeps the bytes identical. The cost, pickling each shard's arrays back once, is small next to
    simulating it; workers keep computing while the parent writes.

    ``attrs`` (e.g. ``{"params": {...}, "seed": 7}``; dicts are stored as JSON) go on every
    file's root, plus ``have_version`` (``have.__version__``) and ``shard`` (its name).
    """
    from have import __version__

    names = [name for name, _ in units]
    dup = sorted({n for n in names if names.count(n) > 1})
    if dup:
        raise ValueError(f"duplicate shard names: {dup}")
    for name in names:
        store.path(name)  # validates the name before any work
    common = {**dict(attrs), "have_version": __version__}
    bad_keys = [k for k in common if k in RESERVED_ATTRS or k == "shard"]
    if bad_keys:
        raise ValueError(f"attribute names {bad_keys} are reserved by the store")

    removed = [p.name for p in store.remove_stale_temps()]
    for p in removed:
        log.warning("removed temp file of an interrupted write: %s", store.root / p)

    skipped: list[str] = []
    regenerated: list[tuple[str, str]] = []
    todo: list[tuple[str, Any]] = []
    for name, item in units:
        if not store.path(name).exists():
            todo.append((name, item))
            continue
        try:
            store.validate(name, deep=deep_verify, expect_attrs=common)
            skipped.append(name)
        except CorruptShardError as e:
            msg = f"bad shard {name!r}: {e.reason}; regenerating it"
            log.warning(msg)
            warnings.warn(msg, RuntimeWarning, stacklevel=2)
            regenerated.append((name, e.reason))
            store.path(name).unlink()  # never left for a reader while it is being rebuilt
            todo.append((name, item))

    wanted = set(names)
    unexpected = [n for n in store.names() if n not in wanted]
    if unexpected:
        log.warning("%d shard file(s) in %s are not part of this build (left alone): %s",
                    len(unexpected), store.root, unexpected[:10])

    built: list[str] = []
    for index, data in run_tasks(worker_fn, [item for _, item in todo], executor_cfg, desc=desc, progress=progress):
        name = todo[index][0]
        store.write(name, data, {**common, "shard": name})
        built.append(name)

    return BuildReport(built=sorted(built), skipped=sorted(skipped), regenerated=sorted(regenerated),
                       removed_temps=sorted(removed), unexpected=unexpected)
