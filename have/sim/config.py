"""Configuration dataclasses of the simulation (params.yaml ``env:``, ``assets:``, ``oracle:``),
without pybullet.

:func:`have.config.load_params` checks params.yaml against them without loading the simulator.
The modules that use them re-export them: :mod:`have.sim.camera` (CameraConfig),
:mod:`have.sim.suction` (SuctionConfig), :mod:`have.sim.articulated` (EnvConfig),
:mod:`have.sim.assets` (AssetsConfig, HeldoutConfig, DoorsConfig, validate), :mod:`have.sim.oracle`
(OracleConfig).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Literal

from have.parsing import parse

__all__ = ["CameraConfig", "SuctionConfig", "EnvConfig", "HeldoutConfig", "DoorsConfig", "AssetsConfig", "validate",
           "OracleConfig"]

# the procedural categories, in build order (have.sim.procedural.CATEGORIES maps each to its sampler
# and checks at import that the two agree)
CATEGORY_NAMES = ("storage_furniture", "refrigerator", "microwave", "oven", "dishwasher", "washing_machine", "safe",
                  "box", "trash_can", "laptop", "table", "kitchen_pot", "bucket", "door", "window", "toilet", "kettle",
                  "stapler", "switch", "folding_chair", "phone")


# -- the environment (params.yaml ``env:``; have.sim.camera, .suction, .articulated) ------------

@dataclass
class CameraConfig:
    """Camera placement and optics. Angles in degrees, distances in metres."""

    radius_range: list[float] = field(default_factory=lambda: [2.6, 3.0])  # random views: r ~ U
    azimuth_range_deg: list[float] = field(default_factory=lambda: [30.0, 150.0])  # az ~ U
    elevation_range_deg: list[float] = field(default_factory=lambda: [30.0, 60.0])  # el ~ U
    fixed_radius: float = 2.8  # eval viewpoint radius
    fixed_azimuth_deg: float = 90.0  # eval viewpoint azimuth (90 = straight in front)
    fixed_elevation_deg: float = 45.0  # eval viewpoint elevation
    target_offset: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])  # look-at =
    # centre of the object's bounding box when closed + this offset
    fov_deg: float = 40.0  # vertical field of view; 2.8 m away it frames about 2 m
    near: float = 0.1  # clip planes of the projection
    far: float = 10.0


@dataclass
class SuctionConfig:
    """The suction gripper and the action primitive (SI units)."""

    offset: float = 0.2  # start distance from the action point along d_hat (m)
    speed: float = 0.4  # approach and pull speed (m/s)
    max_approach_steps: int = 500  # give up the approach after this many ticks
    pull_steps: int = 100  # ticks of pulling after attaching (100 * 0.4 / 240 = 0.167 m)
    max_force: float = 500.0  # N; finite so a pull against the joint slips instead of exploding
    mass: float = 10.0  # kg; heavy so the velocity-driven gripper drags the part
    half_extents: list[float] = field(default_factory=lambda: [0.01, 0.01, 0.02])  # box (m),
    # local z is the suction axis


@dataclass
class EnvConfig:
    """Articulated-object environment settings (``env:`` in params.yaml)."""

    points: int = 512  # points per observation (paper 1200; CPU default smaller)
    image_size: int = 128  # square depth/segmentation image side (px)
    time_step: float = 1.0 / 240.0  # physics tick (s)
    top_k: int = 5  # candidate contact points tried in order until one touches
    success_threshold: float = 0.9  # success when opened fraction >= this
    steps_to_open_threshold: float = 0.05  # "steps to open": first step with fraction > this
    merge_fixed_links: bool = True  # load with URDF_MERGE_FIXED_LINKS (see module doc)
    unstable_overshoot: float = 0.25  # |q| past a limit by more than this x range -> unstable
    oracle_probes: int = 32  # GT candidates dry-run per oracle step to skip blocked approaches
    camera: CameraConfig = field(default_factory=CameraConfig)
    suction: SuctionConfig = field(default_factory=SuctionConfig)

    @property
    def largest_flow(self) -> bool:
        """An action is the point of largest 3DAF (have.models.flow_action)."""
        return True

    @property
    def action_dir(self) -> None:
        """An action's direction is the flow's there (no fixed direction)."""
        return None


# -- the assets (params.yaml ``assets:``; have.sim.assets) ------------------------------------------

@dataclass(frozen=True)
class HeldoutConfig:
    train_categories: list[str]  # categories seen in training (all their instances)
    test_categories: list[str]  # unseen categories evaluated (all their instances); disjoint from train


@dataclass(frozen=True)
class DoorsConfig:
    geometries: int  # number of door geometries; each gives 2 (handle) or 4 (no handle) variants
    handle_fraction: float  # probability that a geometry has a handle
    train_fraction: float  # fraction of geometries (with all their variants) in the train split


@dataclass(frozen=True)
class AssetsConfig:
    seed: int  # root seed of every sampled dimension, layout and split
    source: Literal["procedural", "partnet"]  # where the fullset / heldout objects come from (doors stay procedural)
    partnet_root: str  # source "partnet": folder of PartNet-Mobility objects (<id>/ or <Category>/<id>/)
    partnet_parts: list[str]  # source "partnet": joints kept are those of parts whose semantic name
    # contains one of these words ([] = every movable joint)
    partnet_split: str  # source "partnet": UMPNet-layout split file (docs/partnet.md); "" = seeded splits
    categories: list[str]  # categories to build (procedural: CATEGORY_NAMES) or to keep (partnet)
    instances_per_category: int  # instances of each category (partnet: at most; 0 = all) ...
    instances_override: dict[str, int]  # ... except these (category -> count)
    train_fraction: float  # fullset task: fraction of each category's instances in train
    min_diagonal: float  # m; objects whose closed bbox diagonal is smaller are scaled up to it; 0 = real sizes
    heldout: HeldoutConfig  # heldout task: train/test categories
    doors: DoorsConfig  # multimodal doors task

    def __post_init__(self) -> None:
        validate(self)

    @classmethod
    def from_dict(cls, d: dict) -> "AssetsConfig":
        """Strict construction from a params.yaml section: unknown/missing keys and wrong types
        raise an error naming the key."""
        return parse(cls, d, "assets")

    def to_dict(self) -> dict:
        return asdict(self)

    def count(self, category: str) -> int:
        return self.instances_override.get(category, self.instances_per_category)

    def provenance(self) -> dict:
        """The keys that built the assets (index.json's ``config``): the PartNet keys only when
        they were used, so a procedural build is the same file whatever they say."""
        d = self.to_dict()
        if self.source == "procedural":
            for k in ("source", "partnet_root", "partnet_parts", "partnet_split"):
                d.pop(k)
        return d


def validate(cfg: AssetsConfig) -> None:
    def bad(msg: str) -> None:
        raise ValueError(f"assets config: {msg}")

    if cfg.source not in ("procedural", "partnet"):
        bad(f"unknown source {cfg.source!r}; valid: procedural, partnet")
    for c in cfg.categories:  # PartNet's names are checked when the root is read (have.sim.partnet_assets)
        if cfg.source == "procedural" and c not in CATEGORY_NAMES:
            bad(f"unknown category {c!r} in categories; valid: {', '.join(CATEGORY_NAMES)}")
    if cfg.source == "partnet" and not cfg.partnet_root:
        bad("source partnet needs partnet_root, the folder of PartNet-Mobility objects")
    if len(set(cfg.categories)) != len(cfg.categories):
        bad("categories has duplicates")
    least = 0 if cfg.source == "partnet" else 1  # partnet: 0 = every instance found
    for c, n in cfg.instances_override.items():
        if c not in cfg.categories:
            bad(f"instances_override names {c!r}, which is not in categories")
        if n < least:
            bad(f"instances_override[{c!r}] must be >= {least} with source {cfg.source}, got {n}")
    if cfg.instances_per_category < least:
        bad(f"instances_per_category must be >= {least} with source {cfg.source}, got {cfg.instances_per_category}")
    if not 0.0 < cfg.train_fraction < 1.0:
        bad(f"train_fraction must be in (0, 1), got {cfg.train_fraction}")
    if cfg.min_diagonal < 0:
        bad(f"min_diagonal must be >= 0, got {cfg.min_diagonal}")
    for key in ("train_categories", "test_categories"):
        for c in getattr(cfg.heldout, key):
            if c not in cfg.categories:
                bad(f"heldout.{key} names {c!r}, which is not in categories")
    both = set(cfg.heldout.train_categories) & set(cfg.heldout.test_categories)
    if both:
        bad(f"heldout train and test categories overlap: {', '.join(sorted(both))}")
    if cfg.doors.geometries < 0:
        bad(f"doors.geometries must be >= 0, got {cfg.doors.geometries}")
    if not 0.0 <= cfg.doors.handle_fraction <= 1.0:
        bad(f"doors.handle_fraction must be in [0, 1], got {cfg.doors.handle_fraction}")
    if not 0.0 < cfg.doors.train_fraction < 1.0:
        bad(f"doors.train_fraction must be in (0, 1), got {cfg.doors.train_fraction}")


# -- the oracle check (params.yaml ``oracle:``; have.sim.oracle) ------------------------------------

@dataclass(frozen=True)
class OracleConfig:
    """The oracle check of the ``assets`` stage (``oracle:`` in params.yaml)."""

    seed: int  # root seed of the episodes (viewpoints, point subsampling)
    steps: int  # step budget per episode (paper: 30)
    viewpoint: Literal["random", "fixed"]  # camera: the fixed evaluation view or random data views
    min_success: float  # oracle success rate every category should reach; the stage warns below it

    def __post_init__(self) -> None:
        if self.steps < 1:
            raise ValueError(f"steps must be >= 1, got {self.steps}")
        if not 0.0 <= self.min_success <= 1.0:
            raise ValueError(f"min_success must be in [0, 1], got {self.min_success}")
