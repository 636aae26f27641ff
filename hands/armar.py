"""Armar-like humanoid hand: 11 DoF, five fingers of human proportions, distal joints coupled to middle ones."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.hands.fingers import finish, phalanx_chain
from taskgrasp_skill.hands.spec import Coupling, Geom, HandSpec, Joint, Link, Site, frame_quat

METAL = (0.62, 0.64, 0.70, 1.0)
DARK = (0.25, 0.27, 0.32, 1.0)
S = 1.08  # a little larger than the human hand, as the humanoid's hand is
PALM_LENGTH, PALM_HALF_WIDTH, PALM_HALF_THICK = 0.095 * S, 0.042 * S, 0.015

FINGERS = {
    "index": ((0.092 * S, -0.028 * S, 0.0), (0.042 * S, 0.026 * S, 0.022 * S)),
    "middle": ((0.095 * S, -0.0095 * S, 0.0), (0.045 * S, 0.029 * S, 0.022 * S)),
    "ring": ((0.091 * S, 0.0095 * S, 0.0), (0.042 * S, 0.027 * S, 0.021 * S)),
    "pinky": ((0.084 * S, 0.028 * S, 0.0), (0.034 * S, 0.021 * S, 0.019 * S)),
}
RADII = (0.0095, 0.0088, 0.0080)
THUMB_ROOT = (0.026 * S, -0.026 * S, 0.006)
THUMB_DIR = np.array([0.5, -0.866, 0.0])
THUMB_CURL = np.array([0.866, 0.5, 0.0])


def build() -> HandSpec:
    """The Armar-like hand model: thumb opposition, thumb MCP and IP, and two joints per finger (11 DoF)."""
    palm_geom = Geom(
        "palm_geom", "box", (PALM_LENGTH / 2, PALM_HALF_WIDTH, PALM_HALF_THICK), pos=(PALM_LENGTH / 2, 0, 0),
        rgba=DARK, mass=0.3,
    )
    wrist_geom = Geom("wrist_geom", "cylinder", (0.032, 0.015), quat=(0.7071068, 0, 0.7071068, 0),
                      pos=(-0.012, 0, 0), rgba=DARK, mass=0.1)
    links = [Link("palm", None, geoms=(palm_geom, wrist_geom))]
    couplings = []
    tips = []
    for finger, (pos, lengths) in FINGERS.items():
        chain, tip = phalanx_chain(
            finger, "palm", pos, (1, 0, 0, 0), ("proximal", "middle", "distal"), lengths, RADII,
            ((-0.1, 1.57), (0.0, 1.57), (0.0, 1.57)), METAL,
        )
        links += chain
        tips.append(tip)
        # The humanoid's fingers close their last two joints with one actuator: distal mimics middle.
        couplings.append(Coupling(f"{finger}_distal_joint", f"{finger}_middle_joint", 1.0, 0.0))
    R = np.column_stack([THUMB_DIR, np.cross(THUMB_CURL, THUMB_DIR), THUMB_CURL])
    opp_axis = tuple(R.T @ np.array([-1.0, 0.0, 0.0]))
    metacarpal_len = 0.045 * S
    thumb_root = Link(
        "thumb_root", "palm", THUMB_ROOT, frame_quat(THUMB_DIR, THUMB_CURL),
        Joint("thumb_root_joint", opp_axis, (0.0, 1.6)),
        geoms=(Geom("thumb_root_geom", "capsule", (0.0125,), fromto=(0, 0, 0, metacarpal_len, 0, 0),
                    rgba=METAL, mass=0.03),),
    )
    chain, tip = phalanx_chain(
        "thumb", "thumb_root", (metacarpal_len, 0, 0), (1, 0, 0, 0), ("proximal", "distal"),
        (0.034 * S, 0.028 * S), (0.0105, 0.0095), ((-0.2, 1.3), (-0.2, 1.4)), METAL,
    )
    links += [thumb_root, *chain]
    tips.insert(0, tip)
    spec = HandSpec(
        name="armar",
        links=tuple(links),
        palm=Site("palm_frame", "palm", (0.052 * S, 0.0, PALM_HALF_THICK)),
        fingertips=tuple(tips),
        preshapes=(),
        couplings=tuple(couplings),
        kp=2.5,
        force_limit=0.7,
        five_fingered=True,
        wrap_offset=0.032,
        finger_names=("thumb", *FINGERS),
    )
    power_open = {"thumb_root": 0.1, "thumb_proximal": 0.0, "thumb_distal": 0.0}
    power_open |= {f"{f}_{p}": 0.1 for f in FINGERS for p in ("proximal", "middle")}
    power_closed = {"thumb_root": 1.35, "thumb_proximal": 1.1, "thumb_distal": 1.2}
    power_closed |= {f"{f}_{p}": 1.57 for f in FINGERS for p in ("proximal", "middle")}
    # A second power grasp with the thumb already half opposed (see the human hand).
    wrap_open = power_open | {"thumb_root": 0.7, "thumb_proximal": 0.0, "thumb_distal": 0.0}
    wrap_closed = power_closed | {"thumb_root": 1.4, "thumb_proximal": 1.1, "thumb_distal": 1.2}
    return finish(spec, [("power", power_open, power_closed), ("wrap", wrap_open, wrap_closed)])
