"""Offscreen video of a hierarchical robosuite episode with MuJoCo's own renderer (no robosuite
renderer, no display): ``have rollout --task <robosuite task> --video FILE.gif``.

MuJoCo picks its OpenGL backend when it is first imported (``MUJOCO_GL``); on a machine without a
display :func:`use_offscreen_gl` selects OSMesa (software; Debian package ``libosmesa6``) unless the
user chose one, and :func:`renderer_problem` says in words why no frame can be rendered.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

__all__ = ["use_offscreen_gl", "renderer_problem", "HierRecorder"]

CAMERA = "frontview"  # robosuite's table arenas: in front of the table, facing the robot


def use_offscreen_gl() -> None:
    """Before mujoco is imported: OSMesa where nothing else is chosen and there is no display."""
    if "MUJOCO_GL" not in os.environ and not os.environ.get("DISPLAY"):
        os.environ["MUJOCO_GL"] = "osmesa"
        os.environ.setdefault("PYOPENGL_PLATFORM", "osmesa")


def renderer_problem() -> str | None:
    """None if MuJoCo can render offscreen in this process, else why not and what to install."""
    import mujoco

    try:
        m = mujoco.MjModel.from_xml_string("<mujoco><worldbody><geom size='.1'/></worldbody></mujoco>")
        r = mujoco.Renderer(m, 16, 16)
        r.update_scene(mujoco.MjData(m))
        r.render()
        r.close()
    except Exception as err:  # the backends fail in many ways (missing library, no context, no display)
        gl = os.environ.get("MUJOCO_GL", "(unset)")
        return (f"MuJoCo cannot render offscreen here (MUJOCO_GL={gl}: {type(err).__name__}: {err}). Install an "
                "OpenGL library (Debian: apt-get install libosmesa6, then MUJOCO_GL=osmesa; with a GPU: libegl1 "
                "and MUJOCO_GL=egl) or run without --video")
    return None


class HierRecorder:
    """A :class:`have.eval.hier_eval.HierObserver` (this module imports no mujoco before
    :func:`use_offscreen_gl` has run): collects a frame every ``every`` control steps (20 Hz / every = the video's frame rate) from
    ``camera``, with the last decision's verifier score written on it; ``write`` makes a GIF."""

    def __init__(self, size: int = 256, every: int = 4, camera: str = CAMERA):
        if size < 32 or every < 1:
            raise ValueError(f"video size must be >= 32 px and every >= 1, got {size}, {every}")
        self.size, self.every, self.camera = int(size), int(every), camera
        self.frames: list[tuple[np.ndarray, str]] = []  # (image (size, size, 3) uint8, its caption)
        self.caption = "start"
        self._renderer = None
        self._steps = 0

    def on_step(self, env) -> None:
        if self._steps % self.every == 0:
            self.frames.append((self._render(env), self.caption))
        self._steps += 1

    def on_decision(self, k: int, scores: list[float], chosen: int) -> None:
        self.caption = f"sub-goal {k + 1}" + (f", score {scores[chosen]:+.2f}" if scores else "")

    def on_outcome(self, k: int, steps: int, success: bool) -> None:
        if success:
            self.caption += ", success"

    def _render(self, env) -> np.ndarray:
        import mujoco

        model, data = env.sim.model._model, env.sim.data._data
        if self._renderer is None:
            self._renderer = mujoco.Renderer(model, self.size, self.size)
        self._renderer.update_scene(data, camera=self.camera)
        return self._renderer.render().copy()  # (size, size, 3) uint8

    def write(self, path: str | Path, fps: float | None = None) -> Path:
        """The frames as a GIF (20 Hz control / ``every`` frames per second unless ``fps``)."""
        from PIL import Image, ImageDraw

        from have.io import atomic_path

        if not self.frames:
            raise ValueError("no frames were recorded (the episode took no control step)")
        images = []
        for f, caption in self.frames:
            im = Image.fromarray(f)
            ImageDraw.Draw(im).text((4, 4), caption, fill=(255, 255, 255))
            images.append(im)
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            images[0].save(tmp, format="GIF", save_all=True, append_images=images[1:],
                           duration=int(1000 / (fps or 20.0 / self.every)), loop=0)
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        return path
