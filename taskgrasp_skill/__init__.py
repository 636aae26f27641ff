"""taskgrasp-skill: task-oriented grasp planning by probabilistic inference (Song et al., T-RO 2015)."""

import os as _os

# MuJoCo picks its GL backend when it is first imported; without a display, default to software EGL
# so offscreen rendering works on headless machines (set MUJOCO_GL yourself to override).
if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

__version__ = "0.1.0"


def _register_gym_envs() -> None:
    """Register the gymnasium ids lazily (entry points are strings: nothing heavy is imported here)."""
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return
    for env_id, entry in (("taskgrasp/Imitation-v0", "taskgrasp_skill.envs.gym:ImitationGymEnv"),
                          ("taskgrasp/ImitationSkill-v0", "taskgrasp_skill.envs.gym:make_macro_env")):
        if env_id not in gymnasium.registry:
            gymnasium.register(env_id, entry_point=entry)


_register_gym_envs()
