"""Reference grasps: one scripted palm pose per (hand, object class) that the physics test and pictures use.

Each is an approach direction, the palm's +x, a target point on the object (object frame) and a
preshape; the hand starts 35 cm back, moves in until it touches, backs off and closes.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taskgrasp_skill.envs.objects.base import ObjectInstance
from taskgrasp_skill.envs.transforms import look_frame
from taskgrasp_skill.hands import HandSpec


@dataclass(frozen=True)
class ScriptedGrasp:
    """A palm pose to start the approach from, and the preshape to close with."""

    world_T_palm_start: np.ndarray
    preshape: str


# Preshape per (hand, class) where the default one is marginal (found by sweeping object seeds 0-7).
PRESHAPE_OVERRIDES = {("human", "sedan"): "wrap"}


def _part_centre(obj: ObjectInstance, part: str) -> np.ndarray:
    return np.mean([p.pos for p in obj.primitives if p.part == part], axis=0)


def reference_grasp(hand: HandSpec, obj: ObjectInstance, start_distance: float = 0.35) -> ScriptedGrasp:
    """A power grasp that holds: side grasps on bottle and mug bodies, top grasps on hammer handle and car."""
    five = hand.five_fingered
    # Five-fingered hands wrap their fingers around the part, so the palm centre sits off to one side;
    # the SDH pinches across the part between thumb and fingers, centred on it.
    if obj.object_class in ("bottle", "mug"):
        target = np.array([0.0, 0.0, _part_centre(obj, "body")[2]])
        if obj.object_class == "bottle":
            target[2] = -0.5 * obj.size[2] + 0.45 * obj.params["body_height"]
        approach, x_hint, side = (1.0, 0.0, 0.0), ((0.0, 1.0, 0.0) if five else (0.0, 0.0, 1.0)), -0.03
    elif obj.object_class == "hammer":
        target = _part_centre(obj, "handle")
        target[0] = -0.5 * obj.size[0] + 0.06
        approach, x_hint, side = (0.0, 0.0, -1.0), ((0.0, 1.0, 0.0) if five else (1.0, 0.0, 0.0)), -0.025
    else:
        target = np.zeros(3)
        approach, x_hint, side = (0.0, 0.0, -1.0), ((0.0, 1.0, 0.0) if five else (1.0, 0.0, 0.0)), -0.035
    if five:
        target = target + side * np.asarray(x_hint)
    T = np.eye(4)
    T[:3, :3] = look_frame(np.asarray(approach), np.asarray(x_hint))
    T[:3, 3] = target - start_distance * np.asarray(approach)
    default = "power" if five else "parallel"
    return ScriptedGrasp(T, PRESHAPE_OVERRIDES.get((hand.name, obj.object_class), default))
