"""Depth + link-segmentation camera: a partial object point cloud with per-point link ids.

Rendering uses PyBullet's CPU TinyRenderer (no GPU, no display), so it works anywhere and is
bitwise deterministic on one machine.

Viewpoint convention (objects face -x, z up, see ``have.sim.fixtures``): the camera sits on a
sphere around a look-at target at

    eye = target + r * (-sin(az) cos(el), cos(az) cos(el), sin(el))

so azimuth 90 deg is straight in front of the object (on its -x side), 30 and 150 deg are
60 deg to either side, and elevation is the angle above the horizontal plane. The fixed eval
viewpoint (2.8 m, az 90, el 45) is FlowBot3D's default camera at (-2, 0, 2) around the target.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from have.sim.config import CameraConfig

# PyBullet packs segmentation as objectUid + ((linkIndex + 1) << 24); -1 is background.
_UID_MASK = (1 << 24) - 1


@dataclass(frozen=True)
class Viewpoint:
    """A camera position on the sphere around the look-at target."""

    radius: float
    azimuth_deg: float
    elevation_deg: float

    def eye(self, target: np.ndarray) -> np.ndarray:
        """Camera position (3,) for look-at point `target` (3,)."""
        az, el = np.deg2rad(self.azimuth_deg), np.deg2rad(self.elevation_deg)
        d = np.array([-np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)])
        return np.asarray(target, dtype=np.float64) + self.radius * d


def sample_viewpoint(rng: np.random.Generator, cfg: CameraConfig) -> Viewpoint:
    """Random data viewpoint: radius, azimuth and elevation each uniform in their ranges."""
    r = rng.uniform(*cfg.radius_range)
    az = rng.uniform(*cfg.azimuth_range_deg)
    el = rng.uniform(*cfg.elevation_range_deg)
    return Viewpoint(float(r), float(az), float(el))


def fixed_viewpoint(cfg: CameraConfig) -> Viewpoint:
    """The evaluation viewpoint."""
    return Viewpoint(cfg.fixed_radius, cfg.fixed_azimuth_deg, cfg.fixed_elevation_deg)


class Camera:
    """A pinhole camera at one pose; renders world-frame points of one body.

    The pixel -> world map is precomputed once per pose: NDC coordinates of every pixel centre
    times inverse(projection @ view), so a render only costs the rasterisation plus one small
    matrix product over the object's pixels.
    """

    def __init__(self, eye: np.ndarray, target: np.ndarray, image_size: int, cfg: CameraConfig):
        self.eye = np.asarray(eye, dtype=np.float64)
        self.target = np.asarray(target, dtype=np.float64)
        self.size = int(image_size)
        up = [0.0, 0.0, 1.0]
        if np.linalg.norm(np.cross(self.target - self.eye, up)) < 1e-9:  # looking straight down
            up = [1.0, 0.0, 0.0]
        self.view = p.computeViewMatrix(self.eye.tolist(), self.target.tolist(), up)
        self.proj = p.computeProjectionMatrixFOV(cfg.fov_deg, 1.0, cfg.near, cfg.far)
        # PyBullet matrices are column-major flat lists.
        view = np.asarray(self.view, dtype=np.float64).reshape(4, 4).T
        proj = np.asarray(self.proj, dtype=np.float64).reshape(4, 4).T
        self._inv_pv = np.linalg.inv(proj @ view)  # (4, 4) clip -> world
        s = self.size
        # TinyRenderer samples column u at NDC x = 2u/s - 1 and row v (0 = top) at
        # NDC y = 1 - 2(v+1)/s (measured: with these, points on axis-aligned faces of a box land
        # on the face to < 0.1 mm; the textbook pixel centres are off by half a pixel, ~5 mm).
        grid = 2.0 * np.arange(s) / s - 1.0
        self._ndc_x = np.tile(grid, s)  # (s*s,) column index varies fastest
        self._ndc_y = np.repeat(-(grid + 2.0 / s), s)

    def render(self, client: int, body: int) -> tuple[np.ndarray, np.ndarray]:
        """Visible surface points of `body`.

        Returns points (N, 3) float64 world frame and link ids (N,) int32 (-1 = base link), in
        pixel order (row-major), N = number of pixels showing `body` (may be 0).
        """
        _, _, _, depth, seg = p.getCameraImage(
            self.size,
            self.size,
            self.view,
            self.proj,
            renderer=p.ER_TINY_RENDERER,
            flags=p.ER_SEGMENTATION_MASK_OBJECT_AND_LINKINDEX,
            physicsClientId=client,
        )
        seg = np.asarray(seg, dtype=np.int64).reshape(-1)
        depth = np.asarray(depth, dtype=np.float64).reshape(-1)
        keep = np.flatnonzero((seg >= 0) & ((seg & _UID_MASK) == body))
        links = ((seg[keep] >> 24) - 1).astype(np.int32)
        clip = np.stack(
            [self._ndc_x[keep], self._ndc_y[keep], 2.0 * depth[keep] - 1.0, np.ones(keep.size)]
        )  # (4, N)
        world = self._inv_pv @ clip
        points = (world[:3] / world[3]).T
        return points, links

    def image(self, client: int, size: int | None = None) -> np.ndarray:
        """What the camera sees, in colour: (size, size, 3) uint8 (size: the observation's by default).
        The projection is square, so another size keeps the view."""
        s = int(size or self.size)
        _, _, rgb, _, _ = p.getCameraImage(s, s, self.view, self.proj, renderer=p.ER_TINY_RENDERER,
                                           physicsClientId=client)
        return np.asarray(rgb, dtype=np.uint8).reshape(s, s, 4)[..., :3].copy()

    def pixels(self, points: np.ndarray, size: int | None = None) -> np.ndarray:
        """World points (N, 3) -> (N, 2) float pixel coordinates (column, row; row 0 at the top) in
        an image of ``size`` pixels (the observation's by default); points behind the camera get NaN."""
        s = int(size or self.size)
        view = np.asarray(self.view, dtype=np.float64).reshape(4, 4).T
        proj = np.asarray(self.proj, dtype=np.float64).reshape(4, 4).T
        pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        clip = proj @ view @ np.vstack([pts.T, np.ones(len(pts))])  # (4, N)
        w = np.where(clip[3] > 1e-9, clip[3], np.nan)
        x, y = clip[0] / w, clip[1] / w
        return np.stack([(x + 1.0) * s / 2.0, (1.0 - y) * s / 2.0], axis=1)


def subsample(n_available: int, n: int, rng: np.random.Generator) -> np.ndarray:
    """Indices (n,) choosing `n` of `n_available` items.

    Without replacement when there are enough; otherwise every item once plus the rest drawn
    with replacement (so small or distant objects still give exactly `n` points, some repeated).
    Sorted, so the cloud keeps pixel order (deterministic and cache friendly).
    """
    if n_available <= 0:
        return np.zeros(0, dtype=np.int64)
    if n_available >= n:
        idx = rng.choice(n_available, size=n, replace=False)
    else:
        extra = rng.integers(0, n_available, size=n - n_available)
        idx = np.concatenate([np.arange(n_available), extra])
    return np.sort(idx)
