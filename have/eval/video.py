"""Episode videos: the scene from the episode's camera at every step, the chosen action drawn on it.

:class:`EpisodeRecorder` is an :class:`have.eval.rollout.EpisodeObserver`: give it to
``run_episode(..., observer=recorder)`` and then ``recorder.write("episode.gif")``. Frame t shows
the state a decision was made in, with the chosen pull drawn as an arrow from its first contact
candidate (red: the pull did not open the part, green: it did) and the step's outcome written
below; the last frame is the final state. Used by ``have rollout --video``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image, ImageDraw

__all__ = ["EpisodeRecorder"]

ARROW_M = 0.15  # drawn length of a pull direction, m (a pull moves the gripper ~0.17 m)
_TEXT_H = 28  # caption strip below each frame, px


class EpisodeRecorder:
    """Collects one frame per step (see the module doc); ``size``: frame width and height in px."""

    def __init__(self, size: int = 256, fps: float = 2.0):
        if size < 32:
            raise ValueError(f"video size must be >= 32 px, got {size}")
        if fps <= 0:
            raise ValueError(f"fps must be > 0, got {fps}")
        self.size, self.fps = int(size), float(fps)
        self.env: Any = None
        self.frames: list[Image.Image] = []
        self._pending: np.ndarray | None = None  # the state the next decision is made in

    def reset(self, env: Any) -> None:
        self.env, self.frames = env, []
        if hasattr(env, "capture_peak"):  # the pick-up scene: show each lift at its top
            env.capture_peak = self.size
        self._pending = env.image(self.size)

    def step(self, t: int, decision: Any, result: Any) -> None:
        if hasattr(result, "lift_x"):  # a lift: the frame at its top, the tilt it showed
            outcome = "dropped" if result.dropped else "level" if result.success else f"tilt {result.tilt:+.3f} rad"
            caption = f"step {t}: lift at x {result.lift_x:+.2f} m, {outcome}"
            rgb = self.env.peak_image if self.env.peak_image is not None else self._pending
            self.frames.append(self._frame(rgb, caption, None, opened=result.success))
            self._pending = self.env.image(self.size)
            return
        caption = (f"step {t}: opened {result.opened_fraction:.2f} ({result.progress:+.2f}), "
                   f"{result.reason}{'' if result.contact else ', no contact'}")
        arrow = None
        points = np.asarray(decision.points, dtype=np.float64).reshape(-1, 3)
        if len(points):
            d = np.asarray(decision.dirs, dtype=np.float64).reshape(-1, 3)[0]
            arrow = (points[0], points[0] + ARROW_M * d / max(float(np.linalg.norm(d)), 1e-12))
        self.frames.append(self._frame(self._pending, caption, arrow, opened=result.progress > 0))
        self._pending = self.env.image(self.size)

    def _frame(self, rgb: np.ndarray, caption: str, arrow=None, opened: bool = False) -> Image.Image:
        s = self.size
        img = Image.new("RGB", (s, s + _TEXT_H), "white")
        img.paste(Image.fromarray(rgb), (0, 0))
        draw = ImageDraw.Draw(img)
        if arrow is not None:
            (x0, y0), (x1, y1) = self.env.camera.pixels(np.stack(arrow), s)
            if np.all(np.isfinite([x0, y0, x1, y1])):
                colour = (0, 160, 0) if opened else (220, 0, 0)
                draw.line([(x0, y0), (x1, y1)], fill=colour, width=3)
                r = 4
                draw.ellipse([x0 - r, y0 - r, x0 + r, y0 + r], outline=colour, width=2)
                head = np.array([x1 - x0, y1 - y0])
                n = float(np.linalg.norm(head))
                if n > 1e-6:
                    u = head / n
                    left = np.array([x1, y1]) - 8 * u + 5 * np.array([-u[1], u[0]])
                    right = np.array([x1, y1]) - 8 * u - 5 * np.array([-u[1], u[0]])
                    draw.polygon([(x1, y1), tuple(left), tuple(right)], fill=colour)
        draw.text((4, s + 7), caption, fill="black")
        return img

    def write(self, path: str | Path) -> Path:
        """Write the frames (and the final state) as an animated GIF; returns the path written."""
        if self.env is None:
            raise RuntimeError("EpisodeRecorder.write before any episode was recorded")
        out = Path(path)
        if out.suffix.lower() != ".gif":
            raise ValueError(f"video path must end in .gif, got {str(out)!r}")
        frames = self.frames + [self._frame(self._pending, f"final state after {len(self.frames)} step(s)")]
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_name(out.name + ".tmp")
        frames[0].save(tmp, format="GIF", save_all=True, append_images=frames[1:],
                       duration=int(1000 / self.fps), loop=0)
        tmp.replace(out)
        return out
