"""The trained models on disk: each hand's task networks and the held-out human demonstrations.

The runtime (the skill, the gym environments) loads what `taskgrasp train` wrote through this module
alone, so it never imports the trainer. A models folder holds

    manifest.json                 what each hand was trained from and with
    <hand>/select/<task>/         the task's network over its HITON-selected features (the experiments)
    <hand>/full/<task>/           the task's network over every feature (the skill)
    demos.json                    held-out human grasps per task, for the imitation world
    demos_test.json               human grasps of trials past the training database (the benchmark's test split)
    <hand>/klr/<task>.npz         a robot hand's KLR baseline per task (the benchmark's klr policy)
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from taskgrasp_skill.bn import TaskNetwork
from taskgrasp_skill.envs.demonstrator import DemoGrasp
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError
from taskgrasp_skill.features import TASKS

MANIFEST = "manifest.json"
DEMOS = "demos.json"
TEST_DEMOS = "demos_test.json"  # the benchmark's test demonstrations: human trials past the training database
DEV_DEMOS = "demos_dev.json"  # the benchmark's dev demonstrations, drawn as the test ones from other trials


@dataclass
class HandModels:
    """The task networks of one hand, by task, with the features each selected."""

    hand: str
    networks: dict[str, TaskNetwork] = field(default_factory=dict)

    @property
    def tasks(self) -> tuple[str, ...]:
        """The tasks modelled."""
        return tuple(self.networks)

    def save(self, folder: str | Path) -> None:
        """Each network into folder/<task>/."""
        for task, net in self.networks.items():
            net.save(Path(folder) / task)

    @classmethod
    def load(cls, folder: str | Path, hand: str, tasks: Sequence[str] = TASKS) -> "HandModels":
        """The networks saved by `save` (CorruptFileError if one is missing or broken)."""
        folder = Path(folder)
        nets = {}
        for task in tasks:
            if not (folder / task).is_dir():
                raise CorruptFileError(f"no {hand} network for task {task!r} in the models folder {folder}")
            nets[task] = TaskNetwork.load(folder / task)
        return cls(hand, nets)

def check_models_dir(models_dir: str | Path) -> Path:
    """`models_dir` as a Path, if it is an existing folder; a typed error naming it otherwise.

    Raises:
        InvalidInputError: the folder does not exist.
    """
    folder = Path(models_dir)
    if not folder.is_dir():
        raise InvalidInputError(f"the models folder {folder} does not exist (`taskgrasp train --out` makes one)")
    return folder


def demo_entry(row: dict, task: str) -> dict:
    """A human database row as a demonstration of `task`, as a demos file holds it."""
    return {"task": task, "grasp_id": row["grasp_id"], "object_class": row["object_class"],
            "object_seed": int(row["object_seed"]), "object_params": json.loads(row["object_params"]),
            "object_T_palm_trigger": list(row["object_T_palm_trigger"]),
            "preshape": json.loads(row["hypothesis"])["preshape"]}


def load_demos(models_dir: str | Path, name: str = DEMOS) -> list:
    """The human demonstrations saved beside the models (`name`: which file), as `DemoGrasp`s."""
    path = check_models_dir(models_dir) / name
    return read_demos(path)


def read_demos(path: str | Path) -> list:
    """The human demonstrations in a demos file, as `DemoGrasp`s."""
    path = Path(path)
    try:
        entries = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CorruptFileError(f"cannot read demonstrations {path.name}: {exc}") from exc
    try:
        return [DemoGrasp(e["task"], e["object_class"], e["object_seed"], e["object_params"],
                          np.asarray(e["object_T_palm_trigger"], float).reshape(4, 4), e["preshape"],
                          e["grasp_id"]) for e in entries]
    except (KeyError, TypeError, ValueError) as exc:
        raise CorruptFileError(f"demonstrations {path.name} are malformed: {exc}") from exc


def default_models_dir() -> Path:
    """The trained models that ship with the package."""
    return Path(__file__).parent / "models"
