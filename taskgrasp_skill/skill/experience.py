"""What the robot learns from: one grasp it executed (`Experience`), and the network update it makes (`learn`).

A robot network's target T_t reads "the grasp affords task t"; learnt from the robot's own execution it
reads "executed with this arm, the grasp held and afforded t". An experience's row enters every task
network whose verdict it carries: the features the skill perceived before acting (its simulated close,
so the update improves the choice it will make next time), T_t = held and afforded, and its weight. The
networks' structure and discretisers stay; their Dirichlet counts grow (`TaskNetwork.partial_fit`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

from taskgrasp_skill.exceptions import InvalidInputError
from taskgrasp_skill.model_files import HandModels
from taskgrasp_skill.validation import check_positive


@dataclass(frozen=True)
class Experience:
    """One grasp the robot executed.

    Attributes:
        features: the grasp's features as the skill perceived them before acting (name -> value; every feature
            of the robot networks, the extra ones too, as `GraspChoice.features` holds them).
        held: whether the object rose with the hand and stayed in it.
        labels: task -> whether the grasp as executed afforded it (a tutor's or a user's verdict); a task left
            out is unknown, and its network learns nothing from this grasp.
    """

    features: Mapping[str, object]
    held: bool
    labels: Mapping[str, bool] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.features, Mapping) or not self.features:
            raise InvalidInputError("an experience needs the grasp's features (a non-empty mapping)")
        if not isinstance(self.labels, Mapping):
            raise InvalidInputError(f"labels must map tasks to booleans; got {type(self.labels).__name__}")

    def target(self, task: str) -> int | None:
        """T for `task`: 1 if the grasp held and afforded it, 0 if not, None if its verdict is unknown."""
        if task not in self.labels:
            return None
        return int(bool(self.held) and bool(self.labels[task]))


def learn(models: HandModels, experience: Experience, weight: float = 1.0) -> tuple[str, ...]:
    """Add one executed grasp to the counts of every task network its labels speak for; the tasks updated.

    Raises:
        InvalidInputError: not an `Experience`, a weight that is not a positive number, a network without
            counts, or features lacking one of a network's variables.
    """
    if not isinstance(experience, Experience):
        raise InvalidInputError(f"learn takes an Experience; got {type(experience).__name__}")
    weight = check_positive(weight, "weight")
    updated = []
    for task, net in models.networks.items():
        t = experience.target(task)
        if t is None:
            continue
        missing = [n for n in net.variables_ if n != net.target and n not in experience.features]
        if missing:
            raise InvalidInputError(f"the experience lacks the features {missing} of the {task} network")
        row = {n: [experience.features[n]] for n in net.variables_ if n != net.target}
        net.partial_fit(row | {net.target: [t]}, sample_weight=[weight])
        updated.append(task)
    return tuple(updated)
