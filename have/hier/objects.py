"""The Threading objects, built from box primitives (docs/hierarchical.md, "Tasks").

* Needle: a cubic handle (half-size 0.02) with a thin needle (half-size (0.005, 0.06, 0.005))
  along its +y; site "tip" at the needle's free end. Density 100 (kg/m^3).
* Tripod: a ring of ``RING_SEGMENTS`` boxes in the x-z plane (axis along y) on a small plate with
  three legs, heavy so that a bump does not move it; site "ring" at the ring centre. The ring's
  inner radius (``RING_INNER``, 14 mm) leaves the needle 9 mm of play on every side.
"""

from __future__ import annotations

import numpy as np
from robosuite.models.objects import CompositeObject

__all__ = ["NeedleObject", "TripodObject", "RING_HEIGHT", "RING_INNER"]

RING_SEGMENTS = 8
RING_INNER = 0.014  # m, ring opening radius
RING_WIDTH = 0.006  # m, radial width of a segment
RING_HEIGHT = 0.09  # m, ring centre above the tripod's feet (the held needle clears the table)


def _quat_y(angle: float) -> list[float]:
    return [float(np.cos(angle / 2)), 0.0, float(np.sin(angle / 2)), 0.0]


class NeedleObject(CompositeObject):
    def __init__(self, name: str):
        super().__init__(
            name=name, total_size=[0.02, 0.08, 0.02], locations_relative_to_center=True,
            geom_types=["box", "box"], geom_sizes=[[0.02, 0.02, 0.02], [0.005, 0.06, 0.005]],
            geom_locations=[[0.0, -0.06, 0.0], [0.0, 0.02, 0.0]], geom_names=["handle", "shaft"],
            geom_rgbas=[[0.2, 0.4, 0.9, 1.0], [0.8, 0.8, 0.8, 1.0]], density=100.0,
            sites=[{"name": "tip", "pos": [0.0, 0.08, 0.0], "size": [0.002], "rgba": [1, 0, 0, 0]}])

    @property
    def important_sites(self):
        return {**super().important_sites, "tip": self.naming_prefix + "tip"}


class TripodObject(CompositeObject):
    def __init__(self, name: str):
        h = RING_HEIGHT - 0.045  # ring centre above the body origin (the feet are at z = -0.045)
        rc = RING_INNER + RING_WIDTH / 2
        seg_half = rc * np.tan(np.pi / RING_SEGMENTS) + RING_WIDTH / 2  # tangential half length: segments meet
        types, sizes, locs, quats, names = [], [], [], [], []
        for i in range(RING_SEGMENTS):
            th = 2 * np.pi * i / RING_SEGMENTS
            types.append("box")
            sizes.append([seg_half, 0.005, RING_WIDTH / 2])  # tangential (x), along the axis (y), radial (z)
            locs.append([rc * np.sin(th), 0.0, h + rc * np.cos(th)])
            quats.append(_quat_y(th))
            names.append(f"ring{i}")
        plate_z = h - rc - RING_WIDTH / 2 - 0.004
        types.append("box"), sizes.append([0.04, 0.04, 0.004]), locs.append([0.0, 0.0, plate_z])
        quats.append(None), names.append("plate")
        # a post from the plate to the ring, then three legs from the plate to the feet at z = -0.045
        post = (h - rc - RING_WIDTH / 2 - plate_z) / 2
        types.append("box"), sizes.append([0.004, 0.004, post]), locs.append([0.0, 0.0, plate_z + post])
        quats.append(None), names.append("post")
        leg = (plate_z + 0.045) / 2
        for k, (x, y) in enumerate(((0.03, 0.03), (-0.03, 0.03), (0.0, -0.035))):
            types.append("box"), sizes.append([0.004, 0.004, leg]), locs.append([x, y, -0.045 + leg])
            quats.append(None), names.append(f"leg{k}")
        super().__init__(
            name=name, total_size=[0.04, 0.04, 0.045], locations_relative_to_center=True,  # z: the feet (placement)
            geom_types=types, geom_sizes=sizes, geom_locations=locs, geom_quats=quats, geom_names=names,
            rgba=[0.9, 0.6, 0.2, 1.0], density=3000.0,
            sites=[{"name": "ring", "pos": [0.0, 0.0, h], "size": [0.002], "rgba": [0, 1, 0, 0]}])

    @property
    def important_sites(self):
        return {**super().important_sites, "ring": self.naming_prefix + "ring"}
