"""Procedural articulated objects: categories modelled on PartNet-Mobility, built from primitives.

One sampler per category draws an instance from a random generator and returns an
:class:`~have.sim.builder.ObjectModel`; :func:`generate_object` writes it as a URDF. The frame
convention (front at -x, centred, closed at q = 0, sizes in metres), the builder and the reusable
parts (shells, doors, lids, drawers, handles) are :mod:`have.sim.builder`'s.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Callable

import numpy as np

from have.sim.builder import (FRAME_RGBA, GAP, HANDLE_RGBA, PART_RGBA, X, Y, Z, Builder, ObjectModel,  # noqa: F401
                              box_shape, cylinder_shape, drawer, front_door, handle_shapes, lid, normalizing_scale,
                              pick_handle, shell, write_model)
from have.sim.config import CATEGORY_NAMES
from have.sim.objects import ArticulatedObject
from have.sim.urdf import Cylinder, Shape

def _u(rng: np.random.Generator, lo: float, hi: float) -> float:
    return float(rng.uniform(lo, hi))


def _side(rng: np.random.Generator, p_left: float = 0.5) -> str:
    return "left" if rng.random() < p_left else "right"


# ----------------------------------------------------------------------------------------------
# categories. Each sampler draws an instance from `rng` and returns a finished ObjectModel.
# Coordinates while sampling: bottom at z = 0, front face at x = -D/2, centred in y.


def storage_furniture(rng: np.random.Generator) -> ObjectModel:
    b = Builder("storage_furniture")
    W, H, D, t = _u(rng, 0.4, 1.2), _u(rng, 0.5, 1.6), _u(rng, 0.35, 0.6), _u(rng, 0.015, 0.025)
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    shell(b, x0, x1, y0, y1, 0.0, H, t)
    layout = rng.choice(["doors", "drawers", "mixed"])
    b.variant = str(layout)
    handle = pick_handle(rng)
    td = _u(rng, 0.015, 0.025)
    door_travel = _u(rng, 1.5, 1.9)

    def doors(z0: float, z1: float, tag: int) -> None:
        n = 1 if W < 0.6 or rng.random() < 0.4 else 2
        if n == 1:
            front_door(b, f"door_{tag}", x0 - GAP, y0, y1, z0, z1, td, _side(rng), handle, door_travel,
                       _u(rng, 2.0, 6.0), rng)  # fmt: skip
        else:
            front_door(b, f"door_{tag}", x0 - GAP, GAP / 2, y1, z0, z1, td, "left", handle, door_travel,
                       _u(rng, 1.5, 4.0), rng)  # fmt: skip
            front_door(b, f"door_{tag + 1}", x0 - GAP, y0, -GAP / 2, z0, z1, td, "right", handle, door_travel,
                       _u(rng, 1.5, 4.0), rng)  # fmt: skip

    def drawers(n: int, z0: float, z1: float) -> None:
        h = (z1 - z0) / n
        for k in range(n):
            za, zb = z0 + k * h, z0 + (k + 1) * h
            drawer(b, f"drawer_{k}", x0, (y0, y1, za + GAP / 2, zb - GAP / 2),
                   (y0 + t + GAP, y1 - t - GAP, za + GAP + (t if k == 0 else 0), zb - GAP - (t if k == n - 1 else 0)),
                   (D - t) * 0.92, handle, _u(rng, 1.0, 4.0), rng)  # fmt: skip

    if layout == "doors":
        doors(0.0, H, 0)
    elif layout == "drawers":
        drawers(int(rng.integers(1, 5)) if H > 0.7 else int(rng.integers(1, 3)), 0.0, H)
    else:
        zs = H * _u(rng, 0.6, 0.75)  # drawers above zs, doors below
        b.box((x0, y0 + t, zs - t / 2), (x1 - t, y1 - t, zs + t / 2))  # divider
        drawers(int(rng.integers(1, 3)), zs + t / 2, H)
        doors(0.0, zs - t / 2, 10)
    b.base_mass = W * H * D * 60
    return b.build()


def refrigerator(rng: np.random.Generator) -> ObjectModel:
    b = Builder("refrigerator")
    W, H, D, t = _u(rng, 0.55, 0.9), _u(rng, 1.4, 1.9), _u(rng, 0.6, 0.75), 0.04
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    shell(b, x0, x1, y0, y1, 0.0, H, t)
    td, handle = _u(rng, 0.045, 0.07), ("bar" if rng.random() < 0.8 else "none")
    layout = rng.choice(["single", "top_freezer", "side_by_side"], p=[0.35, 0.45, 0.2])
    b.variant = str(layout)
    travel = _u(rng, 1.6, 2.0)
    side = _side(rng)
    if layout == "single":
        front_door(b, "door_0", x0 - GAP, y0, y1, 0.0, H, td, side, handle, travel, _u(rng, 8, 15), rng,
                   handle_len=_u(rng, 0.3, 0.6))  # fmt: skip
    elif layout == "top_freezer":
        zs = H * _u(rng, 0.65, 0.75)
        b.box((x0, y0 + t, zs - 0.02), (x1 - t, y1 - t, zs + 0.02))
        front_door(b, "door_0", x0 - GAP, y0, y1, 0.0, zs - GAP / 2, td, side, handle, travel, _u(rng, 8, 13), rng,
                   handle_len=_u(rng, 0.25, 0.5))  # fmt: skip
        front_door(b, "door_1", x0 - GAP, y0, y1, zs + GAP / 2, H, td, side, handle, travel, _u(rng, 3, 6), rng,
                   handle_len=_u(rng, 0.15, 0.3))  # fmt: skip
    else:
        b.box((x0, -0.02, t), (x1 - t, 0.02, H - t))
        front_door(b, "door_0", x0 - GAP, GAP / 2, y1, 0.0, H, td, "left", handle, travel, _u(rng, 6, 10), rng,
                   handle_len=_u(rng, 0.3, 0.6))  # fmt: skip
        front_door(b, "door_1", x0 - GAP, y0, -GAP / 2, 0.0, H, td, "right", handle, travel, _u(rng, 6, 10), rng,
                   handle_len=_u(rng, 0.3, 0.6))  # fmt: skip
    b.base_mass = 60.0
    return b.build()


def microwave(rng: np.random.Generator) -> ObjectModel:
    b = Builder("microwave")
    W, H, D, t = _u(rng, 0.45, 0.6), _u(rng, 0.26, 0.35), _u(rng, 0.33, 0.45), 0.015
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    shell(b, x0, x1, y0, y1, 0.0, H, t)
    panel_w = W * _u(rng, 0.2, 0.3)
    side = _side(rng, 0.85)  # most microwaves hinge on the left; the control panel is on the free side
    td = _u(rng, 0.025, 0.04)
    if side == "left":
        b.box((x0 - GAP - td, y0, 0.0), (x0, y0 + panel_w, H))
        dy0, dy1 = y0 + panel_w + GAP, y1
    else:
        b.box((x0 - GAP - td, y1 - panel_w, 0.0), (x0, y1, H))
        dy0, dy1 = y0, y1 - panel_w - GAP
    handle = "bar" if rng.random() < 0.6 else "none"
    front_door(b, "door_0", x0 - GAP, dy0, dy1, 0.0, H, td, side, handle, _u(rng, 1.5, 1.9), _u(rng, 1.5, 3.0), rng,
               handle_len=0.7 * H)  # fmt: skip
    b.base_mass = 12.0
    return b.build()


def _bottom_hinged_appliance(rng: np.random.Generator, name: str, W, H, D, door_frac, handle, travel, mass) -> ObjectModel:
    b = Builder(name)
    x0, x1, y0, y1, t = -D / 2, D / 2, -W / 2, W / 2, 0.02
    shell(b, x0, x1, y0, y1, 0.0, H, t)
    zd = H * door_frac  # door spans 0..zd; a control strip above
    td = _u(rng, 0.035, 0.06)
    if zd < H - 1e-3:
        b.box((x0 - GAP - td, y0, zd + GAP), (x0, y1, H))
    front_door(b, "door_0", x0 - GAP, y0, y1, 0.0, zd, td, "bottom", handle, travel, mass, rng,
               handle_len=0.7 * W)  # fmt: skip
    b.base_mass = 40.0
    return b.build()


def oven(rng: np.random.Generator) -> ObjectModel:
    return _bottom_hinged_appliance(
        rng, "oven", _u(rng, 0.5, 0.76), _u(rng, 0.6, 0.9), _u(rng, 0.5, 0.62), _u(rng, 0.6, 0.78),
        "bar" if rng.random() < 0.85 else "knob", _u(rng, 1.4, 1.6), _u(rng, 6, 12),
    )


def dishwasher(rng: np.random.Generator) -> ObjectModel:
    return _bottom_hinged_appliance(
        rng, "dishwasher", _u(rng, 0.45, 0.6), _u(rng, 0.8, 0.86), _u(rng, 0.55, 0.6), _u(rng, 0.88, 1.0),
        "bar" if rng.random() < 0.6 else "none", _u(rng, 1.45, 1.6), _u(rng, 5, 10),
    )


def washing_machine(rng: np.random.Generator) -> ObjectModel:
    b = Builder("washing_machine")
    W, H, D = _u(rng, 0.55, 0.62), _u(rng, 0.8, 0.86), _u(rng, 0.5, 0.6)
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    handle = "knob" if rng.random() < 0.4 else "none"
    if rng.random() < 0.7:  # front loader: round door
        b.variant = "front_loader"
        b.box((x0, y0, 0.0), (x1, y1, H))
        r, td = _u(rng, 0.15, 0.22), _u(rng, 0.04, 0.06)
        yc, zc = _u(rng, -0.03, 0.03), H * _u(rng, 0.45, 0.55)
        side = _side(rng, 0.7)
        door = cylinder_shape((x0 - GAP - td / 2, yc, zc), r, td, "x", PART_RGBA, "door")
        ring = cylinder_shape((x0 - GAP - td - 0.005, yc, zc), r * 0.7, 0.01, "x", (0.3, 0.4, 0.5, 1.0), "glass")
        y_h = yc + r if side == "left" else yc - r
        y_free = yc - 0.8 * r if side == "left" else yc + 0.8 * r
        hs, gp = handle_shapes(handle, (x0 - GAP - td, y_free, zc), -X, Z, 0.08, rng)
        b.revolute("door_0", [door, ring, *hs], (x0 - GAP, y_h, zc), Z, -X, _u(rng, 1.6, 2.0), _u(rng, 2.5, 5.0),
                   "door", side, handle, (gp, -X))  # fmt: skip
    else:  # top loader: square lid on the top face
        b.variant = "top_loader"
        b.box((x0, y0, 0.0), (x1, y1, H))
        m = _u(rng, 0.04, 0.08)
        lid(b, "lid_0", x0 + m, x1 - m, y0 + m, y1 - m, H + GAP, _u(rng, 0.02, 0.035), handle, _u(rng, 1.3, 1.7),
            _u(rng, 1.5, 3.0), rng)  # fmt: skip
    b.base_mass = 60.0
    return b.build()


def safe(rng: np.random.Generator) -> ObjectModel:
    b = Builder("safe")
    W, H, D, t = _u(rng, 0.3, 0.6), _u(rng, 0.3, 0.7), _u(rng, 0.3, 0.55), _u(rng, 0.03, 0.05)
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    shell(b, x0, x1, y0, y1, 0.0, H, t, rgba=(0.3, 0.32, 0.35, 1.0))
    td = _u(rng, 0.04, 0.08)
    side = _side(rng)
    handle = "knob" if rng.random() < 0.5 else "bar"
    front_door(b, "door_0", x0 - GAP, y0, y1, 0.0, H, td, side, handle, _u(rng, 1.5, 1.9), _u(rng, 8, 25), rng,
               handle_len=min(0.15, 0.4 * H))  # fmt: skip
    b.base_mass = 50.0
    return b.build()


def box(rng: np.random.Generator) -> ObjectModel:
    b = Builder("box")
    W, D, H, t = _u(rng, 0.2, 0.6), _u(rng, 0.2, 0.5), _u(rng, 0.1, 0.4), _u(rng, 0.006, 0.015)
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    shell(b, x0, x1, y0, y1, 0.0, H, t, open_face="top")
    o = _u(rng, 0.0, 0.01)  # lid overhang
    handle = "none" if rng.random() < 0.6 else "knob"
    lid(b, "lid_0", x0 - o, x1, y0 - o, y1 + o, H + GAP, _u(rng, 0.008, 0.02), handle, _u(rng, 1.6, 2.0),
        _u(rng, 0.2, 1.0), rng)  # fmt: skip
    b.base_mass = 1.0
    return b.build()


def trash_can(rng: np.random.Generator) -> ObjectModel:
    b = Builder("trash_can")
    H = _u(rng, 0.3, 0.7)
    handle = "none" if rng.random() < 0.7 else "knob"
    tl = _u(rng, 0.01, 0.02)
    if rng.random() < 0.5:
        b.variant = "round"
        r = _u(rng, 0.12, 0.2)
        b.add(cylinder_shape((0, 0, H / 2), r, H))
        lid(b, "lid_0", -r, r, -r, r, H + GAP, tl, handle, _u(rng, 1.2, 1.7), _u(rng, 0.2, 0.6), rng, round_radius=r)
    else:
        b.variant = "square"
        W, D = _u(rng, 0.25, 0.4), _u(rng, 0.25, 0.4)
        b.box((-D / 2, -W / 2, 0), (D / 2, W / 2, H))
        lid(b, "lid_0", -D / 2, D / 2, -W / 2, W / 2, H + GAP, tl, handle, _u(rng, 1.2, 1.7), _u(rng, 0.2, 0.6), rng)
    b.base_mass = 3.0
    return b.build()


def laptop(rng: np.random.Generator) -> ObjectModel:
    b = Builder("laptop")
    W, D, tb, ts = _u(rng, 0.3, 0.4), _u(rng, 0.2, 0.27), _u(rng, 0.015, 0.022), _u(rng, 0.005, 0.01)
    b.box((-D / 2, -W / 2, 0), (D / 2, W / 2, tb), (0.25, 0.25, 0.28, 1.0))
    z = tb + GAP
    screen = box_shape((-D / 2, -W / 2, z), (D / 2, W / 2, z + ts), PART_RGBA, "screen")
    gp = np.array([-D / 2 + 0.02, 0.0, z + ts])  # front edge of the closed screen's top
    b.revolute("screen_0", [screen], (D / 2, 0, z), Y, Z, _u(rng, 1.7, 2.1), _u(rng, 0.4, 0.8), "screen", "top",
               "none", (gp, Z))  # fmt: skip
    b.base_mass = 1.5
    return b.build()


def table(rng: np.random.Generator) -> ObjectModel:
    b = Builder("table")
    W, D, H, tt = _u(rng, 0.8, 1.6), _u(rng, 0.5, 0.9), _u(rng, 0.7, 0.78), _u(rng, 0.02, 0.04)
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    b.box((x0, y0, H - tt), (x1, y1, H))  # top
    lw, inset = _u(rng, 0.04, 0.06), _u(rng, 0.02, 0.05)
    for sx in (x0 + inset, x1 - inset - lw):
        for sy in (y0 + inset, y1 - inset - lw):
            b.box((sx, sy, 0), (sx + lw, sy + lw, H - tt))
    n = 1 if W < 1.1 or rng.random() < 0.5 else 2
    dh, dw = _u(rng, 0.08, 0.12), min(_u(rng, 0.3, 0.45), (W - 2 * inset - 2 * lw) / n - 0.05)
    dd = _u(rng, 0.6, 0.8) * (D - 2 * inset)
    xf = x0 + inset  # housing front, flush with the front legs
    handle = pick_handle(rng, 0.5, 0.4)
    centres = [0.0] if n == 1 else [-W / 4, W / 4]
    for k, yc in enumerate(centres):
        zb, zt = H - tt - dh, H - tt
        ya, yb, th = yc - dw / 2, yc + dw / 2, 0.012
        # housing: sides, bottom and back under the table top
        b.box((xf, ya - th, zb - th), (xf + dd + th, ya, zt))
        b.box((xf, yb, zb - th), (xf + dd + th, yb + th, zt))
        b.box((xf, ya, zb - th), (xf + dd + th, yb, zb))
        b.box((xf + dd, ya, zb), (xf + dd + th, yb, zt))
        drawer(b, f"drawer_{k}", xf, (ya - th, yb + th, zb - th, zt - GAP), (ya + GAP, yb - GAP, zb + GAP, zt - GAP),
               dd - GAP, handle, _u(rng, 0.8, 2.0), rng)  # fmt: skip
    b.base_mass = 20.0
    return b.build()


def kitchen_pot(rng: np.random.Generator) -> ObjectModel:
    b = Builder("kitchen_pot")
    r, h = _u(rng, 0.1, 0.16), _u(rng, 0.1, 0.2)
    b.add(cylinder_shape((0, 0, h / 2), r, h, rgba=(0.6, 0.6, 0.62, 1.0)))
    for s in (-1, 1):  # side handles
        b.box((-0.015, s * r, h * 0.75), (0.015, s * (r + 0.04), h * 0.75 + 0.015))
    tl = _u(rng, 0.008, 0.015)
    lid_sh = cylinder_shape((0, 0, h + GAP + tl / 2), r + 0.005, tl, "z", PART_RGBA, "lid")
    handle = "knob" if rng.random() < 0.7 else "bar"
    hs, gp = handle_shapes(handle, (0, 0, h + GAP + tl), Z, Y, min(0.12, 1.2 * r), rng)
    # The lid lifts straight up (a prismatic joint): the simplest mechanism a suction cup can open.
    b.prismatic("lid_0", [lid_sh, *hs], Z, _u(rng, 0.12, 0.25), _u(rng, 0.3, 0.8), "lid", handle, (gp, Z))
    b.base_mass = 1.5
    return b.build()


def bucket(rng: np.random.Generator) -> ObjectModel:
    b = Builder("bucket")
    r, h = _u(rng, 0.1, 0.16), _u(rng, 0.2, 0.32)
    b.add(cylinder_shape((0, 0, h / 2), r, h, rgba=(0.3, 0.45, 0.7, 1.0)))
    # A thick handle: a thin one is a few pixels in the 128 px camera and vanishes edge-on.
    zp, th = h - _u(rng, 0.015, 0.03), _u(rng, 0.02, 0.03)
    yp = r + th / 2 + 0.006  # arms just outside the wall and its pivot lugs
    for s in (-1, 1):  # pivot lugs on the bucket
        b.box((-0.01, s * (r - 0.004), zp - 0.01), (0.01, s * (r + 0.004), zp + 0.01))
    L = r * _u(rng, 1.15, 1.4)  # arm length; > r so the closed handle lies in front of the wall
    # Closed: the handle lies flat towards the front (-x); opening turns it upright.
    shapes = [box_shape((-L, -yp - th / 2, zp - th / 2), (0, -yp + th / 2, zp + th / 2), HANDLE_RGBA, "arm"),
              box_shape((-L, yp - th / 2, zp - th / 2), (0, yp + th / 2, zp + th / 2), HANDLE_RGBA, "arm"),
              box_shape((-L - th, -yp - th / 2, zp - th / 2), (-L, yp + th / 2, zp + th / 2), HANDLE_RGBA, "grip")]  # fmt: skip
    gp = np.array([-L - th, 0.0, zp])
    b.revolute("handle_0", shapes, (0, 0, zp), Y, Z, _u(rng, 1.45, 1.65), _u(rng, 0.05, 0.15), "handle", "side",
               "bar", (gp, -X))  # fmt: skip
    b.base_mass = 1.0
    return b.build()


def door(rng: np.random.Generator) -> ObjectModel:
    """A door in a frame, one random opening mode (the multimodal set lives in have.sim.doors)."""
    from have.sim.doors import door_model, modes_for, sample_door_geometry

    g = sample_door_geometry(rng)
    modes = modes_for(g)
    return door_model(g, modes[int(rng.integers(len(modes)))], name="door")


def window(rng: np.random.Generator) -> ObjectModel:
    b = Builder("window")
    W, H, fd, fw = _u(rng, 0.6, 1.2), _u(rng, 0.6, 1.4), _u(rng, 0.06, 0.1), _u(rng, 0.04, 0.06)
    x0, x1, y0, y1 = -fd / 2, fd / 2, -W / 2, W / 2
    b.box((x0, y0, 0), (x1, y0 + fw, H))
    b.box((x0, y1 - fw, 0), (x1, y1, H))
    b.box((x0, y0 + fw, 0), (x1, y1 - fw, fw))
    b.box((x0, y0 + fw, H - fw), (x1, y1 - fw, H))
    iy0, iy1, iz0, iz1 = y0 + fw + GAP, y1 - fw - GAP, fw + GAP, H - fw - GAP  # opening
    ts = _u(rng, 0.02, 0.03)
    glass = (0.6, 0.75, 0.85, 1.0)
    kind = rng.choice(["slide_h", "slide_v", "casement", "awning"], p=[0.5, 0.2, 0.15, 0.15])
    b.variant = str(kind)
    handle = "knob" if rng.random() < 0.5 else "none"
    mass = W * H * 8
    if kind == "slide_h":
        # Two sashes; the fixed one at the back, the moving one in front slides over it. The joint
        # is written with closed = upper = 0 and open = lower (< 0): a real-world layout where
        # "closed" is not the lower limit, which the environment must handle.
        ym = (iy0 + iy1) / 2
        move_left = rng.random() < 0.5  # moving sash on the viewer's left (+y) half
        fy0, fy1 = (iy0, ym + 0.02) if move_left else (ym - 0.02, iy1)
        my0, my1 = (ym - 0.02, iy1) if move_left else (iy0, ym + 0.02)
        b.box((GAP, fy0, iz0), (GAP + ts, fy1, iz1), glass)
        sash = box_shape((-GAP - ts, my0, iz0), (-GAP, my1, iz1), PART_RGBA, "sash")
        yfree = my0 + 0.05 if move_left else my1 - 0.05
        hs, gp = handle_shapes(handle, (-GAP - ts, yfree, (iz0 + iz1) / 2), -X, Z, 0.1, rng)
        travel = 0.9 * (my1 - my0 - 0.04)
        b.prismatic("sash_0", [sash, *hs], -Y if move_left else Y, travel, mass, "sash", handle, (gp, -X),
                    closed_at_upper=True)  # fmt: skip
    elif kind == "slide_v":
        zm = (iz0 + iz1) / 2
        b.box((GAP, iy0, zm - 0.02), (GAP + ts, iy1, iz1), glass)  # upper fixed sash
        sash = box_shape((-GAP - ts, iy0, iz0), (-GAP, iy1, zm + 0.02), PART_RGBA, "sash")
        hs, gp = handle_shapes(handle, (-GAP - ts, (iy0 + iy1) / 2, iz0 + 0.05), -X, Y, 0.1, rng)
        b.prismatic("sash_0", [sash, *hs], Z, 0.9 * (zm - iz0), mass, "sash", handle, (gp, -X))
    else:
        hinge = _side(rng) if kind == "casement" else "top"
        travel = _u(rng, 1.2, 1.6) if kind == "casement" else _u(rng, 0.8, 1.2)
        front_door(b, "sash_0", ts / 2, iy0, iy1, iz0, iz1, ts, hinge, handle, travel, mass, rng, "sash",
                   handle_len=0.1, hinge_on="front")  # fmt: skip
    b.base_mass = 10.0
    return b.build()


def toilet(rng: np.random.Generator) -> ObjectModel:
    b = Builder("toilet")
    W, D, hb = _u(rng, 0.36, 0.42), _u(rng, 0.45, 0.55), _u(rng, 0.38, 0.42)
    td, ht = _u(rng, 0.15, 0.2), _u(rng, 0.3, 0.4)  # tank depth, tank height above the bowl
    wt = min(W + 0.06, _u(rng, 0.4, 0.5))
    x0, xt = -D / 2, D / 2 - td  # front, tank front face
    round_bowl = rng.random() < 0.5
    if round_bowl:
        r = min(W / 2, (xt - x0) / 2)
        b.add(cylinder_shape((xt - r, 0, hb / 2), r, hb, rgba=(0.95, 0.95, 0.95, 1.0)))
        b.box((xt - r, -r * 0.8, 0), (xt, r * 0.8, hb), (0.95, 0.95, 0.95, 1.0))
    else:
        b.box((x0, -W / 2, 0), (xt, W / 2, hb), (0.95, 0.95, 0.95, 1.0))
    b.box((xt, -wt / 2, 0), (D / 2, wt / 2, hb + ht), (0.95, 0.95, 0.95, 1.0))
    b.variant = "round" if round_bowl else "square"
    tl = _u(rng, 0.02, 0.03)
    # The lid stops short of upright: past ~85 deg it would swing into the tank (no self-collision).
    travel, mass = _u(rng, 1.3, 1.45), _u(rng, 0.6, 1.5)
    if round_bowl:  # a round lid on the round bowl, hinged at the tank
        lid(b, "lid_0", xt - 2 * r, xt - GAP, -r, r, hb + GAP, tl, "none", travel, mass, rng, round_radius=r - GAP / 2)
    else:
        lid(b, "lid_0", x0, xt - GAP, -W / 2, W / 2, hb + GAP, tl, "none", travel, mass, rng)
    b.base_mass = 25.0
    return b.build()


def kettle(rng: np.random.Generator) -> ObjectModel:
    b = Builder("kettle")
    r, h = _u(rng, 0.07, 0.1), _u(rng, 0.16, 0.24)
    b.add(cylinder_shape((0, 0, h / 2), r, h, rgba=(0.8, 0.8, 0.82, 1.0)))
    # handle at the back (+x), spout at the front (-x)
    b.box((r, -0.012, h * 0.3), (r + 0.03, 0.012, h * 0.85))
    b.box((r - 0.01, -0.012, h * 0.85), (r + 0.03, 0.012, h * 0.85 + 0.015))
    b.box((r - 0.01, -0.012, h * 0.3 - 0.015), (r + 0.03, 0.012, h * 0.3))
    b.add(Shape(Cylinder(0.012, 0.07), (-r - 0.02, 0.0, h * 0.55), (0.0, -0.8, 0.0), FRAME_RGBA, "spout"))
    rl = r * _u(rng, 0.6, 0.8)
    handle = "knob" if rng.random() < 0.6 else "none"
    lid(b, "lid_0", -rl, rl, -rl, rl, h + GAP, _u(rng, 0.008, 0.014), handle, _u(rng, 1.2, 1.8), _u(rng, 0.05, 0.15),
        rng, round_radius=rl)  # fmt: skip
    b.base_mass = 0.8
    return b.build()


def stapler(rng: np.random.Generator) -> ObjectModel:
    b = Builder("stapler")
    L, w, tb = _u(rng, 0.12, 0.2), _u(rng, 0.035, 0.05), _u(rng, 0.01, 0.015)
    b.box((-L / 2, -w / 2, 0), (L / 2, w / 2, tb), (0.2, 0.2, 0.22, 1.0))
    b.box((L / 2 - 0.02, -w / 2, tb), (L / 2, w / 2, tb + 0.02), (0.2, 0.2, 0.22, 1.0))  # hinge block
    ta = _u(rng, 0.02, 0.03)
    la = L * _u(rng, 0.85, 0.95)
    z = tb + GAP
    arm = box_shape((L / 2 - 0.02 - GAP - la, -w / 2 + 0.002, z), (L / 2 - 0.02 - GAP, w / 2 - 0.002, z + ta),
                    PART_RGBA, "arm")  # fmt: skip
    gp = np.array([L / 2 - 0.02 - GAP - la + 0.015, 0, z + ta])
    b.revolute("arm_0", [arm], (L / 2 - 0.02 - GAP, 0, z), Y, Z, _u(rng, 0.8, 1.4), _u(rng, 0.1, 0.3), "arm", "top",
               "none", (gp, Z))  # fmt: skip
    b.base_mass = 0.3
    return b.build()


def switch(rng: np.random.Generator) -> ObjectModel:
    b = Builder("switch")
    pw, ph, pt = _u(rng, 0.07, 0.12), _u(rng, 0.11, 0.12), 0.008
    b.box((0, -pw / 2, -ph / 2), (pt, pw / 2, ph / 2), (0.95, 0.95, 0.92, 1.0))  # wall plate, front at x = 0
    kind = rng.choice(["toggle", "rocker", "slider"])
    b.variant = str(kind)
    if kind == "toggle":
        ll, lr, tilt = _u(rng, 0.02, 0.03), _u(rng, 0.004, 0.006), 0.4
        px = -2 * GAP  # pivot: the tilted lever's back rim needs more room than GAP
        c = np.array([px - ll / 2 * math.cos(tilt), 0, -ll / 2 * math.sin(tilt)])
        lever = Shape(Cylinder(lr, ll), tuple(c), (0.0, math.pi / 2 - tilt, 0.0), PART_RGBA, "lever")
        # Ry(pi/2 - tilt) turns the cylinder's z onto (cos, 0, sin)(tilt): the lever's line, which
        # points out of the plate (-x) and down by `tilt`; the tip is below the pivot
        tip = np.array([px - ll * math.cos(tilt), 0, -ll * math.sin(tilt)])
        b.revolute("lever_0", [lever], (px, 0, 0), Y, Z, 2 * tilt, 0.005, "lever", "bottom", "none", (tip, -X))
    elif kind == "rocker":
        rw, rh, rt = _u(rng, 0.02, 0.035), _u(rng, 0.035, 0.05), 0.012
        rocker = box_shape((-GAP - rt, -rw / 2, -rh / 2), (-GAP, rw / 2, rh / 2), PART_RGBA, "rocker")
        gp = np.array([-GAP - rt, 0, rh / 2 - 0.006])
        b.revolute("rocker_0", [rocker], (-GAP, 0, 0), Y, -X, _u(rng, 0.3, 0.4), 0.005, "rocker", "bottom", "none",
                   (gp, -X))  # fmt: skip
    else:
        sw, sh_, st = _u(rng, 0.012, 0.02), _u(rng, 0.012, 0.02), 0.01
        travel = _u(rng, 0.015, 0.03)
        knob = box_shape((-GAP - st, -sw / 2, -travel / 2 - sh_ / 2), (-GAP, sw / 2, -travel / 2 + sh_ / 2), PART_RGBA,
                         "slider")  # fmt: skip
        gp = np.array([-GAP - st, 0, -travel / 2])
        b.prismatic("slider_0", [knob], Z, travel, 0.005, "slider", "none", (gp, -X))
    b.base_mass = 0.1
    return b.build()


def folding_chair(rng: np.random.Generator) -> ObjectModel:
    b = Builder("folding_chair")
    W, D, hs, hb = _u(rng, 0.38, 0.45), _u(rng, 0.38, 0.45), _u(rng, 0.42, 0.46), _u(rng, 0.8, 0.9)
    lw = _u(rng, 0.02, 0.03)
    x0, x1, y0, y1 = -D / 2, D / 2, -W / 2, W / 2
    rgba = (0.25, 0.25, 0.25, 1.0)
    for sy in (y0, y1 - lw):
        b.box((x0, sy, 0), (x0 + lw, sy + lw, hs - 0.03), rgba)  # front legs (below the seat)
        b.box((x1 - lw, sy, 0), (x1, sy + lw, hb), rgba)  # back posts
    b.box((x1 - lw, y0 + lw, hb - 0.2), (x1, y1 - lw, hb), rgba)  # backrest
    b.box((x0 + lw, y0, hs - 0.06), (x1 - lw, y0 + lw, hs - 0.03), rgba)  # side rails
    b.box((x0 + lw, y1 - lw, hs - 0.06), (x1 - lw, y1, hs - 0.03), rgba)
    ts = _u(rng, 0.015, 0.03)
    z = hs - 0.03 + GAP
    seat = box_shape((x0, y0 + lw + GAP, z), (x1 - lw - GAP, y1 - lw - GAP, z + ts), PART_RGBA, "seat")
    gp = np.array([x0 + 0.03, 0, z + ts])
    # Folding up: the seat turns about its back edge until it stands in front of the backrest.
    b.revolute("seat_0", [seat], (x1 - lw - GAP, 0, z), Y, Z, _u(rng, 1.4, 1.6), _u(rng, 0.8, 2.0), "seat", "top",
               "none", (gp, Z))  # fmt: skip
    b.base_mass = 4.0
    return b.build()


def phone(rng: np.random.Generator) -> ObjectModel:
    b = Builder("phone")
    L, w, tb = _u(rng, 0.09, 0.11), _u(rng, 0.045, 0.055), _u(rng, 0.01, 0.014)
    b.box((-L / 2, -w / 2, 0), (L / 2, w / 2, tb), (0.15, 0.15, 0.18, 1.0))
    tl = _u(rng, 0.007, 0.01)
    z = tb + GAP
    top = box_shape((-L / 2, -w / 2, z), (L / 2, w / 2, z + tl), PART_RGBA, "screen")
    if rng.random() < 0.7:
        b.variant = "flip"
        gp = np.array([-L / 2 + 0.01, 0, z + tl])
        b.revolute("screen_0", [top], (L / 2, 0, z), Y, Z, _u(rng, 2.2, 2.6), 0.05, "screen", "top", "none", (gp, Z))
    else:
        b.variant = "slide"
        gp = np.array([-L / 4, 0, z + tl])
        b.prismatic("screen_0", [top], -X, L * _u(rng, 0.35, 0.5), 0.06, "screen", "none", (gp, Z))
    b.base_mass = 0.05
    return b.build()


Sampler = Callable[[np.random.Generator], ObjectModel]

# Names follow PartNet-Mobility's categories in snake_case (StorageFurniture -> storage_furniture).
CATEGORIES: dict[str, Sampler] = {
    "storage_furniture": storage_furniture,
    "refrigerator": refrigerator,
    "microwave": microwave,
    "oven": oven,
    "dishwasher": dishwasher,
    "washing_machine": washing_machine,
    "safe": safe,
    "box": box,
    "trash_can": trash_can,
    "laptop": laptop,
    "table": table,
    "kitchen_pot": kitchen_pot,
    "bucket": bucket,
    "door": door,
    "window": window,
    "toilet": toilet,
    "kettle": kettle,
    "stapler": stapler,
    "switch": switch,
    "folding_chair": folding_chair,
    "phone": phone,
}
if tuple(CATEGORIES) != CATEGORY_NAMES:  # the names params.yaml is checked against (have.sim.config)
    raise ImportError("have.sim.procedural.CATEGORIES and have.sim.config.CATEGORY_NAMES differ")


def sample_object(category: str, rng: np.random.Generator) -> ObjectModel:
    """Draw one instance of a procedural category."""
    try:
        sampler = CATEGORIES[category]
    except KeyError:
        raise KeyError(f"unknown procedural category {category!r}; valid: {', '.join(sorted(CATEGORIES))}") from None
    return sampler(rng)


def generate_object(category: str, seed: int | np.random.SeedSequence, urdf_path: Path, obj_id: str | None = None,
                    min_diagonal: float = 0.0) -> ArticulatedObject:  # fmt: skip
    """Sample an instance of `category` from `seed` and write it to `urdf_path`."""
    ss = seed if isinstance(seed, np.random.SeedSequence) else np.random.SeedSequence(seed)
    model = sample_object(category, np.random.default_rng(ss))
    model = model.scaled(normalizing_scale(model, min_diagonal))
    return write_model(model, urdf_path, obj_id or category, category)


__all__ = ["CATEGORIES", "GAP", "Builder", "ObjectModel", "sample_object", "generate_object", "write_model",
           "normalizing_scale", "handle_shapes", "front_door", "lid", "drawer", "shell", "box_shape",
           "cylinder_shape"]  # fmt: skip
