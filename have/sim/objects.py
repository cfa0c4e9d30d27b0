"""What the simulator needs to know about an articulated object, independent of where it came from.

Procedural objects, multimodal doors, PartNet-Mobility folders and plain URDF files all become an
:class:`ArticulatedObject`; the environment (``have.sim.articulated``) only ever sees this.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Literal

JointKind = Literal["revolute", "prismatic", "lift"]  # "lift": the pick-up task's pseudo-joint (have.uneven)


@dataclass(frozen=True)
class JointInfo:
    """One movable joint that a task may ask to open."""

    name: str  # joint name as written in the URDF
    link: str  # name of the child link (the moving part)
    kind: JointKind  # revolute (rad) or prismatic (m)
    lower: float  # URDF lower limit
    upper: float  # URDF upper limit
    closed: float  # joint value of the fully closed part; usually `lower`, not always
    open: float  # joint value of the fully open part: the limit farther from `closed`

    def opened_fraction(self, q: float) -> float:
        """Fraction of the way from closed to open; 0 closed, 1 fully open (not clipped)."""
        span = self.open - self.closed
        return 0.0 if span == 0 else (q - self.closed) / span


@dataclass(frozen=True)
class ArticulatedObject:
    """An object the environment can load: a URDF plus the joints to open."""

    id: str  # unique id: "<category>_<index>" for procedural objects, folder name for PartNet
    category: str  # semantic category, e.g. "microwave"
    urdf: Path  # absolute path of the URDF file
    joints: tuple[JointInfo, ...]  # movable target joints, evaluated one at a time
    source: Literal["procedural", "door", "partnet", "urdf", "uneven"] = "procedural"
    split: str | None = None  # e.g. "train" / "test" within a task; None when not indexed
    geometry: str | None = None  # doors: id shared by all variants of one geometry
    mode: str | None = None  # doors: "push", "pull", "push-left", ... ; None elsewhere
    meta: dict = field(default_factory=dict, compare=False, hash=False)  # free-form extras

    def joint(self, name: str | None = None) -> JointInfo:
        """The named target joint, or the first one; a clear error lists the valid names."""
        if name is None:
            return self.joints[0]
        for j in self.joints:
            if j.name == name:
                return j
        valid = ", ".join(j.name for j in self.joints) or "(none)"
        raise KeyError(f"object {self.id!r} has no movable joint {name!r}; valid: {valid}")

    def to_dict(self, relative_to: Path | None = None) -> dict:
        """JSON-ready dict; the URDF path is made relative to `relative_to` when given and the file
        lies under it (a user's PartNet-Mobility folder elsewhere keeps its absolute path)."""
        d = asdict(self)
        inside = relative_to is not None and Path(self.urdf).is_relative_to(relative_to)
        d["urdf"] = str(self.urdf.relative_to(relative_to) if inside else self.urdf)
        d["joints"] = [asdict(j) for j in self.joints]
        return d

    @classmethod
    def from_dict(cls, d: dict, root: Path | None = None) -> "ArticulatedObject":
        """Inverse of :meth:`to_dict`; a relative URDF path is resolved against `root`."""
        d = dict(d)
        urdf = Path(d.pop("urdf"))
        if root is not None and not urdf.is_absolute():
            urdf = (root / urdf).resolve()
        joints = tuple(JointInfo(**j) for j in d.pop("joints"))
        return cls(urdf=urdf, joints=joints, **d)
