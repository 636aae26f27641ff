"""Human hand: 20 DoF (four per finger, an opposable four-joint thumb), adult-sized (~19 cm wrist to tip)."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.hands.fingers import finish, phalanx_chain
from taskgrasp_skill.hands.spec import Geom, HandSpec, Joint, Link, Site, frame_quat

SKIN = (0.87, 0.72, 0.60, 1.0)
PALM_LENGTH, PALM_HALF_WIDTH, PALM_HALF_THICK = 0.095, 0.040, 0.012

# name: (MCP position in the wrist frame, phalanx lengths, radii)
FINGERS = {
    "index": ((0.092, -0.027, 0.0), (0.040, 0.024, 0.020), (0.0090, 0.0082, 0.0075)),
    "middle": ((0.095, -0.009, 0.0), (0.044, 0.028, 0.021), (0.0092, 0.0085, 0.0077)),
    "ring": ((0.091, 0.009, 0.0), (0.041, 0.027, 0.021), (0.0088, 0.0080, 0.0073)),
    "little": ((0.084, 0.027, 0.0), (0.033, 0.020, 0.018), (0.0080, 0.0072, 0.0066)),
}
# Thumb: its root (carpometacarpal) sits near the wrist on the -y side; flat, it points outwards-forwards
# (THUMB_DIR); its first joint rolls it about the palm's long axis (-x) in front of the palm: opposition.
THUMB_ROOT = (0.024, -0.024, 0.004)
THUMB_DIR = np.array([0.5, -0.866, 0.0])
THUMB_CURL = np.array([0.866, 0.5, 0.0])  # where thumb flexion moves the tip when flat: towards the fingers


def build() -> HandSpec:
    """The human hand model."""
    palm_geom = Geom(
        "palm_geom", "box", (PALM_LENGTH / 2, PALM_HALF_WIDTH, PALM_HALF_THICK), pos=(PALM_LENGTH / 2, 0, 0),
        rgba=SKIN, mass=0.3,
    )
    wrist_geom = Geom("wrist_geom", "capsule", (0.024,), fromto=(-0.03, 0, 0, 0.0, 0, 0), rgba=SKIN, mass=0.1)
    links = [Link("palm", None, geoms=(palm_geom, wrist_geom))]
    tips = []
    for finger, (pos, lengths, radii) in FINGERS.items():
        knuckle = Link(
            f"{finger}_knuckle", "palm", pos, joint=Joint(f"{finger}_knuckle_joint", (0, 0, 1), (-0.3, 0.3)),
            geoms=(Geom(f"{finger}_knuckle_geom", "sphere", (radii[0] * 1.05,), rgba=SKIN, mass=0.01),),
        )
        chain, tip = phalanx_chain(
            finger, knuckle.name, (0, 0, 0), (1, 0, 0, 0), ("proximal", "middle", "distal"), lengths, radii,
            ((-0.2, 1.6), (0.0, 1.75), (0.0, 1.4)), SKIN,
        )
        links += [knuckle, *chain]
        tips.append(tip)
    root_quat = frame_quat(THUMB_DIR, THUMB_CURL)
    R = np.column_stack([THUMB_DIR, np.cross(THUMB_CURL, THUMB_DIR), THUMB_CURL])
    opp_axis = tuple(R.T @ np.array([-1.0, 0.0, 0.0]))
    thumb_root = Link(
        "thumb_root", "palm", THUMB_ROOT, root_quat, Joint("thumb_root_joint", opp_axis, (0.0, 1.6)),
        geoms=(Geom("thumb_root_geom", "sphere", (0.014,), rgba=SKIN, mass=0.02),),
    )
    chain, tip = phalanx_chain(
        "thumb", "thumb_root", (0, 0, 0), (1, 0, 0, 0), ("metacarpal", "proximal", "distal"),
        (0.046, 0.032, 0.027), (0.0115, 0.0098, 0.0088), ((-0.3, 0.9), (-0.1, 1.0), (-0.2, 1.3)), SKIN,
    )
    links += [thumb_root, *chain]
    tips.insert(0, tip)
    spec = HandSpec(
        name="human",
        links=tuple(links),
        palm=Site("palm_frame", "palm", (0.050, 0.0, PALM_HALF_THICK)),
        fingertips=tuple(tips),
        preshapes=(),
        kp=2.0,
        force_limit=0.6,
        five_fingered=True,
        wrap_offset=0.03,
        finger_names=("thumb", *FINGERS),
    )
    flex = ("proximal", "middle", "distal")
    power_open = {"thumb_root": 0.1, "thumb_metacarpal": -0.2, "thumb_proximal": 0.0, "thumb_distal": 0.0}
    power_open |= {f"{f}_{p}": 0.1 for f in FINGERS for p in flex}
    power_closed = {"thumb_root": 1.35, "thumb_metacarpal": 0.8, "thumb_proximal": 0.8, "thumb_distal": 0.9}
    power_closed |= {f"{f}_{p}": v for f in FINGERS for p, v in zip(flex, (1.6, 1.75, 1.3))}
    # A second power grasp with the thumb already half opposed: it closes around the part from the
    # side where "power" sweeps the thumb in from the palm plane.
    wrap_open = power_open | {"thumb_root": 0.7, "thumb_metacarpal": -0.3, "thumb_proximal": 0.0, "thumb_distal": 0.0}
    wrap_closed = power_closed | {"thumb_root": 1.4, "thumb_metacarpal": 0.9, "thumb_proximal": 0.8, "thumb_distal": 0.9}
    return finish(spec, [("power", power_open, power_closed), ("wrap", wrap_open, wrap_closed)])
