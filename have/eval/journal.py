"""Finished evaluation episodes on disk, so that a killed evaluation resumes without re-running them.

:func:`have.eval.rollout.run_episodes` with ``journal=PATH`` appends the records of each executor
task (one policy on one object, every trial) as soon as it finishes, and on the next call takes the
tasks found there instead of running them again. The records are JSON, which gives Python floats
back bit for bit, so the resumed stage writes the CSV of a run that never stopped (wall times
aside: a journalled episode keeps the times of the run that played it).

The file is JSON lines: first ``{"key": K}``, then ``{"group": G, "records": [...]}`` per finished
task. ``K`` digests what every record depends on besides its own task: the source of the ``have``
package and the files of the task's checkpoints (``<models>/<kind>/<task>/``, plus any override
path). ``G`` digests the task itself (its specs, env settings, steps, seed, device, viewpoint). A
journal with another key is discarded with a message; a torn last line (a kill while writing)
is dropped. The caller deletes the journal once its own outputs are written.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any, Iterable

__all__ = ["EpisodeJournal", "inputs_key"]


def _update_with_files(h: "hashlib._Hash", files: Iterable[Path], root: Path) -> None:
    for f in files:
        rel = f.relative_to(root) if f.is_relative_to(root) else f
        h.update(f"{rel}\0".encode() + f.read_bytes() + b"\0")


def inputs_key(models_root: str | Path, task: str, override_files: Iterable[str | Path] = ()) -> str:
    """SHA-256 of the ``have`` sources and of the task's checkpoint files (module doc)."""
    import have

    pkg = Path(have.__file__).resolve().parent
    root = Path(models_root).resolve()
    h = hashlib.sha256()
    _update_with_files(h, sorted(pkg.rglob("*.py")), pkg)
    _update_with_files(h, sorted(f for kind in sorted(root.glob(f"*/{task}")) for f in kind.rglob("*") if f.is_file()),
                       root)
    _update_with_files(h, sorted(Path(p).resolve() for p in override_files if Path(p).is_file()), root)
    return h.hexdigest()


class EpisodeJournal:
    """The journal at ``path`` for inputs ``key`` (module doc)."""

    def __init__(self, path: str | Path, key: str):
        self.path = Path(path)
        self.key = key

    def load(self) -> dict[str, list[dict[str, Any]]]:
        """{group digest: records} of the finished tasks; the file is rewritten with exactly those
        (a torn line dropped, another key's journal started afresh)."""
        done: dict[str, list[dict[str, Any]]] = {}
        if self.path.exists():
            lines = self.path.read_text().splitlines()
            try:
                head = json.loads(lines[0]) if lines else {}
            except json.JSONDecodeError:
                head = {}
            if head.get("key") == self.key:
                for line in lines[1:]:
                    try:
                        entry = json.loads(line)
                    except json.JSONDecodeError:
                        break  # written while the process died; everything after it is unreadable too
                    done[entry["group"]] = entry["records"]
            else:
                print(f"{self.path}: written for other code, checkpoints or settings; its episodes are run again",
                      flush=True)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        tmp = self.path.with_name(self.path.name + ".tmp")
        tmp.write_text("".join(json.dumps(x) + "\n" for x in
                               [{"key": self.key}] + [{"group": g, "records": r} for g, r in done.items()]))
        os.replace(tmp, self.path)
        return done

    def append(self, group: str, records: list[dict[str, Any]]) -> None:
        """Add one finished task; on disk before this returns."""
        with open(self.path, "a") as f:
            f.write(json.dumps({"group": group, "records": records}) + "\n")
            f.flush()
            os.fsync(f.fileno())
