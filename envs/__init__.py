"""The worlds: the imitation world (`make_imitation_env`, its table a `SceneConfig`), the grasp world of the
database's trials, the procedural objects, and their gymnasium faces (`taskgrasp_skill.envs.gym`).

`SceneConfig` loads with the package; `make_imitation_env` and `TaskGraspImitation` load robosuite and the
skill's world types on first use (PEP 562), since the skill itself imports this package's grasp world.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING

from taskgrasp_skill.envs.scene import SCENES, SceneConfig, scene_named

# eagerly, a first import of the skill would re-enter it half made: skill -> envs -> imitation -> skill
_LAZY = {"make_imitation_env": "taskgrasp_skill.envs.factory", "TaskGraspImitation": "taskgrasp_skill.envs.imitation"}
__all__ = ["SCENES", "SceneConfig", "TaskGraspImitation", "make_imitation_env", "scene_named"]

if TYPE_CHECKING:  # for type checkers and IDEs; at run time the names load lazily
    from taskgrasp_skill.envs.factory import make_imitation_env
    from taskgrasp_skill.envs.imitation import TaskGraspImitation


def __getattr__(name: str) -> object:
    """The imitation world's factory or class, imported from its module on first use."""
    if name not in _LAZY:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(_LAZY[name]), name)
    globals()[name] = value
    return value
