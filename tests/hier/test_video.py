"""have.eval.hier_video: MuJoCo's offscreen renderer, or a message that says why not and what to install."""

import os
import subprocess
import sys

import pytest

pytest.importorskip("mujoco")

PROBE = "from have.eval.hier_video import renderer_problem; print(renderer_problem())"


def _probe(backend: str) -> str:
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "PYOPENGL_PLATFORM")}
    out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, timeout=120,
                         env={**env, "MUJOCO_GL": backend})
    assert out.returncode == 0, out.stderr
    return out.stdout.strip().splitlines()[-1]


def test_a_backend_that_cannot_render_is_named_with_the_fix():
    line = _probe("glfw")  # a window-system backend without a display: never renders
    assert "MuJoCo cannot render offscreen here (MUJOCO_GL=glfw" in line and "libosmesa6" in line, line
    assert "without --video" in line
