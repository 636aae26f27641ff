"""Grasp hypotheses in the spirit of BADGr (box approximation, decomposition and grasping).

From each box of an object's decomposition, the hand approaches each face along its inward normal,
palm centred on the face, rolled so its fingers run along one of the face's edges; further
approaches come from directions spread uniformly on the sphere, aimed at the object's centre, at
random rolls. Every hypothesis is tried with each of the hand's preshapes. All poses are in the
object frame (the object at rest at the origin of the grasp world).

`face_points` adds aim points along a face, off its centre: for a fraction f, the points f of the way from
the centre to the face's two ends along the object's height axis (faces at least 6 cm long that way). The
database's hypotheses are the face centres (f = 0); a mug lying on its side needs the points towards its
base to be grasped low (`TaskGraspSkill(face_points=...)`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from taskgrasp_skill.envs.objects.base import ObjectInstance
from taskgrasp_skill.envs.transforms import look_frame
from taskgrasp_skill.exceptions import InvalidInputError
from taskgrasp_skill.hands import HandSpec

HAND_REACH = 0.25  # metres: the start pose keeps the whole open hand clear of the object
FACE_POINT_MIN_HALF = 0.03  # faces shorter than twice this along the height axis keep their centre only


@dataclass(frozen=True)
class GraspHypothesis:
    """An approach line (direction + aim point), a roll of the palm about it, a preshape, a side offset."""

    approach: tuple[float, float, float]  # unit vector the palm moves along (= palm +z), object frame
    target: tuple[float, float, float]  # the point the palm centre aims at, object frame
    x_axis: tuple[float, float, float]  # palm +x (fingers) before `offset`, perpendicular to approach
    preshape: str
    offset: float = 0.0  # shift of the aim point along -x of the palm (see HandSpec.wrap_offset)
    source: str = "face"  # "face" (box face) or "sphere"
    weight: float = 1.0  # sampling weight (the planner's weights sum to one)

    def start_pose(self, start_distance: float) -> np.ndarray:
        """object_T_palm at the start of the approach, `start_distance` back along the approach line."""
        R = look_frame(np.asarray(self.approach), np.asarray(self.x_axis))
        T = np.eye(4)
        T[:3, :3] = R
        aim = np.asarray(self.target) - self.offset * R[:, 0]
        T[:3, 3] = aim - start_distance * R[:, 2]
        return T

    def to_dict(self) -> dict:
        """Plain-data form stored with each grasp."""
        return {"approach": [float(v) for v in self.approach], "target": [float(v) for v in self.target],
                "x_axis": [float(v) for v in self.x_axis], "preshape": self.preshape, "offset": float(self.offset),
                "source": self.source}


def fibonacci_sphere(n: int) -> np.ndarray:
    """n nearly uniform unit vectors (the Fibonacci lattice)."""
    i = np.arange(n) + 0.5
    z = 1.0 - 2.0 * i / n
    phi = np.pi * (1.0 + 5**0.5) * i
    r = np.sqrt(1.0 - z**2)
    return np.column_stack([r * np.cos(phi), r * np.sin(phi), z])


def start_distance(obj: ObjectInstance) -> float:
    """How far back along the approach line the open hand starts."""
    return float(0.5 * np.linalg.norm(obj.size) + HAND_REACH)


def check_face_points(face_points) -> tuple[float, ...]:
    """`face_points` checked: fractions in [0, 1) of the way from a face's centre to its ends."""
    try:
        out = tuple(float(f) for f in face_points)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"face_points must be a sequence of fractions in [0, 1); got {face_points!r}") from exc
    if not out or not all(np.isfinite(f) and 0.0 <= f < 1.0 for f in out):
        raise InvalidInputError(f"face_points must be a non-empty sequence of fractions in [0, 1); got {face_points!r}")
    return tuple(sorted(set(out)))


def _face_aims(box, axis: int, centre: np.ndarray, fractions: tuple[float, ...]) -> list[np.ndarray]:
    """The aim points on one face: its centre, and +-f of its half-length along the object's height axis."""
    R = box.rotation()
    up = int(np.argmax(np.abs(R[2, :])))  # the box axis closest to the object's z
    if up == axis or box.half_sizes[up] < FACE_POINT_MIN_HALF:
        return [centre]
    out = []
    for f in fractions:
        out += [centre] if f == 0.0 else [centre + s * f * box.half_sizes[up] * R[:, up] for s in (1.0, -1.0)]
    return out


def plan_grasps(
    hand: HandSpec, obj: ObjectInstance, n_sphere: int = 64, seed: int = 0, offsets: bool = True,
    face_points: tuple[float, ...] = (0.0,),
) -> list[GraspHypothesis]:
    """Every grasp hypothesis for `hand` on `obj`: box faces x edge-aligned rolls, and sphere directions.

    Weights: half the probability mass goes to face hypotheses in proportion to their box's volume (a
    hand grasps the body of a car far more often than a wheel), each face a sixth of its box's, shared by
    its aim points; half to the sphere hypotheses evenly.
    """
    fractions = check_face_points(face_points)
    rng = np.random.default_rng(seed)
    shifts = sorted({0.0, hand.wrap_offset}) if offsets else [0.0]
    out: list[GraspHypothesis] = []
    total = sum(b.volume for b in obj.boxes)
    per_aim = 2 * 2 * len(hand.preshapes) * len(shifts)
    per_dir = len(hand.preshapes) * len(shifts)
    for box in obj.boxes:
        R = box.rotation()
        for axis in range(3):
            for sign in (1.0, -1.0):
                normal = sign * R[:, axis]
                face_centre = np.asarray(box.center) + sign * box.half_sizes[axis] * R[:, axis]
                aims = _face_aims(box, axis, face_centre, fractions)
                w_face = 0.5 * box.volume / total / (6 * per_aim * len(aims))  # as before for the centre alone
                for aim in aims:
                    for edge in (a for a in range(3) if a != axis):
                        for edge_sign in (1.0, -1.0):
                            for pre in hand.preshapes:
                                for shift in shifts:
                                    out.append(GraspHypothesis(tuple(-normal), tuple(aim),
                                                               tuple(edge_sign * R[:, edge]), pre.name, shift,
                                                               "face", w_face))
    for d in fibonacci_sphere(n_sphere):
        angle = rng.uniform(0.0, 2.0 * np.pi)
        frame = look_frame(-d, np.array([0.0, 0.0, 1.0]) if abs(d[2]) < 0.9 else np.array([1.0, 0.0, 0.0]))
        x = np.cos(angle) * frame[:, 0] + np.sin(angle) * frame[:, 1]
        for pre in hand.preshapes:
            for shift in shifts:
                out.append(GraspHypothesis(tuple(-d), (0.0, 0.0, 0.0), tuple(x), pre.name, shift, "sphere",
                                           0.5 / (n_sphere * per_dir)))
    return out
