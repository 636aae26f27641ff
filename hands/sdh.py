"""Schunk-SDH-like three-finger hand: 7 DoF (one coupled base rotation, proximal and distal per finger)."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.hands.fingers import finish, phalanx_chain
from taskgrasp_skill.hands.spec import Coupling, Geom, HandSpec, Joint, Link, Site, frame_quat

BODY = (0.22, 0.23, 0.26, 1.0)
FINGER = (0.45, 0.47, 0.52, 1.0)
PALM_RADIUS, PALM_HEIGHT = 0.048, 0.06
BASE_RADIUS = 0.038  # the finger bases sit on this circle, thumb at -y, fingers 1 and 3 at +-x
PROXIMAL, DISTAL = 0.0865, 0.0685  # SDH-2 phalanx lengths
KNUCKLE = 0.018  # height of a finger's base block above the palm face


def _finger(prefix: str, xy: tuple[float, float], facing: tuple[float, float], base_range: tuple[float, float] | None):
    """Links of one finger standing on the palm face at `xy`, closing towards `facing` at zero rotation."""
    n = np.array([facing[0], facing[1], 0.0])
    base = Link(
        f"{prefix}_base", "palm", (xy[0], xy[1], PALM_HEIGHT),
        joint=Joint(f"{prefix}_base_joint", (0, 0, -1), base_range) if base_range else None,
        geoms=(Geom(f"{prefix}_base_geom", "box", (0.015, 0.015, KNUCKLE / 2), pos=(0, 0, KNUCKLE / 2), rgba=BODY,
                    mass=0.05),),
    )
    # Phalanx frames: bone along +z of the palm, curling towards `facing` (see fingers.FLEX_AXIS).
    chain, tip = phalanx_chain(
        prefix, base.name, (0, 0, KNUCKLE), frame_quat((0, 0, 1), tuple(n)), ("proximal", "distal"),
        (PROXIMAL, DISTAL), (0.0145, 0.013), ((-0.6, 1.57), (-0.6, 1.57)), FINGER, mass=0.05,
    )
    return [base, *chain], tip


def build() -> HandSpec:
    """The SDH-like hand model."""
    palm = Link(
        "palm", None,
        geoms=(Geom("palm_geom", "cylinder", (PALM_RADIUS, PALM_HEIGHT / 2), pos=(0, 0, PALM_HEIGHT / 2), rgba=BODY,
                    mass=0.5),),
    )
    s60, c60 = np.sin(np.pi / 3) * BASE_RADIUS, np.cos(np.pi / 3) * BASE_RADIUS
    f1, tip1 = _finger("finger1", (s60, c60), (0.0, -1.0), (0.0, np.pi / 2))
    thumb, tip2 = _finger("thumb", (0.0, -BASE_RADIUS), (0.0, 1.0), None)
    f3, tip3 = _finger("finger3", (-s60, c60), (0.0, -1.0), (-np.pi / 2, 0.0))  # mirrored: coupled by -1
    spec = HandSpec(
        name="sdh",
        links=(palm, *f1, *thumb, *f3),
        # The SDH approaches along its wrist axis: the palm frame's +z is the base's +z, on the palm face.
        palm=Site("palm_frame", "palm", (0.0, 0.0, PALM_HEIGHT)),
        fingertips=(tip2, tip1, tip3),
        preshapes=(),
        # One motor turns fingers 1 and 3 about their bases in opposite directions.
        couplings=(Coupling("finger3_base_joint", "finger1_base_joint", -1.0, 0.0),),
        kp=6.0,
        force_limit=1.6,
        five_fingered=False,
        finger_names=("thumb", "finger1", "finger3"),
    )
    curl = ("finger1", "thumb", "finger3")
    par_open = {"finger1_base": 0.0} | {f"{f}_proximal": -0.55 for f in curl} | {f"{f}_distal": 0.1 for f in curl}
    par_closed = {"finger1_base": 0.0} | {f"{f}_proximal": 1.3 for f in curl} | {f"{f}_distal": 0.9 for f in curl}
    sph_open = {"finger1_base": np.pi / 3} | {f"{f}_proximal": -0.55 for f in curl} | {f"{f}_distal": 0.1 for f in curl}
    sph_closed = {"finger1_base": np.pi / 3} | {f"{f}_proximal": 1.3 for f in curl} | {f"{f}_distal": 0.9 for f in curl}
    return finish(spec, [("parallel", par_open, par_closed), ("spherical", sph_open, sph_closed)])
