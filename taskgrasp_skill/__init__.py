"""taskgrasp-skill: task-oriented grasp planning by probabilistic inference (Song et al., T-RO 2015)."""

import os as _os

# MuJoCo picks its GL backend when it is first imported; without a display, default to software EGL
# so offscreen rendering works on headless machines (set MUJOCO_GL yourself to override).
if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"
