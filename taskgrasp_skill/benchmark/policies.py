"""The benchmark's grasp policies: the skill's own (`skill.POLICIES`) and two that only a benchmark has.

- `klr`: the paper's discriminative baseline in BN^R's place: each checked grasp the simulated close held is
  scored by the robot hand's KLR (`taskgrasp train`, `<hand>/klr/<task>.npz`) for the tasks the skill
  serves, weighted as BN^R's affordance is, and the best reachable one is executed (the check's choice when
  none held).
- `oracle`: every reachable hypothesis the check found is executed with the robot in the world's twin (a
  rehearsal, undone) and judged by the tutor's rules for the *true* task, in the check's ranking order,
  until one is held and affords it: the ceiling a perfect grasp choice reaches among the checked hypotheses
  on the object chosen. It reads the demonstrated task from the world, which no real policy can.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from taskgrasp_skill.baselines.task_klr import TaskKLR
from taskgrasp_skill.exceptions import InvalidInputError, UnknownNameError
from taskgrasp_skill.loop.judge import judge_observed
from taskgrasp_skill.parallel import fork_map
from taskgrasp_skill.skill import POLICIES, GraspPolicy, PolicyInput, PolicySkill, resolve_policy
from taskgrasp_skill.skill.rehearsal import supports_rehearsal
from taskgrasp_skill.trials import volume_samples


class KLRPolicy:
    """The `klr` policy over the KLR classifiers saved in a models folder (loaded per hand on first use)."""

    def __init__(self, models_dir: str | Path):
        self.models_dir = Path(models_dir)
        self._klr: dict[tuple[str, str], TaskKLR] = {}

    def classifier(self, hand: str, task: str) -> TaskKLR:
        """The hand's KLR of `task` (CorruptFileError if it was not trained)."""
        if (hand, task) not in self._klr:
            self._klr[hand, task] = TaskKLR.load(self.models_dir / hand / "klr" / f"{task}.npz")
        return self._klr[hand, task]

    def __call__(self, skill: PolicySkill, given: PolicyInput):
        weights = skill.rehearser.scorer.task_weights(given.target)
        hand = skill.rehearser.hand.name
        held = [g for g in given.grasps if g.feasible and g.stable and g.features is not None]
        if not held:
            return given.grasps, given.check_choice

        def score(g) -> float:
            return sum(w * self.classifier(hand, t).affords(g.features) for t, w in weights.items())

        return given.grasps, max(held, key=score)  # max keeps the first of equal scores: the ranking decides


def oracle(skill: PolicySkill, given: PolicyInput):
    """Every reachable checked hypothesis tried with the robot and judged for the true task; the first that
    affords it is executed (the check's choice when none does)."""
    world = given.world
    if not supports_rehearsal(world) or getattr(world, "demo", None) is None:
        raise InvalidInputError("the oracle policy needs a world that can undo motions and knows the demonstrated "
                                "task (the imitation environment)")
    rehearser, task = skill.rehearser, world.demo.task
    candidate = given.object.candidate
    weights, samples = rehearser.scorer.task_weights(given.target), volume_samples(candidate.instance)
    reachable = [g for g in given.grasps if g.feasible]
    block = max(skill.config.plan_workers, skill.config.rehearsal_block)
    tried = {}
    for start in range(0, len(reachable), block):
        part = reachable[start: start + block]  # each rehearsal starts from the episode's state and undoes itself
        for g, r in zip(part, fork_map(lambda g: rehearser.rehearse(world, candidate, g, weights, samples), part,
                                       skill.config.plan_workers)):
            tried[id(g)] = dataclasses.replace(g, rehearsed=r)
            if r.held and judge_observed(rehearser.hand, candidate, g, r.grasp, task)[0]:
                ranked = [tried.get(id(x), x) for x in given.grasps]
                return ranked, tried[id(g)]
    return [tried.get(id(x), x) for x in given.grasps], given.check_choice


BENCHMARK_POLICIES = (*POLICIES, "klr", "oracle")


def benchmark_policy(name: str, models_dir: str | Path) -> GraspPolicy:
    """A policy by name: the skill's (`skill.POLICIES`), `klr`, `oracle`, or `module:callable`.

    Raises:
        UnknownNameError, InvalidInputError: as `skill.resolve_policy`.
    """
    if name == "klr":
        return KLRPolicy(models_dir)
    if name == "oracle":
        return oracle
    try:
        return resolve_policy(name)
    except UnknownNameError:
        raise UnknownNameError("grasp policy", name, [*BENCHMARK_POLICIES, "module:callable"]) from None
