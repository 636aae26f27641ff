"""The benchmark's demonstrations: human grasps from trials no model saw, labelled by the tutor's rules.

The shipped `demos.json` holds grasps held out of the human database the networks were trained on; the
skill's settings were chosen on episodes that drew from them, and they afford their task alone, so no mug
is among their pouring grasps. The benchmark's splits draw instead from human trials *past* the default
database, each split from its own range (`DEMO_TRIALS`): `test` from `demos_test.json` and `dev` from
`demos_dev.json`, both made by `select_demonstrations` from a database of those trials (`taskgrasp generate
--hand human --first-trial F`) with the same rule, so that what is chosen on `dev` meets the same kind of
demonstrations as `test`, and no network was trained, and no setting chosen, on the test ones.

A demonstration of a task is a stable grasp that the tutor's rules, without their label noise, mark for that
task and for no other, except handover: by the rules' design handover shares grasps with every task (a mug
held for pouring leaves enough of it free to hand over), so a grasp for pouring, tool use, dish washing or
playing may also afford handover, and a handover demonstration affords handover alone. Each task's
demonstrations are drawn evenly over the object classes that afford it (`AFFORDING_CLASSES`), a class short
of its share leaving the rest to the others.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from taskgrasp_skill.database.generate import DEFAULT_TRIALS
from taskgrasp_skill.database.schema import row_to_record
from taskgrasp_skill.database.storage import load_table
from taskgrasp_skill.exceptions import InvalidInputError
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.io import atomic_write_text
from taskgrasp_skill.exceptions import check_name
from taskgrasp_skill.model_files import demo_entry
from taskgrasp_skill.tutor import AFFORDING_CLASSES, DEFAULT_RULES, Tutor

PER_TASK = 60  # demonstrations per task: at least 50 (the protocol's floor), a few more for even class shares
SHARED = ("handover",)  # the task whose label a demonstration of another task may carry as well
FIRST_UNSEEN = DEFAULT_TRIALS["human"]  # the first human trial past the default database's
SPAN = 15_000  # human trials per split's range: as many as the training database, enough for every cell
DEMO_TRIALS = {"test": range(FIRST_UNSEEN, FIRST_UNSEEN + SPAN),  # each split's human trials, disjoint
               "dev": range(FIRST_UNSEEN + SPAN, FIRST_UNSEEN + 2 * SPAN)}


def demonstrates(labels: dict[str, bool], task: str) -> bool:
    """Whether a grasp with these (noiseless) labels demonstrates `task`: it and no other but a shared one."""
    others = [t for t, on in labels.items() if on and t != task]
    return bool(labels.get(task)) and all(t in SHARED and task not in SHARED for t in others)


def _even_draw(rows_by_class: dict[str, list[dict]], n: int, rng: np.random.Generator) -> list[dict]:
    """Up to `n` rows drawn evenly over the classes, in a seeded order (a short class leaves its share)."""
    order = {c: [rows[int(k)] for k in rng.permutation(len(rows))] for c, rows in sorted(rows_by_class.items())}
    out: list[dict] = []
    while len(out) < n and any(order.values()):
        for c in order:
            if order[c] and len(out) < n:
                out.append(order[c].pop(0))
    return out


def select_demonstrations(db_dir: str | Path, split: str = "test", per_task: int = PER_TASK,
                          tasks: Sequence[str] = TASKS, seed: int = 0) -> list[dict]:
    """The demonstration entries (as `demos.json` holds them) of a split, drawn from the human database in `db_dir`.

    Raises:
        UnknownNameError: an unknown split.
        InvalidInputError: the database holds a trial outside the split's range (`DEMO_TRIALS`: one a model
            may have seen, or one of the other split), or a task has no demonstration at all.
    """
    check_name("split", split, DEMO_TRIALS)
    span = DEMO_TRIALS[split]
    table = load_table(db_dir, "human", stable_only=True)
    trials = np.asarray(table.column("trial").to_pylist(), dtype=int)
    outside = trials[(trials < span.start) | (trials >= span.stop)]
    if len(outside):
        raise InvalidInputError(f"{db_dir} holds human trial {int(outside[0])}, outside the {split} split's "
                                f"trials {span.start}-{span.stop - 1} (generate with --first-trial {span.start} "
                                f"--trials {len(span)})")
    exact = Tutor({t: DEFAULT_RULES[t] for t in tasks}, noise=None)
    rows = table.to_pylist()
    labels = [exact(row_to_record(r)) for r in rows]
    rng = np.random.default_rng(seed)
    out = []
    for task in tasks:
        by_class: dict[str, list[dict]] = {c: [] for c in AFFORDING_CLASSES[task]}
        for r, lab in zip(rows, labels):
            if demonstrates(lab, task) and r["object_class"] in by_class:
                by_class[r["object_class"]].append(r)
        chosen = _even_draw(by_class, per_task, rng)
        if not chosen:
            raise InvalidInputError(f"{db_dir} holds no demonstration of {task}: generate more human trials")
        out += [demo_entry(r, task) for r in chosen]
    return out


def demonstration_counts(entries: Sequence[dict]) -> dict[str, dict[str, int]]:
    """Demonstrations per task and object class."""
    counts: dict[str, dict[str, int]] = {}
    for e in entries:
        by_class = counts.setdefault(e["task"], {})
        by_class[e["object_class"]] = by_class.get(e["object_class"], 0) + 1
    return counts


def write_demonstrations(path: str | Path, entries: Sequence[dict]) -> None:
    """Write demonstration entries as a demos file (atomically)."""
    atomic_write_text(Path(path), json.dumps(list(entries)))


