"""taskgrasp-skill: task-oriented grasp planning by probabilistic inference (Song et al., T-RO 2015).

The public API, importable from the package itself:

    from taskgrasp_skill import SkillConfig, TaskGraspSkill, make_imitation_env, run_episode

`TaskGraspSkill` infers the goal of a human demonstration and chooses an object and a grasp for the
robot's hand (`SkillConfig` holds its settings); `make_imitation_env` builds the robosuite world of the
imitation loop (`SceneConfig` its table); `run_episode` runs one episode and returns an `EpisodeOutcome`.
Importing the package registers the gymnasium ids `taskgrasp/Imitation-v0` and `taskgrasp/ImitationSkill-v0`.
"""

from __future__ import annotations

import importlib
import logging
import os as _os
from typing import TYPE_CHECKING

from taskgrasp_skill._version import __version__

# MuJoCo picks its GL backend when it is first imported; without a display, default to software EGL
# so offscreen rendering works on headless machines (set MUJOCO_GL yourself to override).
if not _os.environ.get("DISPLAY"):
    _os.environ.setdefault("MUJOCO_GL", "egl")

# robosuite warns at import about its own optional set-up (a private macro file, robosuite_models, mink's IK),
# none of which this package uses; only those start-up lines are dropped, robosuite's other warnings stay.
_ROBOSUITE_STARTUP = ("No private macro file found", "It is recommended to use a private macro file",
                      "To setup, run:", "Could not import robosuite_models", "Could not load the mink-based")


def _not_robosuite_startup(record: logging.LogRecord) -> bool:
    """False for robosuite's start-up warnings about its optional set-up."""
    return not str(record.msg).startswith(_ROBOSUITE_STARTUP)


logging.getLogger("robosuite_logs").addFilter(_not_robosuite_startup)

# Public names and the modules they live in: loaded on first use, so `import taskgrasp_skill` (and the
# command line's --help) does not pay for MuJoCo, robosuite and the networks.
_PUBLIC = {
    "TaskGraspSkill": "taskgrasp_skill.skill", "SkillConfig": "taskgrasp_skill.skill",
    "Demonstration": "taskgrasp_skill.skill", "Candidate": "taskgrasp_skill.skill",
    "SkillWorld": "taskgrasp_skill.skill", "RehearsalWorld": "taskgrasp_skill.skill",
    "GoalEstimate": "taskgrasp_skill.skill", "Plan": "taskgrasp_skill.skill",
    "Experience": "taskgrasp_skill.skill", "episode_experience": "taskgrasp_skill.loop",
    "make_imitation_env": "taskgrasp_skill.envs", "SceneConfig": "taskgrasp_skill.envs",
    "run_episode": "taskgrasp_skill.loop", "EpisodeOutcome": "taskgrasp_skill.loop",
    "EpisodeObserver": "taskgrasp_skill.loop", "summarize": "taskgrasp_skill.loop",
    "EpisodeRecorder": "taskgrasp_skill.record", "RerunObserver": "taskgrasp_skill.record",
}
__all__ = ["__version__", *_PUBLIC]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from taskgrasp_skill.envs import SceneConfig, make_imitation_env
    from taskgrasp_skill.loop import EpisodeObserver, EpisodeOutcome, episode_experience, run_episode, summarize
    from taskgrasp_skill.record import EpisodeRecorder, RerunObserver
    from taskgrasp_skill.skill import (Candidate, Demonstration, Experience, GoalEstimate, Plan, RehearsalWorld,
                                       SkillConfig, SkillWorld, TaskGraspSkill)


def __getattr__(name: str) -> object:
    """A public name, imported from its module on first use (PEP 562)."""
    if name not in _PUBLIC:
        raise AttributeError(f"module 'taskgrasp_skill' has no attribute {name!r}")
    value = getattr(importlib.import_module(_PUBLIC[name]), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_PUBLIC))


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
