"""The hand models: one `HandSpec` per hand, emitted as MJCF (floating, fixed, robosuite) and URDF."""

from __future__ import annotations

from functools import cache

from taskgrasp_skill.exceptions import check_name
from taskgrasp_skill.hands.spec import Coupling, Geom, HandSpec, Joint, Link, Preshape, Site

HAND_NAMES = ("human", "armar", "sdh")
ROBOT_HAND_NAMES = ("armar", "sdh")


@cache
def get_hand(name: str) -> HandSpec:
    """The hand called `name` (one of HAND_NAMES)."""
    check_name("hand", name, HAND_NAMES)
    if name == "human":
        from taskgrasp_skill.hands import human as module
    elif name == "armar":
        from taskgrasp_skill.hands import armar as module
    else:
        from taskgrasp_skill.hands import sdh as module
    return module.build()


__all__ = ["HAND_NAMES", "ROBOT_HAND_NAMES", "get_hand", "HandSpec", "Link", "Joint", "Geom", "Site", "Coupling",
           "Preshape"]
