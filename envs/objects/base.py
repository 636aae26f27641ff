"""ObjectInstance: a procedurally generated object built from primitives, each geom labelled with its part.

Object frame: origin at the centre of the axis-aligned bounding box, +z up as the object stands on a
table (bottle, mug, sedan upright; the hammer lying flat with its handle along +x and head at +x).
"""

from __future__ import annotations

import abc
import zlib
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field

import numpy as np

from taskgrasp_skill.envs.physics import (
    DEFAULT_PHYSICS,
    ON_RIM_CONAFFINITY,
    ON_RIM_CONTYPE,
    REST_PLATE_CONAFFINITY,
    REST_PLATE_CONTYPE,
    WORLD_CONAFFINITY,
    WORLD_CONTYPE,
    PhysicsSettings,
)
from taskgrasp_skill.exceptions import InvalidInputError

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class Primitive:
    """One geom: MuJoCo type and size, pose in the object frame (wxyz), semantic part label."""

    type: str  # "box" | "cylinder" | "capsule" | "sphere"
    size: tuple[float, ...]
    pos: Vec3
    part: str
    quat: Quat = (1.0, 0.0, 0.0, 0.0)
    rgba: tuple[float, float, float, float] = (0.6, 0.6, 0.6, 1.0)
    collide: bool = True  # a visual-only geom (e.g. a painted line) does not collide


@dataclass(frozen=True)
class OrientedBox:
    """A box of the object's box decomposition: centre, half sizes, wxyz orientation, part label."""

    center: Vec3
    half_sizes: Vec3
    part: str
    quat: Quat = (1.0, 0.0, 0.0, 0.0)

    @property
    def volume(self) -> float:
        """Volume of the box."""
        return float(8.0 * np.prod(self.half_sizes))

    def rotation(self) -> np.ndarray:
        """3x3 rotation of the box frame in the object frame."""
        from scipy.spatial.transform import Rotation

        w, x, y, z = self.quat
        return Rotation.from_quat([x, y, z, w]).as_matrix()

    def contains(self, points: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which of `points` (N, 3, object frame) lie inside the box grown by `margin`."""
        local = (np.asarray(points) - np.asarray(self.center)) @ self.rotation()
        return np.all(np.abs(local) <= np.asarray(self.half_sizes) + margin, axis=-1)


@dataclass(frozen=True)
class ObjectInstance:
    """One generated object: class, generator parameters and seed, primitives, parts and box decomposition."""

    object_class: str
    params: dict
    seed: int
    primitives: tuple[Primitive, ...]
    boxes: tuple[OrientedBox, ...]
    part_volumes: dict[str, float]
    mass: float
    # Task-relevant landmarks in the object frame, e.g. "opening" (bottle, mug), "forward" (sedan).
    landmarks: dict[str, tuple[float, ...]] = field(default_factory=dict)

    @property
    def parts(self) -> tuple[str, ...]:
        """The semantic part labels of the colliding geoms, in first-use order."""
        return tuple(dict.fromkeys(p.part for p in self.primitives if p.collide))

    @property
    def volume(self) -> float:
        """Solid volume (analytic, from the parts' exact primitive volumes)."""
        return float(sum(self.part_volumes.values()))

    @property
    def bbox_min(self) -> np.ndarray:
        """Lower corner of the axis-aligned bounding box in the object frame."""
        return -0.5 * self.size

    @property
    def size(self) -> np.ndarray:
        """Bounding-box dimensions (x, y, z) in metres: the `size` feature."""
        return np.asarray(self.params["bbox"], dtype=float)

    @property
    def decomposition_volume(self) -> float:
        """Summed volume of the box decomposition (the boxes do not overlap by construction)."""
        return float(sum(b.volume for b in self.boxes))

    @property
    def convexity(self) -> float:
        """The `conv` feature: box-decomposition volume / bounding-box volume."""
        return self.decomposition_volume / float(np.prod(self.size))

    @property
    def eccentricity(self) -> float:
        """The `ecce` feature: smallest / largest bounding-box dimension."""
        return float(self.size.min() / self.size.max())

    def part_of_box(self, i: int) -> str:
        """Part label of decomposition box `i`."""
        return self.boxes[i].part

    def body_element(
        self, name: str, physics: PhysicsSettings = DEFAULT_PHYSICS, pos=(0, 0, 0), quat=(1, 0, 0, 0), free=True,
        on_rim: bool = False,
    ) -> ET.Element:
        """An MJCF <body> holding the object's geoms (named `{name}_{part}_{i}`), mass spread by volume.

        `on_rim`: the object stands on its rim on a stand (geoms with STAND_CONTYPE / STAND_CONAFFINITY): its
        geoms then skip the stand, which meets its `rest_plates` instead (named `{name}_rest_{k}`).
        """
        body = ET.Element("body", name=name, pos=" ".join(map(str, pos)), quat=" ".join(map(str, quat)))
        if free:
            ET.SubElement(body, "freejoint", name=f"{name}_free")
        solid = [p for p in self.primitives if p.collide]
        vols = np.array([primitive_volume(p) for p in solid])
        masses = self.mass * vols / vols.sum()
        contype, conaffinity = (ON_RIM_CONTYPE, ON_RIM_CONAFFINITY) if on_rim else (WORLD_CONTYPE, WORLD_CONAFFINITY)
        k = 0
        for i, p in enumerate(self.primitives):
            attrs = {"name": f"{name}_{p.part}_{i}", "type": p.type, "size": " ".join(f"{v:.6g}" for v in p.size),
                     "pos": " ".join(f"{v:.6g}" for v in p.pos), "quat": " ".join(f"{v:.6g}" for v in p.quat),
                     "rgba": " ".join(f"{v:.3g}" for v in p.rgba), "group": "0"}
            if p.collide:
                attrs |= {"mass": f"{masses[k]:.6g}", "contype": str(contype),
                          "conaffinity": str(conaffinity)} | physics.geom_attrs()
                k += 1
            else:
                attrs |= {"mass": "0", "contype": "0", "conaffinity": "0", "group": "1"}
            ET.SubElement(body, "geom", attrs)
        if on_rim:  # invisible (alpha 0) but in group 0: robosuite keeps only groups 0 and 1 of an object
            for k, p in enumerate(self.rest_plates()):
                ET.SubElement(body, "geom", {
                    "name": f"{name}_rest_{k}", "type": p.type, "size": " ".join(f"{v:.6g}" for v in p.size),
                    "pos": " ".join(f"{v:.6g}" for v in p.pos), "quat": " ".join(f"{v:.6g}" for v in p.quat),
                    "rgba": "0 0 0 0", "group": "0", "mass": "0", "contype": str(REST_PLATE_CONTYPE),
                    "conaffinity": str(REST_PLATE_CONAFFINITY)} | physics.geom_attrs())
        return body

    def rest_plates(self) -> list[Primitive]:
        """Two thin squares just inside the rim (the body box's top face), one turned 45 degrees: their corners
        trace the regular octagon inscribed in the rim's outer circle, which the object stands on when upturned.

        Why: the rim is a ring of wall boxes (no hollow primitive), each meeting a stand in four or more
        contacts; the plates give the same footprint in a few (see physics.STAND_CONTYPE).
        """
        body = [b for b in self.boxes if b.part == "body"]
        if not body:
            raise InvalidInputError(f"a {self.object_class} has no body to stand on its rim with")
        c, h = np.asarray(body[0].center, dtype=float), np.asarray(body[0].half_sizes, dtype=float)
        half = float(min(h[0], h[1])) / np.sqrt(2.0)
        thickness = 0.002
        pos = (float(c[0]), float(c[1]), float(c[2] + h[2] - thickness / 2))
        turn = (float(np.cos(np.pi / 8)), 0.0, 0.0, float(np.sin(np.pi / 8)))
        return [Primitive("box", (half, half, thickness / 2), pos, "rest", quat=q, rgba=(0.0, 0.0, 0.0, 0.0),
                          collide=False) for q in ((1.0, 0.0, 0.0, 0.0), turn)]


def primitive_volume(p: Primitive) -> float:
    """Volume of one MuJoCo primitive from its size parameters."""
    s = p.size
    if p.type == "box":
        return 8.0 * s[0] * s[1] * s[2]
    if p.type == "cylinder":
        return np.pi * s[0] ** 2 * 2.0 * s[1]
    if p.type == "capsule":
        return np.pi * s[0] ** 2 * 2.0 * s[1] + 4.0 / 3.0 * np.pi * s[0] ** 3
    if p.type == "sphere":
        return 4.0 / 3.0 * np.pi * s[0] ** 3
    raise InvalidInputError(f"unknown primitive type {p.type!r}")


class ObjectGenerator(abc.ABC):
    """A procedural object class: `sample(seed)` draws an instance with realistic intra-class variation."""

    name: str
    # parameter name -> (low, high): the ranges instances are drawn from (metres / kg)
    ranges: dict[str, tuple[float, float]]

    def sample(self, seed: int) -> ObjectInstance:
        """A random instance; the same seed gives the same instance."""
        # crc32, not hash(): str hashes are salted per process and would break reproducibility.
        rng = np.random.default_rng([zlib.crc32(self.name.encode()), int(seed)])
        params = {k: float(rng.uniform(lo, hi)) for k, (lo, hi) in self.ranges.items()}
        return self.build(seed=int(seed), **params)

    def build(self, seed: int = -1, **params: float) -> ObjectInstance:
        """An instance from explicit parameters (validated against `ranges`, 50% slack either way)."""
        missing = set(self.ranges) - set(params)
        if missing:
            raise InvalidInputError(f"{self.name}: missing size parameters {sorted(missing)}")
        unknown = set(params) - set(self.ranges)
        if unknown:
            raise InvalidInputError(f"{self.name}: unknown parameters {sorted(unknown)}; allowed: {sorted(self.ranges)}")
        for k, v in params.items():
            lo, hi = self.ranges[k]
            if not np.isfinite(v) or v <= 0 or v < 0.5 * lo or v > 1.5 * hi:
                raise InvalidInputError(
                    f"{self.name}: parameter {k}={v!r} is outside the valid range [{0.5 * lo:.4g}, {1.5 * hi:.4g}]"
                )
        return self._build(seed, params)

    @abc.abstractmethod
    def _build(self, seed: int, p: dict[str, float]) -> ObjectInstance:
        """Make the instance from validated parameters."""


def _axis_extent(axis: np.ndarray, half_length: float, radius: float, capsule: bool) -> np.ndarray:
    """Half extents along x, y, z of a cylinder (or capsule) with unit `axis`."""
    if capsule:
        return np.abs(axis) * half_length + radius
    return np.abs(axis) * half_length + radius * np.sqrt(np.clip(1.0 - axis**2, 0.0, 1.0))


def primitive_extent(p: Primitive) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned (min, max) corners of a primitive in the object frame."""
    from scipy.spatial.transform import Rotation

    w, x, y, z = p.quat
    R = Rotation.from_quat([x, y, z, w]).as_matrix()
    if p.type == "box":
        half = np.abs(R) @ np.asarray(p.size[:3])
    elif p.type in ("cylinder", "capsule"):
        half = _axis_extent(R[:, 2], p.size[1], p.size[0], p.type == "capsule")
    else:
        half = np.full(3, p.size[0])
    c = np.asarray(p.pos, dtype=float)
    return c - half, c + half


def assemble(
    object_class: str,
    seed: int,
    params: dict[str, float],
    primitives: list[Primitive],
    boxes: list[OrientedBox],
    part_volumes: dict[str, float],
    mass: float,
    landmarks: dict[str, tuple[float, ...]],
    point_landmarks: tuple[str, ...] = ("opening",),
) -> ObjectInstance:
    """Re-centre a shape drawn in any frame on its bounding-box centre and package it as an ObjectInstance."""
    lows, highs = zip(*(primitive_extent(p) for p in primitives if p.collide))
    lo, hi = np.min(lows, axis=0), np.max(highs, axis=0)
    c = 0.5 * (lo + hi)

    def shift(v) -> tuple[float, float, float]:
        return tuple(float(a) for a in np.asarray(v, dtype=float) - c)

    prims = tuple(Primitive(p.type, p.size, shift(p.pos), p.part, p.quat, p.rgba, p.collide) for p in primitives)
    bxs = tuple(OrientedBox(shift(b.center), b.half_sizes, b.part, b.quat) for b in boxes)
    marks = {k: (shift(v) if k in point_landmarks else tuple(map(float, v))) for k, v in landmarks.items()}
    params = dict(params) | {"bbox": tuple(float(v) for v in hi - lo)}
    return ObjectInstance(object_class, params, seed, prims, bxs, dict(part_volumes), float(mass), marks)
