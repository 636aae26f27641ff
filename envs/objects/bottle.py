"""Bottle: body, shoulder and neck, and a cap with the opening on top."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.envs.objects.base import ObjectGenerator, ObjectInstance, OrientedBox, Primitive, assemble

GLASS = (0.35, 0.62, 0.45, 1.0)
CAP = (0.85, 0.2, 0.15, 1.0)


class Bottle(ObjectGenerator):
    """A drinks bottle standing upright; its opening is the top of the cap."""

    name = "bottle"
    ranges = {
        "radius": (0.030, 0.042),
        "body_height": (0.13, 0.19),
        "shoulder_height": (0.025, 0.040),
        "neck_radius": (0.012, 0.016),
        "neck_height": (0.030, 0.050),
        "cap_height": (0.012, 0.020),
        "mass": (0.25, 0.45),
    }

    def _build(self, seed: int, p: dict[str, float]) -> ObjectInstance:
        r, hb, hs, rn, hn, hc = (p[k] for k in ("radius", "body_height", "shoulder_height", "neck_radius",
                                                 "neck_height", "cap_height"))
        r_low, r_up = 0.8 * r, max(0.5 * r, 1.3 * rn)  # the shoulder narrows in two steps
        rc = rn + 0.002
        z = 0.0
        prims, boxes, vols = [], [], {}
        for part, radius, height, rgba in (("body", r, hb, GLASS), ("shoulder", r_low, hs / 2, GLASS),
                                           ("shoulder", r_up, hs / 2, GLASS), ("neck", rn, hn, GLASS),
                                           ("cap", rc, hc, CAP)):
            prims.append(Primitive("cylinder", (radius, height / 2), (0.0, 0.0, z + height / 2), part, rgba=rgba))
            boxes.append(OrientedBox((0.0, 0.0, z + height / 2), (radius, radius, height / 2), part))
            vols[part] = vols.get(part, 0.0) + np.pi * radius**2 * height
            z += height
        marks = {"opening": (0.0, 0.0, z), "opening_normal": (0.0, 0.0, 1.0), "opening_radius": (rn,)}
        return assemble(self.name, seed, p, prims, boxes, vols, p["mass"], marks)
