"""Configuration of the uneven-object pick-up task (params.yaml ``uneven:``), without pybullet.

Sections: ``uneven.objects`` (:class:`UnevenObjectsConfig`, the rod set and the unseen set) and
``uneven.env`` (:class:`UnevenEnvConfig`, supports, spatula and the lift). The task and its numbers
are described in docs/uneven.md.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from have.parsing import parse
from have.sim.config import CameraConfig

__all__ = ["UnevenObjectsConfig", "UnevenEnvConfig", "UnevenAnalysisConfig", "UnevenConfig", "UNEVEN_CATEGORIES", "uneven_camera"]

# categories of the unseen set, in build order (the rod set is category "rod" too)
UNEVEN_CATEGORIES = ("rod", "complex_bookmark", "irregular_bookmark", "knife")


@dataclass(frozen=True)
class UnevenObjectsConfig:
    """The objects (paper App. E.1, "Uneven Object Pick-up"). Lengths in metres, masses in kg."""

    seed: int = 0  # root seed of every sampled size, shape and centre of mass of the unseen set
    rod_size: list[float] = field(default_factory=lambda: [1.0, 0.04, 0.02])  # ambiguous rods: L, width, height
    rod_mass: float = 1.0  # every object's mass
    rod_alphas: list[float] = field(default_factory=lambda: [round(-0.8 + 0.1 * k, 1) for k in range(17)])
    # ambiguous rods: CoM at alpha * L / 2 along the rod, one rod per alpha (paper: -0.8..0.8 step 0.1)
    unseen_counts: dict[str, int] = field(default_factory=lambda: {
        "rod": 40, "complex_bookmark": 20, "irregular_bookmark": 20, "knife": 20})  # unseen set: instances per category
    length_range: list[float] = field(default_factory=lambda: [0.4, 1.0])  # unseen objects: L ~ U
    rod_width_range: list[float] = field(default_factory=lambda: [0.02, 0.05])  # unseen rods: width ~ U,
    # height ~ U(0.5, 1) x width (height <= width)
    com_margin: float = 0.05  # unseen CoM along the length ~ U(+-(0.45 L - com_margin))

    def __post_init__(self) -> None:
        if len(self.rod_size) != 3 or min(self.rod_size) <= 0:
            raise ValueError(f"uneven.objects.rod_size must be three positive lengths, got {self.rod_size}")
        if self.rod_mass <= 0:
            raise ValueError(f"uneven.objects.rod_mass must be > 0, got {self.rod_mass}")
        if not self.rod_alphas or any(abs(a) >= 0.9 for a in self.rod_alphas):
            raise ValueError(f"uneven.objects.rod_alphas must be non-empty with |alpha| < 0.9 (the supports sit "
                             f"at 0.45 L), got {self.rod_alphas}")
        unknown = sorted(set(self.unseen_counts) - set(UNEVEN_CATEGORIES))
        if unknown:
            raise ValueError(f"uneven.objects.unseen_counts: unknown categories {unknown}; "
                             f"valid: {', '.join(UNEVEN_CATEGORIES)}")
        if any(n < 0 for n in self.unseen_counts.values()):
            raise ValueError(f"uneven.objects.unseen_counts must be >= 0, got {self.unseen_counts}")
        lo, hi = self.length_range
        if not 0.2 <= lo <= hi:
            raise ValueError(f"uneven.objects.length_range must satisfy 0.2 <= lo <= hi, got {self.length_range}")
        if not 0 < self.rod_width_range[0] <= self.rod_width_range[1]:
            raise ValueError(f"uneven.objects.rod_width_range must be 0 < lo <= hi, got {self.rod_width_range}")
        if not 0 <= self.com_margin < 0.45 * lo:
            raise ValueError(f"uneven.objects.com_margin must be in [0, 0.45 x shortest length), got {self.com_margin}")


def uneven_camera() -> CameraConfig:
    """The camera of the pick-up scene: beside the object (which lies along x), looking down at 45 deg."""
    return CameraConfig(radius_range=[1.6, 2.0], azimuth_range_deg=[-20.0, 20.0], elevation_range_deg=[35.0, 60.0],
                        fixed_radius=1.8, fixed_azimuth_deg=0.0, fixed_elevation_deg=45.0)


@dataclass(frozen=True)
class UnevenEnvConfig:
    """The pick-up scene and its lift (SI units). Object frame: long axis x, up z."""

    points: int = 512  # points per observation
    image_size: int = 128  # depth/segmentation image side (px); ~1.4 cm per pixel along a 1 m rod
    time_step: float = 1.0 / 240.0  # physics tick (s)
    gravity: float = 9.81  # m/s^2
    support_at: float = 0.45  # the two supports are centred at +-support_at x L under the object
    support_size: list[float] = field(default_factory=lambda: [0.04, 0.2, 0.1])  # each support box: x, y, z
    friction: float = 0.8  # lateral friction of object, supports and spatula
    spatula_size: list[float] = field(default_factory=lambda: [0.06, 0.2, 0.008])  # plate: along the
    # object, across, thickness; its length along the object sets how close to the CoM a lift must be
    lift_height: float = 0.06  # how far the spatula rises (m)
    lift_speed: float = 0.2  # m/s
    settle_steps: int = 30  # ticks held at the top before the outcome is read
    max_force: float = 2000.0  # N the spatula's drive may apply
    tilt_threshold: float = 0.01  # rad; a lift with |tilt| above it fails (paper Sec. 6.2)
    rise_threshold: float = 0.01  # m; a lift that raises the CoM less fails (paper Sec. 6.2)
    top_k: int = 1  # candidate lift points per action (the spatula lifts once: only the first is used)
    camera: CameraConfig = field(default_factory=uneven_camera)

    # read by the shared episode loop (have.eval.rollout), which was written for articulated objects:
    # a lifted object has "opened fraction" 1, otherwise 0
    @property
    def success_threshold(self) -> float:
        return 1.0

    @property
    def steps_to_open_threshold(self) -> float:
        return 0.5

    @property
    def largest_flow(self) -> bool:
        """An action is the point of *smallest* pick-up flow (nearest the CoM; have.models.flow_action)."""
        return False

    @property
    def action_dir(self) -> tuple[float, float, float]:
        """Every lift goes straight up."""
        return (0.0, 0.0, 1.0)

    def __post_init__(self) -> None:
        if self.points < 1 or self.image_size < 16:
            raise ValueError(f"uneven.env: points must be >= 1 and image_size >= 16, got {self.points}, "
                             f"{self.image_size}")
        if not 0.3 <= self.support_at < 0.5:
            raise ValueError(f"uneven.env.support_at must be in [0.3, 0.5), got {self.support_at}")
        if self.lift_height <= self.rise_threshold:
            raise ValueError(f"uneven.env.lift_height ({self.lift_height}) must exceed rise_threshold "
                             f"({self.rise_threshold}), or no lift can succeed")
        for name in ("support_size", "spatula_size"):
            v = getattr(self, name)
            if len(v) != 3 or min(v) <= 0:
                raise ValueError(f"uneven.env.{name} must be three positive lengths, got {v}")


@dataclass(frozen=True)
class UnevenAnalysisConfig:
    """The ``analysis_uneven`` stage: which episodes the figure draws (every rod episode is counted)."""

    policies: list[str] = field(default_factory=lambda: ["cond_diffusion", "have_cond"])  # panels, side by side
    example: str = "rod_a+0.3"  # the rod whose episode the figure shows (fixed in advance, not picked by outcome)
    trial: int = 0  # and which trial of it

    def __post_init__(self) -> None:
        if not self.policies:
            raise ValueError("uneven.analysis.policies must name at least one policy")
        if self.trial < 0:
            raise ValueError(f"uneven.analysis.trial must be >= 0, got {self.trial}")


@dataclass(frozen=True)
class UnevenConfig:
    """params.yaml ``uneven:``."""

    objects: UnevenObjectsConfig  # the rod set and the unseen set
    env: UnevenEnvConfig  # the pick-up scene
    analysis: UnevenAnalysisConfig  # the CoM-interval figure

    @classmethod
    def from_dict(cls, d: dict) -> "UnevenConfig":
        return parse(cls, d, "uneven")

    def to_dict(self) -> dict:
        return asdict(self)
