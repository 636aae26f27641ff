"""The tutor's verdicts on the robot's grasps: the executed one in the physics, and those the skill simulated.

The skill never sees the tutor; these verdicts are the judge's, so a bench can tell whether success was
possible at all (an affording grasp among the simulated ones), whether the choice was right, and whether a
failure after a right choice was the execution's.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import TYPE_CHECKING

import numpy as np

from taskgrasp_skill.hands import HandSpec, get_hand
from taskgrasp_skill.skill import Candidate, GraspChoice, ObservedGrasp, Plan, observe_grasp
from taskgrasp_skill.trials import GraspRecord, volume_samples
from taskgrasp_skill.tutor import Tutor

if TYPE_CHECKING:
    from taskgrasp_skill.envs.grasp_world import Contact
    from taskgrasp_skill.envs.imitation import TaskGraspImitation


def _record(hand: HandSpec, candidate: Candidate, grasp: GraspChoice, contacts: list[Contact],
            object_T_palm: np.ndarray, fingertips: np.ndarray, features: dict) -> GraspRecord:
    """A grasp of the candidate as the tutor sees it (a database record): contacts and hand, object frame."""
    rec = GraspRecord(hand.name, 0, candidate.instance.object_class, candidate.instance.seed,
                      dict(candidate.instance.params), grasp.hypothesis.to_dict(), "stable", contacts=contacts,
                      object_T_palm=object_T_palm, object_T_palm_trigger=grasp.object_T_palm, fingertips=fingertips)
    rec.features = features
    return rec


def judge_grasp(env: TaskGraspImitation, candidate: Candidate, plan: Plan) -> tuple[bool, str]:
    """Whether the robot's grasp, as it stands in the physics now, affords the true task (tutor rules, no noise).

    Args:
        env: The world, with the robot holding `candidate` after executing `plan`.
        candidate: The object the robot grasped.
        plan: The executed plan (its `grasp` is not None).

    Returns:
        (whether the grasp affords the demonstrated task, why not: '' when it does).
    """
    hand = get_hand(env.robot_hand)
    seen = observe_grasp(env, hand, candidate, plan.grasp.object_T_palm, volume_samples(candidate.instance))
    return judge_observed(hand, candidate, plan.grasp, seen, env.demo.task)


def judge_observed(hand: HandSpec, candidate: Candidate, grasp: GraspChoice, seen: ObservedGrasp | None,
                   task: str) -> tuple[bool, str]:
    """Whether the robot's grasp as observed in a world (`observe_grasp`) affords `task` (tutor rules, no noise).

    Returns:
        (the verdict, why not: '' when it does).
    """
    if seen is None:
        return False, "no contact"
    rec = _record(hand, candidate, grasp, seen.contacts, seen.object_T_palm, seen.fingertips, seen.features)
    tutor = Tutor(noise=None)
    ok = bool(tutor(rec)[task])
    return ok, "" if ok else f"the grasp does not afford {task} (tutor margin {tutor.margins(rec)[task]:.2f})"


def tutor_labels(hand: HandSpec, candidate: Candidate, grasp: GraspChoice,
                 seen: ObservedGrasp | None) -> dict[str, bool] | None:
    """Every task's verdict of the tutor's rules (no noise) on the robot's grasp as observed (None: no contact)."""
    if seen is None:
        return None
    rec = _record(hand, candidate, grasp, seen.contacts, seen.object_T_palm, seen.fingertips, seen.features)
    return Tutor(noise=None)(rec)


def affording_simulated(hand_name: str, candidate: Candidate, plan: Plan, task: str) -> int:
    """How many grasps the skill simulated on the chosen object held and afford `task` by the tutor.

    The judge's view of what the selection had to choose from, so a bench can tell the grasps that were
    never there from the ones the networks passed over; the skill itself never sees the tutor.

    Args:
        hand_name: The robot hand's name.
        candidate: The chosen object.
        plan: The episode's plan.
        task: The true task.

    Returns:
        The count, or -1 when the skill simulated none.
    """
    if not any(g.simulated is not None for g in plan.grasps):
        return -1
    return len(affording_grasps(hand_name, candidate, plan.grasps, task))


def affording_grasps(hand_name: str, candidate: Candidate, grasps: Iterable[GraspChoice],
                     task: str) -> list[GraspChoice]:
    """The grasps among `grasps` that were simulated, held, and afford `task` by the tutor as simulated.

    Args:
        hand_name: The robot hand's name.
        candidate: The object the grasps are on.
        grasps: Grasps the skill ranked on it.
        task: The task to afford.

    Returns:
        Those grasps, in their order.
    """
    hand, tutor = get_hand(hand_name), Tutor(noise=None)
    return [g for g in grasps if _affords_as_simulated(hand, tutor, candidate, g, task)]


def chosen_affording(hand_name: str, candidate: Candidate, plan: Plan, task: str) -> bool | None:
    """Whether the grasp the skill chose held and affords `task` by the tutor as it was simulated.

    The judge's view of the choice itself, apart from how the robot then executed it.

    Args:
        hand_name: The robot hand's name.
        candidate: The chosen object.
        plan: The episode's plan, whose `grasp` is judged.
        task: The task it should afford.

    Returns:
        The verdict, or None when no grasp was chosen.
    """
    if plan.grasp is None:
        return None
    return _affords_as_simulated(get_hand(hand_name), Tutor(noise=None), candidate, plan.grasp, task)


def _affords_as_simulated(hand: HandSpec, tutor: Tutor, candidate: Candidate, g: GraspChoice, task: str) -> bool:
    """The tutor's verdict on a grasp as the skill's check simulated it: False unless it was simulated and held."""
    if g.simulated is None or not g.stable:
        return False
    rec = _record(hand, candidate, g, g.simulated.contacts, g.simulated.object_T_palm, g.simulated.fingertips,
                  g.features)
    return bool(tutor(rec)[task])
