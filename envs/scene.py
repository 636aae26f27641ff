"""The robot's table in the imitation world: which objects stand where, on what, and which way up.

`SceneConfig` holds the layout (the candidate classes, their slots and how far a seed may move them, what they
stand on and how high, which classes are presented upside down or on their side) and checks it once, when it
is made. Two kinds of stands: "risers", a pedestal of its own under each object (the staged table, with the mug
upside down: `SceneConfig.staged()`), and "platform", one raised surface under them all on which each stands
as in a kitchen (`SceneConfig.natural()`). `riser_supports` gives the pedestals under an object. The table,
the arm's home and the presentation turns are module constants.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from collections.abc import Sequence
from dataclasses import asdict, dataclass

import mujoco
import numpy as np

from taskgrasp_skill.envs.objects import OBJECT_CLASSES, ObjectInstance
from taskgrasp_skill.envs.physics import STAND_CONAFFINITY, STAND_CONTYPE
from taskgrasp_skill.exceptions import InvalidInputError, check_name

TABLE_SIZE = (0.8, 1.2, 0.05)  # the robot's table (full x, y extent and thickness, m): room for three slots
TABLE_TOP = 0.8  # the table top's height, robosuite's own table's
SLOTS = ((-0.10, -0.27), (-0.10, 0.0), (-0.10, 0.27))  # (x forward, y to the left) from the centre: in easy reach
RISER_HEIGHT = 0.12  # stands lift the candidates so a hand closes round them from the side, as on free objects
HOME_QPOS = (0.0, -0.3, 0.0, -2.52, 0.0, 2.34, 0.785)  # Panda home, hand raised ~20 cm: clear of the objects
RISER_SCALE = 0.6  # a support's footprint relative to the part it carries
UPSIDE_DOWN = ("mug",)  # on its rim, as on a drying rack: grasps from above then leave the opening free
INVERTIBLE = ("mug",)  # the classes with a rim to stand on
R_UPSIDE_DOWN = np.diag([1.0, -1.0, -1.0])  # half a turn about the object's x: the handle stays at +x
Q_UPSIDE_DOWN = np.array([0.0, 1.0, 0.0, 0.0])
ON_SIDE_CLASSES = ("mug", "bottle")  # round bodies, which can lie on two rails along their axis as in a dish rack
# a quarter turn about the object's x: the handle stays at +x (level), the opening faces the world's -y
R_ON_SIDE = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
Q_ON_SIDE = np.array([np.cos(np.pi / 4), np.sin(np.pi / 4), 0.0, 0.0])
RAIL_SPREAD = 0.6  # the rails run at +-0.6 of the body's radius from its axis, so it cannot roll off
STANDS = ("risers", "platform")  # a pedestal per object, or one common surface under them all
PLATFORM_MARGIN = 0.14  # the platform reaches this far beyond every slot: room for the largest object's footprint
NATURAL_JITTER = 0.03  # a natural table's objects stand anywhere within 3 cm of their slots
PLATFORM = "platform"  # the geom name of the common surface

Slot = tuple[float, float]
Block = tuple[np.ndarray, np.ndarray, float]  # a riser block: centre xy, half-sizes xy, top z


def _body_box(inst: ObjectInstance):
    """The instance's body box (mugs and bottles have one)."""
    return [b for b in inst.boxes if b.part == "body"][0]


def _rails(inst: ObjectInstance) -> list[Block]:
    """The two rails under a round body lying on its side (resting frame R_ON_SIDE)."""
    body = _body_box(inst)
    axis = R_ON_SIDE @ np.asarray(body.center)
    r = float(min(body.half_sizes[0], body.half_sizes[1]))
    a = RAIL_SPREAD * r
    # each rail's top meets the body's round wall (radius r about its axis) a below the axis' height
    top = float(axis[2] - np.sqrt(r * r - a * a))
    length = 0.9 * float(body.half_sizes[2])
    return [(np.array([axis[0] + s * a, axis[1]]), np.array([0.004, length]), top) for s in (1.0, -1.0)]


def _rim_stand(inst: ObjectInstance, bottom: float) -> list[Block]:
    """The block an upside-down object stands on with its rim (resting frame R_UPSIDE_DOWN)."""
    body = _body_box(inst)
    centre = (R_UPSIDE_DOWN @ np.asarray(body.center))[:2]
    # 0.97: the rim's ring (the wall's outer face at the body's half-size) overhangs the block by a hair
    return [(centre, 0.97 * np.asarray(body.half_sizes[:2], dtype=float), bottom)]


def riser_supports(inst: ObjectInstance, upside_down: bool = False, on_side: bool = False) -> list[Block]:
    """The riser blocks under an object, in its resting frame, relative to its centre (h/2 above the riser).

    Bottles and mugs stand on a block under the body, the sedan on one under its body (the wheels hang
    free), the hammer on two: under the head and under the last 3 cm of the handle. An upside-down mug
    stands on its rim, on a block about as wide as the body (a narrower one would slip inside); on its
    side, a mug or bottle lies on two thin rails under its body, along its axis.

    Args:
        inst: the object.
        upside_down: whether it stands on its rim (resting frame R_UPSIDE_DOWN).
        on_side: whether it lies on its side (resting frame R_ON_SIDE).

    Returns:
        (centre xy, half-sizes xy, top z) per block.

    Raises:
        InvalidInputError: both presentations at once, or one the object's class cannot take.
    """
    bottom = -0.5 * inst.size[2]
    if upside_down and on_side:
        raise InvalidInputError(f"a {inst.object_class} cannot stand upside down and lie on its side at once")
    if on_side:
        check_on_side((inst.object_class,))
        return _rails(inst)
    if upside_down:
        check_upside_down((inst.object_class,))
        return _rim_stand(inst, bottom)
    out = []
    for b in inst.boxes:
        c, h = np.asarray(b.center), np.asarray(b.half_sizes)
        if b.part == "body" or b.part.startswith("head"):
            out.append((c[:2].copy(), RISER_SCALE * h[:2], c[2] - h[2]))
        elif b.part == "handle" and inst.object_class == "hammer":
            end = c[0] - h[0]  # the handle's free end (the head is at +x)
            out.append((np.array([end + 0.015, c[1]]), np.array([0.012, RISER_SCALE * h[1]]), c[2] - h[2]))
    return [(xy, half, top) for xy, half, top in out if top - bottom < 0.03]  # only parts near the bottom


def check_slots(slots: Sequence[Slot], n_objects: int) -> tuple[Slot, ...]:
    """The candidates' (x, y) places on the table, one per object, checked: on the table and 15 cm apart.

    Args:
        slots: (x, y) pairs from the table's centre; the first `n_objects` are used.
        n_objects: how many candidates the table holds.

    Returns:
        The first `n_objects` slots, as float pairs.

    Raises:
        InvalidInputError: not pairs, too few, off the table or closer than 15 cm.
    """
    try:
        xy = np.asarray(slots, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"slots must be (x, y) pairs; got {slots!r}") from exc
    if xy.ndim != 2 or xy.shape[1] != 2:
        raise InvalidInputError(f"slots must be (x, y) pairs; got shape {xy.shape}")
    if not 1 <= n_objects <= len(xy):
        raise InvalidInputError(f"between 1 and {len(xy)} candidate objects (one per slot); got {n_objects}")
    xy = xy[:n_objects]
    half = 0.5 * np.asarray(TABLE_SIZE[:2]) - 0.08
    if not np.all(np.isfinite(xy)) or np.any(np.abs(xy) > half):
        raise InvalidInputError(f"slots must lie on the table, |x| <= {half[0]:.2f} and |y| <= {half[1]:.2f} m; "
                                f"got {xy.tolist()}")
    gaps = [np.linalg.norm(a - b) for i, a in enumerate(xy) for b in xy[i + 1:]]
    if gaps and min(gaps) < 0.15:
        raise InvalidInputError(f"slots must be at least 0.15 m apart; got {xy.tolist()}")
    return tuple((float(x), float(y)) for x, y in xy)


def check_riser_height(height: float, stands: str = "risers") -> float:
    """The stands' height, checked: 2-40 cm for pedestals (a hand needs room below), 0-40 cm for a platform (0:
    the objects stand on the table top); the Panda reaches nothing higher.

    Args:
        height: metres.
        stands: "risers" or "platform".

    Returns:
        The height as a float.

    Raises:
        InvalidInputError: not a number, or outside its range.
    """
    try:
        h = float(height)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"riser_height must be a number of metres; got {height!r}") from exc
    low = 0.0 if stands == PLATFORM else 0.02
    if not (np.isfinite(h) and low <= h <= 0.4):
        raise InvalidInputError(f"riser_height must be between {low} and 0.4 m with {stands}; got {height!r}")
    return h


def check_jitter(jitter: float) -> float:
    """How far (m, each of x and y) a seed may move an object from its slot, checked: 0-5 cm (slots are 15 cm apart).

    Raises:
        InvalidInputError: not a number, or outside 0-0.05 m.
    """
    try:
        j = float(jitter)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"jitter must be a number of metres; got {jitter!r}") from exc
    if not (np.isfinite(j) and 0.0 <= j <= 0.05):
        raise InvalidInputError(f"jitter must be between 0 and 0.05 m; got {jitter!r}")
    return j


def _check_classes(classes: Sequence[str], allowed: Sequence[str], how: str) -> tuple[str, ...]:
    """Known object classes, each one of `allowed` (else: 'a <class> cannot <how>')."""
    out = (classes,) if isinstance(classes, str) else tuple(classes)
    for c in out:
        check_name("object class", c, OBJECT_CLASSES)
        if c not in allowed:
            raise InvalidInputError(f"a {c} cannot {how} (only {', '.join(allowed)})")
    return out


def check_upside_down(classes: Sequence[str]) -> tuple[str, ...]:
    """The object classes to present upside down, checked: known classes that can stand so.

    Raises:
        UnknownNameError: an unknown class.
        InvalidInputError: a class without a rim to stand on.
    """
    return _check_classes(classes, INVERTIBLE, "stand upside down")


def check_on_side(classes: Sequence[str]) -> tuple[str, ...]:
    """The object classes to lay on their side, checked: known classes with a round body to lie on.

    Raises:
        UnknownNameError: an unknown class.
        InvalidInputError: a class without a round body.
    """
    return _check_classes(classes, ON_SIDE_CLASSES, "lie on its side on rails")


def check_presentation(upside_down: Sequence[str], on_side: Sequence[str]) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """`upside_down` and `on_side` checked, and no class in both.

    Returns:
        (upside_down, on_side) as tuples.

    Raises:
        UnknownNameError: an unknown class.
        InvalidInputError: a class that cannot be presented so, or one in both.
    """
    down, side = check_upside_down(upside_down), check_on_side(on_side)
    both = sorted(set(down) & set(side))
    if both:
        raise InvalidInputError(f"a {both[0]} cannot stand upside down and lie on its side at once "
                                f"(upside_down={down}, on_side={side}): leave it out of upside_down, whose "
                                f"default is {UPSIDE_DOWN}")
    return down, side


@dataclass(frozen=True)
class SceneConfig:
    """The layout of the robot's table, checked once when made.

    Attributes:
        objects: the candidate classes, one per slot, in slot order.
        slots: (x, y) of each candidate from the table's centre (x forward, y to the robot's left); the
            first len(objects) are kept.
        riser_height: the height of the stands the candidates rest on (m).
        upside_down: the classes that stand on their rim.
        on_side: the classes that lie on their side on two rails.
        stands: "risers" (a pedestal per object, shaped to it) or "platform" (one surface under them all).
        jitter: how far (m) the episode's seed moves each object from its slot, in x and y (uniformly).

    Raises:
        UnknownNameError: an unknown object class.
        InvalidInputError: slots off the table, too close or too few; a stand height outside 2-40 cm; a class
            that cannot be presented as asked, or one both upside down and on its side.

    Example:
        >>> SceneConfig().upside_down  # the default staged table: a hammer, a sedan, a mug upside down
        ('mug',)
        >>> SceneConfig(upside_down=()).rest_rotation("mug") is None  # the mug upright
        True
        >>> SceneConfig(objects=("mug", "hammer"), slots=((0.05, -0.2), (-0.15, 0.2)), riser_height=0.08).slots
        ((0.05, -0.2), (-0.15, 0.2))
        >>> SceneConfig.natural().upside_down, SceneConfig.natural().stands  # every object as in a kitchen
        ((), 'platform')
    """

    objects: tuple[str, ...] = ("hammer", "sedan", "mug")
    slots: tuple[Slot, ...] = SLOTS
    riser_height: float = RISER_HEIGHT
    upside_down: tuple[str, ...] = UPSIDE_DOWN
    on_side: tuple[str, ...] = ()
    stands: str = "risers"
    jitter: float = 0.0

    def __post_init__(self) -> None:
        objects = (self.objects,) if isinstance(self.objects, str) else tuple(self.objects)
        for c in objects:
            check_name("object class", c, OBJECT_CLASSES)
        check_name("kind of stands", self.stands, STANDS)
        slots, height = check_slots(self.slots, len(objects)), check_riser_height(self.riser_height, self.stands)
        down, side = check_presentation(self.upside_down, self.on_side)
        if self.stands == PLATFORM and (down or side):
            raise InvalidInputError(f"on a platform every object stands as it would on a kitchen table; "
                                    f"upside_down={down} and on_side={side} need stands='risers'")
        for name, value in (("objects", objects), ("slots", slots), ("riser_height", height), ("upside_down", down),
                            ("on_side", side), ("jitter", check_jitter(self.jitter))):
            object.__setattr__(self, name, value)  # frozen: the checked, normalised values replace the given

    @classmethod
    def staged(cls, **changes: object) -> "SceneConfig":
        """The staged table (the default): a pedestal under each object, the mug upside down on its rim."""
        return cls(**changes)

    @classmethod
    def natural(cls, **changes: object) -> "SceneConfig":
        """A kitchen table: every object stands on one raised surface as it would at home (the mug upright, the
        hammer and the car on their base), within `NATURAL_JITTER` of its slot."""
        return cls(**({"upside_down": (), "stands": PLATFORM, "jitter": NATURAL_JITTER} | changes))

    def offsets(self, rng: np.random.Generator) -> np.ndarray:
        """Each object's seeded (dx, dy) from its slot (no draw at all without jitter: staged tables stay as seeded)."""
        if self.jitter == 0.0:
            return np.zeros((len(self.objects), 2))
        return rng.uniform(-self.jitter, self.jitter, size=(len(self.objects), 2))

    def stands_under(self, geom: str, index: int) -> bool:
        """Whether a geom of the world (by name) is something candidate `index` may rest on or meet below it."""
        return geom in ("table_collision", PLATFORM) or geom.startswith(f"riser{index}_")

    def to_dict(self) -> dict:
        """Plain-data form (for a run's metadata)."""
        return asdict(self)

    def rest_rotation(self, object_class: str) -> np.ndarray | None:
        """How a class rests on its stand (world-aligned from object, yaw aside; a copy): None for upright."""
        if object_class in self.upside_down:
            return R_UPSIDE_DOWN.copy()
        if object_class in self.on_side:
            return R_ON_SIDE.copy()
        return None

    def rest_qpos(self, index: int, inst: ObjectInstance, yaw: float,
                  offset: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
        """The free joint's qpos (position, wxyz) of candidate `index` at rest on its stand, turned by `yaw` and
        moved by `offset` from its slot."""
        x, y = np.asarray(self.slots[index]) + np.asarray(offset, dtype=float)
        quat = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
        turn = self.rest_rotation(inst.object_class)
        if turn is not None:  # turned first, then yawed about the world's vertical
            q_turn = np.zeros(4)
            mujoco.mju_mat2Quat(q_turn, np.ascontiguousarray(turn).ravel())
            mujoco.mju_mulQuat(quat, quat.copy(), q_turn)
        pos = (x, y, TABLE_TOP + self.riser_height + 0.5 * inst.size[2] + 0.001)
        return np.r_[pos, quat]

    def add_risers(self, world: ET.Element, instances: Sequence[ObjectInstance], yaws: Sequence[float],
                   offsets: np.ndarray | None = None) -> None:
        """Add the stands to an MJCF worldbody: each candidate's riser blocks (geoms `riser<i>_<k>`) at its place
        and yaw, or the one platform under every slot (geom `platform`; none at height 0)."""
        if self.stands == PLATFORM:
            self._add_platform(world)
            return
        places = np.asarray(self.slots) + (np.zeros((len(self.slots), 2)) if offsets is None else offsets)
        for i, (inst, (x, y), yaw) in enumerate(zip(instances, places, yaws)):
            c, sn = np.cos(yaw), np.sin(yaw)
            on_rim = inst.object_class in self.upside_down
            masks = ({"contype": str(STAND_CONTYPE), "conaffinity": str(STAND_CONAFFINITY)} if on_rim else {})
            for k, (xy, half, top) in enumerate(riser_supports(inst, on_rim, inst.object_class in self.on_side)):
                height = self.riser_height + top + 0.5 * inst.size[2]
                cx, cy = x + c * xy[0] - sn * xy[1], y + sn * xy[0] + c * xy[1]
                ET.SubElement(world, "geom", name=f"riser{i}_{k}", type="box",
                              pos=f"{cx} {cy} {TABLE_TOP + 0.5 * height}",
                              quat=f"{np.cos(yaw / 2)} 0 0 {np.sin(yaw / 2)}",
                              size=f"{half[0]} {half[1]} {0.5 * height}", rgba="0.55 0.57 0.6 1",
                              friction="1 0.005 0.0001", **masks)

    def _add_platform(self, world: ET.Element) -> None:
        """The common raised surface: a box reaching `PLATFORM_MARGIN` (and the jitter) beyond every slot."""
        if self.riser_height == 0.0:
            return
        xy = np.asarray(self.slots)
        low, high = xy.min(axis=0) - PLATFORM_MARGIN - self.jitter, xy.max(axis=0) + PLATFORM_MARGIN + self.jitter
        centre, half = 0.5 * (low + high), 0.5 * (high - low)
        ET.SubElement(world, "geom", name=PLATFORM, type="box",
                      pos=f"{centre[0]} {centre[1]} {TABLE_TOP + 0.5 * self.riser_height}",
                      size=f"{half[0]} {half[1]} {0.5 * self.riser_height}", rgba="0.55 0.57 0.6 1",
                      friction="1 0.005 0.0001")


SCENES = {"staged": SceneConfig.staged, "natural": SceneConfig.natural}  # the tables by the name runs record


def scene_named(name: str) -> SceneConfig:
    """A table by name: "staged" (pedestals, the mug upside down) or "natural" (a kitchen table)."""
    check_name("scene", name, SCENES)
    return SCENES[name]()
