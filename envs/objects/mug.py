"""Mug: a hollow body with an opening on top, a bottom, and a handle."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.envs.objects.base import ObjectGenerator, ObjectInstance, OrientedBox, Primitive, assemble

CERAMIC = (0.92, 0.9, 0.82, 1.0)
HANDLE = (0.75, 0.35, 0.2, 1.0)
WALL_SEGMENTS = 16  # the hollow wall is a ring of boxes: MuJoCo has no hollow primitive


class Mug(ObjectGenerator):
    """A mug standing upright with its handle towards +x."""

    name = "mug"
    ranges = {
        "radius": (0.035, 0.048),
        "height": (0.080, 0.110),
        "wall": (0.005, 0.007),
        "handle_reach": (0.028, 0.040),
        "mass": (0.25, 0.40),
    }

    def _build(self, seed: int, p: dict[str, float]) -> ObjectInstance:
        R, h, t, reach = p["radius"], p["height"], p["wall"], p["handle_reach"]
        tb = 0.008  # bottom thickness
        prims = [Primitive("cylinder", (R, tb / 2), (0.0, 0.0, tb / 2), "bottom", rgba=CERAMIC)]
        half_chord = R * np.tan(np.pi / WALL_SEGMENTS)
        wall_h = h - tb
        for k in range(WALL_SEGMENTS):
            a = 2 * np.pi * k / WALL_SEGMENTS
            quat = (float(np.cos(a / 2)), 0.0, 0.0, float(np.sin(a / 2)))
            pos = ((R - t / 2) * np.cos(a), (R - t / 2) * np.sin(a), tb + wall_h / 2)
            prims.append(Primitive("box", (t / 2, half_chord, wall_h / 2), tuple(map(float, pos)), "body",
                                   quat=quat, rgba=CERAMIC))
        rh = 0.0065  # handle bar radius
        z_top, z_bot = 0.80 * h, 0.25 * h
        x0, x1 = R - 0.002, R + reach
        for a, b in (((x0, z_top), (x1, z_top)), ((x0, z_bot), (x1, z_bot)), ((x1, z_bot), (x1, z_top))):
            c = ((a[0] + b[0]) / 2, 0.0, (a[1] + b[1]) / 2)
            length = float(np.hypot(b[0] - a[0], b[1] - a[1]))
            # capsules are along local z: horizontal bars rotate by 90 deg about y
            quat = (1.0, 0.0, 0.0, 0.0) if a[0] == b[0] else (float(np.sqrt(0.5)), 0.0, float(np.sqrt(0.5)), 0.0)
            prims.append(Primitive("capsule", (rh, length / 2), c, "handle", quat=quat, rgba=HANDLE))
        boxes = [
            OrientedBox((0.0, 0.0, h / 2), (R, R, h / 2), "body"),
            OrientedBox(((R + x1 + rh) / 2, 0.0, (z_top + z_bot) / 2), ((x1 + rh - R) / 2, rh, (z_top - z_bot) / 2 + rh),
                        "handle"),
        ]
        vols = {
            "bottom": np.pi * R**2 * tb,
            "body": np.pi * (R**2 - (R - t) ** 2) * wall_h,
            "handle": np.pi * rh**2 * (2 * reach + (z_top - z_bot)),
        }
        marks = {"opening": (0.0, 0.0, h), "opening_normal": (0.0, 0.0, 1.0), "opening_radius": (R - t,)}
        return assemble(self.name, seed, p, prims, boxes, vols, p["mass"], marks)
