"""Hammer: a handle and a head with a face and a claw."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.envs.objects.base import ObjectGenerator, ObjectInstance, OrientedBox, Primitive, assemble

WOOD = (0.72, 0.52, 0.3, 1.0)
STEEL = (0.45, 0.47, 0.5, 1.0)
ALONG_X = (float(np.sqrt(0.5)), 0.0, float(np.sqrt(0.5)), 0.0)  # local z -> object x
ALONG_Y = (float(np.sqrt(0.5)), -float(np.sqrt(0.5)), 0.0, 0.0)  # local z -> object y


class Hammer(ObjectGenerator):
    """A claw hammer lying flat: handle along +x, head at the +x end, face towards +y, claw towards -y."""

    name = "hammer"
    ranges = {
        "handle_length": (0.22, 0.32),
        "handle_radius": (0.012, 0.016),
        "head_length": (0.09, 0.13),
        "head_size": (0.022, 0.030),
        "mass": (0.35, 0.60),
    }

    def _build(self, seed: int, p: dict[str, float]) -> ObjectInstance:
        L, rh, lh, s = p["handle_length"], p["handle_radius"], p["head_length"], p["head_size"]
        handle_len = L - s  # the handle ends where the head starts: no overlap
        face_len, claw_len = 0.45 * lh, 0.55 * lh
        x_head = L - s / 2
        claw_thick = 0.7 * s
        prims = [
            Primitive("cylinder", (rh, handle_len / 2), (handle_len / 2, 0.0, 0.0), "handle", ALONG_X, WOOD),
            Primitive("cylinder", (s / 2, face_len / 2), (x_head, face_len / 2, 0.0), "head_face", ALONG_Y, STEEL),
            Primitive("box", (s / 2, claw_len / 2, claw_thick / 2), (x_head, -claw_len / 2, 0.0), "head_claw",
                      rgba=STEEL),
        ]
        boxes = [
            OrientedBox((handle_len / 2, 0.0, 0.0), (handle_len / 2, rh, rh), "handle"),
            OrientedBox((x_head, face_len / 2, 0.0), (s / 2, face_len / 2, s / 2), "head_face"),
            OrientedBox((x_head, -claw_len / 2, 0.0), (s / 2, claw_len / 2, claw_thick / 2), "head_claw"),
        ]
        vols = {
            "handle": np.pi * rh**2 * handle_len,
            "head_face": np.pi * (s / 2) ** 2 * face_len,
            "head_claw": s * claw_len * claw_thick,
        }
        marks = {"head_direction": (1.0, 0.0, 0.0)}
        return assemble(self.name, seed, p, prims, boxes, vols, p["mass"], marks)
