"""Toy sedan: body, cabin and roof, four wheels, and a driving direction (+x)."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.envs.objects.base import ObjectGenerator, ObjectInstance, OrientedBox, Primitive, assemble

PAINT = (0.15, 0.35, 0.8, 1.0)
ROOF = (0.85, 0.85, 0.9, 1.0)
TYRE = (0.08, 0.08, 0.08, 1.0)
LAMP = (1.0, 0.9, 0.3, 1.0)
ALONG_Y = (float(np.sqrt(0.5)), -float(np.sqrt(0.5)), 0.0, 0.0)
WHEEL_WIDTH = 0.012


class Sedan(ObjectGenerator):
    """A toy car on its wheels, driving towards +x; headlamps mark the front."""

    name = "sedan"
    ranges = {
        "length": (0.13, 0.20),
        "width": (0.055, 0.085),
        "body_height": (0.025, 0.040),
        "cabin_ratio": (0.45, 0.60),
        "cabin_height": (0.022, 0.035),
        "wheel_radius": (0.016, 0.024),
        "mass": (0.12, 0.25),
    }

    def _build(self, seed: int, p: dict[str, float]) -> ObjectInstance:
        L, W, hb, cr, hc, rw = (p[k] for k in ("length", "width", "body_height", "cabin_ratio", "cabin_height",
                                               "wheel_radius"))
        z_body = rw + hb / 2  # the body's underside is level with the axles
        Lc, Wc = cr * L, 0.86 * W
        xc = -0.06 * L  # the cabin sits a little behind the middle, as on a sedan
        roof_h = 0.2 * hc
        prims = [
            Primitive("box", (L / 2, W / 2, hb / 2), (0.0, 0.0, z_body), "body", rgba=PAINT),
            Primitive("box", (Lc / 2, Wc / 2, (hc - roof_h) / 2), (xc, 0.0, rw + hb + (hc - roof_h) / 2), "cabin",
                      rgba=PAINT),
            Primitive("box", (0.92 * Lc / 2, 0.92 * Wc / 2, roof_h / 2), (xc, 0.0, rw + hb + hc - roof_h / 2), "roof",
                      rgba=ROOF),
        ]
        boxes = [
            OrientedBox((0.0, 0.0, z_body), (L / 2, W / 2, hb / 2), "body"),
            OrientedBox((xc, 0.0, rw + hb + (hc - roof_h) / 2), (Lc / 2, Wc / 2, (hc - roof_h) / 2), "cabin"),
            OrientedBox((xc, 0.0, rw + hb + hc - roof_h / 2), (0.92 * Lc / 2, 0.92 * Wc / 2, roof_h / 2), "roof"),
        ]
        xw = 0.33 * L
        for sx, sy in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
            c = (sx * xw, sy * (W / 2 + WHEEL_WIDTH / 2), rw)
            prims.append(Primitive("cylinder", (rw, WHEEL_WIDTH / 2), c, "wheel", ALONG_Y, TYRE))
            boxes.append(OrientedBox(c, (rw, WHEEL_WIDTH / 2, rw), "wheel"))
        for sy in (1, -1):  # headlamps: visual only, they show the driving direction
            prims.append(Primitive("sphere", (0.006,), (L / 2, sy * 0.3 * W, z_body + 0.2 * hb), "lamp", rgba=LAMP,
                                   collide=False))
        vols = {
            "body": L * W * hb,
            "cabin": Lc * Wc * (hc - roof_h),
            "roof": 0.92**2 * Lc * Wc * roof_h,
            "wheel": 4 * np.pi * rw**2 * WHEEL_WIDTH,
        }
        marks = {"forward": (1.0, 0.0, 0.0), "up": (0.0, 0.0, 1.0)}
        return assemble(self.name, seed, p, prims, boxes, vols, p["mass"], marks)
