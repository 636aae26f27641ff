"""The task tutor: which of the five tasks a stable grasp affords, by one documented rule per task.

The paper's human tutor looked at each grasp in a simulator and ticked the tasks it affords. Our tutor
applies geometric rules to the grasp's semantic contacts, approach direction, fingertips and free volume
(all in the object frame); each rule returns whether the task is afforded and a signed *margin* (how far,
in rule units of about 0.1-0.3, the grasp is from the rule's boundary). Near the boundary, labels flip
with a seeded probability, as a human tutor's would: p_flip = flip_rate * exp(-|margin| / width).

The rules (object frame; `opening` is the bottle's cap top or the mug's rim centre):

- **handover**: a second hand must be able to take the object. Hammer: the part of the handle between its
  free end and the first contact is at least 60% of the handle (the handle is offered). Other classes: the
  free volume `fvol` is at least 0.72 (contacts cover little of it).
- **pouring**: bottle or mug; no contact and no fingertip within the opening's radius + 1 cm of its axis near
  the rim, and no part of the hand (palm origin, fingertips) above the opening within radius + 1.5 cm: the
  opening is neither covered nor blocked from above; and the object is held at its middle or above (the
  contacts' centre above the lower third, `coc` z >= -h/6 for height h), so the wrist can tilt it.
- **tool_use**: hammer; no contact on the head, and the contacts' centre at least 6 cm from the head.
- **dish_washing** (after the paper's Fig. 2: the object is held low and out of the way while the other
  hand scrubs it): bottle or mug; the opening free as for pouring and the contacts' centre in the lower
  third (`coc` z < -h/6), so the upper part is left to the brush.
- **playing**: sedan; the hand comes from above (`npos` z >= 0.5), no wheel is touched (the car must roll),
  and for five-fingered hands the line from thumb tip to index tip runs along the driving direction
  (|cos| >= 0.7 with the car's +x).

Plug in your own: `Tutor(rules={"stacking": my_rule, ...})`, `default_tutor().with_rule("stacking", my_rule)`,
`FunctionTutor(fn, tasks)` for any labelling function, or `LabelFileTutor(path)` for a CSV/Parquet file of
`grasp_id` plus one 0/1 column per task.

The height split makes dish washing and pouring exclusive (held low vs. held at the middle or above), so a
demonstration can show one of them; handover may share a grasp with any task, as in the paper's labels.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path

import numpy as np

from taskgrasp_skill.envs.objects import ObjectInstance, get_generator
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, UnknownNameError
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.hands import get_hand


@dataclass
class GraspView:
    """What a rule sees of one grasp: contacts, hand points and features in the object frame."""

    record: object  # a trials.GraspRecord

    @cached_property
    def obj(self) -> ObjectInstance:
        """The grasped object instance, rebuilt from its stored parameters."""
        params = {k: v for k, v in self.record.object_params.items() if k != "bbox"}
        return get_generator(self.record.object_class).build(seed=self.record.object_seed, **params)

    @property
    def object_class(self) -> str:
        """The object's class."""
        return self.record.object_class

    @cached_property
    def contact_points(self) -> np.ndarray:
        """Contact positions (N, 3)."""
        return np.array([c.pos for c in self.record.contacts]).reshape(-1, 3)

    @cached_property
    def contact_parts(self) -> list[str]:
        """Object part of each contact."""
        return [c.part for c in self.record.contacts]

    @cached_property
    def fingertips(self) -> np.ndarray:
        """Fingertip positions (n_fingers, 3), in the hand's fingertip order (thumb first)."""
        return np.asarray(self.record.fingertips, dtype=float).reshape(-1, 3)

    @property
    def palm(self) -> np.ndarray:
        """Final palm-frame origin."""
        return np.asarray(self.record.object_T_palm)[:3, 3]

    def feature(self, name: str) -> np.ndarray:
        """A Fig. 9 feature of the grasp."""
        return np.atleast_1d(np.asarray(self.record.features[name], dtype=float))

    @property
    def five_fingered(self) -> bool:
        """Whether the grasping hand has five fingers."""
        return get_hand(self.record.hand).five_fingered


Rule = Callable[[GraspView], tuple[bool, float]]
# fvol thresholds: contacts cover a 3 cm neighbourhood each, so a firm power grasp leaves fvol ~0.7 and a
# light fingertip grasp ~0.9 (median 0.8 over planned stable grasps).
HANDOVER_FVOL = 0.72
LOW = 1.0 / 6.0  # held low: the contacts' centre in the object's lower third (coc z < -LOW * height)


def _opening_clearance(g: GraspView) -> float:
    """Signed clearance (m) of the hand from the opening: > 0 when nothing covers or blocks it."""
    o = np.asarray(g.obj.landmarks["opening"])
    r = float(g.obj.landmarks["opening_radius"][0])
    worst = np.inf
    # covering: contacts or fingertips near the opening's axis, at the rim's height
    near = np.vstack([g.contact_points, g.fingertips])
    if len(near):
        radial = np.hypot(near[:, 0] - o[0], near[:, 1] - o[1]) - (r + 0.01)
        close_in_height = near[:, 2] > o[2] - 0.02
        if close_in_height.any():
            worst = min(worst, radial[close_in_height].min())
    # blocking: any hand point above the opening within radius + 1.5 cm
    above = np.vstack([g.fingertips, g.palm[None, :]])
    up = above[:, 2] > o[2] - 0.01
    if up.any():
        worst = min(worst, (np.hypot(above[up, 0] - o[0], above[up, 1] - o[1]) - (r + 0.015)).min())
    return float(worst if np.isfinite(worst) else 0.1)


def handover(g: GraspView) -> tuple[bool, float]:
    """Enough of the object stays free for a second hand (the hammer's handle is offered)."""
    if g.object_class == "hammer":
        handle = [p for p in g.obj.primitives if p.part == "handle"][0]
        length = 2.0 * handle.size[1]
        end = handle.pos[0] - 0.5 * length  # the handle's free end (the head is at +x)
        first = g.contact_points[:, 0].min() if len(g.contact_points) else end + length
        exposed = (first - end) / length
        return exposed >= 0.6, (exposed - 0.6) / 0.2
    fvol = float(g.feature("fvol")[0])
    return fvol >= HANDOVER_FVOL, (fvol - HANDOVER_FVOL) / 0.05


def pouring(g: GraspView) -> tuple[bool, float]:
    """A bottle or mug whose opening is neither covered nor blocked from above."""
    if g.object_class not in ("bottle", "mug"):
        return False, -np.inf  # the class cannot afford the task: no tutor hesitates
    m_open = _opening_clearance(g) / 0.02
    m_high = (float(g.feature("coc")[2]) / g.obj.size[2] + LOW) / 0.25
    margin = min(m_open, m_high)
    return margin >= 0.0, margin


def tool_use(g: GraspView) -> tuple[bool, float]:
    """A hammer held by the handle, away from the head."""
    if g.object_class != "hammer":
        return False, -np.inf  # the class cannot afford the task: no tutor hesitates
    if any(p.startswith("head") for p in g.contact_parts):
        return False, -0.5
    head_start = min(p.pos[0] - p.size[0] for p in g.obj.primitives if p.part.startswith("head"))
    dist = head_start - float(g.feature("coc")[0])
    return dist >= 0.06, (dist - 0.06) / 0.03


def dish_washing(g: GraspView) -> tuple[bool, float]:
    """A bottle or mug held low with its opening free (the upper part left to scrub)."""
    if g.object_class not in ("bottle", "mug"):
        return False, -np.inf  # the class cannot afford the task: no tutor hesitates
    m_open = _opening_clearance(g) / 0.02
    m_low = -(float(g.feature("coc")[2]) / g.obj.size[2] + LOW) / 0.25
    margin = min(m_open, m_low)
    return margin >= 0.0, margin


def playing(g: GraspView) -> tuple[bool, float]:
    """A toy car held from the top, wheels free, thumb and index along the driving direction."""
    if g.object_class != "sedan":
        return False, -np.inf  # the class cannot afford the task: no tutor hesitates
    if "wheel" in g.contact_parts:
        return False, -0.5
    margins = [(float(g.feature("npos")[2]) - 0.5) / 0.3]
    if g.five_fingered:
        d = g.fingertips[1] - g.fingertips[0]  # thumb tip -> index tip
        d[2] = 0.0
        cos = abs(d[0]) / max(np.linalg.norm(d), 1e-9)
        margins.append((cos - 0.7) / 0.2)
    margin = min(margins)
    return margin >= 0.0, margin


# The object classes whose instances can afford each task at all (by the rules above).
AFFORDING_CLASSES = {
    "handover": ("bottle", "mug", "hammer", "sedan"),
    "pouring": ("bottle", "mug"),
    "tool_use": ("hammer",),
    "dish_washing": ("bottle", "mug"),
    "playing": ("sedan",),
}

DEFAULT_RULES: dict[str, Rule] = {
    "handover": handover,
    "pouring": pouring,
    "tool_use": tool_use,
    "dish_washing": dish_washing,
    "playing": playing,
}


@dataclass(frozen=True)
class LabelNoise:
    """Boundary label noise: flip with probability flip_rate * exp(-|margin| / width), seeded per grasp."""

    flip_rate: float = 0.3
    width: float = 0.3
    seed: int = 0

    def flip(self, grasp_id: str, task: str, margin: float) -> bool:
        """Whether this grasp's label for `task` flips."""
        if self.flip_rate <= 0.0:
            return False
        u = np.random.default_rng([self.seed, zlib.crc32(grasp_id.encode()), zlib.crc32(task.encode())]).random()
        return bool(u < self.flip_rate * np.exp(-abs(margin) / self.width))


class Tutor:
    """Labels stable grasps with the tasks they afford, one rule per task, with boundary noise."""

    def __init__(self, rules: Mapping[str, Rule] | None = None, noise: LabelNoise | None = LabelNoise()):
        self.rules = dict(DEFAULT_RULES if rules is None else rules)
        if not self.rules:
            raise InvalidInputError("a tutor needs at least one task rule")
        self.noise = noise

    @property
    def tasks(self) -> tuple[str, ...]:
        """The tasks this tutor labels, in order."""
        return tuple(self.rules)

    def with_rule(self, task: str, rule: Rule) -> "Tutor":
        """A copy of this tutor with one more (or a replaced) task rule."""
        return Tutor({**self.rules, task: rule}, self.noise)

    def margins(self, record) -> dict[str, float]:
        """Each rule's signed margin for the grasp (before noise)."""
        g = GraspView(record)
        return {task: float(rule(g)[1]) for task, rule in self.rules.items()}

    def __call__(self, record) -> dict[str, bool]:
        """The tasks the grasp affords (noise applied)."""
        if record.features is None:
            raise InvalidInputError(f"grasp {record.grasp_id} has no features to label")
        g = GraspView(record)
        out = {}
        for task, rule in self.rules.items():
            ok, margin = rule(g)
            if self.noise is not None and self.noise.flip(record.grasp_id, task, margin):
                ok = not ok
            out[task] = bool(ok)
        return out

    def to_dict(self) -> dict:
        """Description for the database metadata."""
        return {"kind": "rules", "tasks": list(self.tasks),
                "rules": {t: f"{r.__module__}:{r.__qualname__}" for t, r in self.rules.items()},
                "noise": None if self.noise is None else vars(self.noise)}


class FunctionTutor:
    """Any labelling function `fn(record) -> {task: bool}` as a tutor over `tasks`."""

    def __init__(self, fn: Callable[[object], Mapping[str, bool]], tasks: tuple[str, ...]):
        self.fn, self._tasks = fn, tuple(tasks)

    @property
    def tasks(self) -> tuple[str, ...]:
        """The tasks this tutor labels."""
        return self._tasks

    def __call__(self, record) -> dict[str, bool]:
        """Labels from the function, checked against `tasks`."""
        labels = dict(self.fn(record))
        unknown = set(labels) - set(self._tasks)
        if unknown:
            raise UnknownNameError("task", sorted(unknown)[0], self._tasks)
        return {t: bool(labels.get(t, False)) for t in self._tasks}

    def to_dict(self) -> dict:
        """Description for the database metadata."""
        return {"kind": "function", "function": f"{self.fn.__module__}:{getattr(self.fn, '__qualname__', '?')}",
                "tasks": list(self._tasks)}


class LabelFileTutor:
    """Labels read from a file: CSV or Parquet with a `grasp_id` column and one 0/1 column per task."""

    def __init__(self, path: str | Path):
        import pandas as pd

        self.path = Path(path)
        try:
            table = pd.read_parquet(self.path) if self.path.suffix == ".parquet" else pd.read_csv(self.path)
        except Exception as exc:  # pandas raises many kinds for unreadable files
            raise CorruptFileError(f"cannot read label file {self.path.name}: {exc}") from exc
        if "grasp_id" not in table.columns:
            raise CorruptFileError(f"label file {self.path.name} has no grasp_id column")
        self._tasks = tuple(c for c in table.columns if c != "grasp_id")
        if not self._tasks:
            raise CorruptFileError(f"label file {self.path.name} has no task columns")
        values = table[list(self._tasks)]
        if values.isna().any().any() or not values.isin([0, 1, True, False]).all().all():
            raise CorruptFileError(f"label file {self.path.name}: task columns must hold 0/1 values")
        self._labels = {str(g): {t: bool(v) for t, v in zip(self._tasks, row)}
                        for g, row in zip(table["grasp_id"], values.itertuples(index=False))}

    @property
    def tasks(self) -> tuple[str, ...]:
        """The tasks the file labels."""
        return self._tasks

    def __call__(self, record) -> dict[str, bool]:
        """The file's labels for the grasp (all False when the file does not list it)."""
        return dict(self._labels.get(record.grasp_id, {t: False for t in self._tasks}))

    def to_dict(self) -> dict:
        """Description for the database metadata."""
        return {"kind": "label_file", "file": self.path.name, "tasks": list(self._tasks)}


def default_tutor(seed: int = 0, noise: bool = True) -> Tutor:
    """The package's rule tutor for the paper's five tasks, boundary noise on by default."""
    return Tutor(DEFAULT_RULES, LabelNoise(seed=seed) if noise else None)


assert tuple(DEFAULT_RULES) == TASKS
