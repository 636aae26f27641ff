"""One episode of the closed loop: the human demonstrates, the skill reasons and acts, the judges decide.

`run_episode` drives a `TaskGraspImitation` env with a `TaskGraspSkill` and returns an `EpisodeOutcome`:
the true (hidden) task, the inferred task and its probability, the chosen object and grasp with their
probabilities, whether the grasp held through the lift (physics) and whether it satisfies the true task
by the tutor's rules (independent of the networks), timings, and the tutor's view of the simulated grasps
(see `taskgrasp_skill.loop.judge`). Observers (`EpisodeObserver`) watch each stage without acting on it.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import TYPE_CHECKING

from taskgrasp_skill.loop.judge import affording_simulated, chosen_affording, judge_grasp
from taskgrasp_skill.loop.observer import EpisodeObserver
from taskgrasp_skill.loop.outcome import EpisodeOutcome
from taskgrasp_skill.exceptions import InvalidInputError
from taskgrasp_skill.skill import LIFT_HELD, Candidate, Experience, GoalEstimate, Plan, TaskGraspSkill

if TYPE_CHECKING:
    from taskgrasp_skill.envs.imitation import TaskGraspImitation

LIFT_SUCCESS = LIFT_HELD  # metres the object must rise with the hand
MAX_STEPS = 10_000  # env steps an execution may take when the caller sets no limit


def run_episode(env: TaskGraspImitation, skill: TaskGraspSkill, episode: int = 0,
                observers: Sequence[EpisodeObserver] = (), noise: float = 0.0, constraints: bool = True,
                max_steps: int | None = None) -> EpisodeOutcome:
    """One episode: reset (the human demonstrates), reason, execute, judge.

    Args:
        env: The imitation world (reset here).
        skill: The robot's skill for the env's hand.
        episode: The episode's index in its run (observers name it by it).
        observers: Watchers of the episode's stages, called in this order at each stage.
        noise: Perception noise on the demonstration (see `TaskGraspSkill.observe`).
        constraints: Whether the skill observes the demonstration's constraints.
        max_steps: At most this many env steps of execution (None: `MAX_STEPS`).

    Returns:
        The outcome, with the reset's wall time in `seconds["reset"]`.

    Example:
        >>> from taskgrasp_skill import TaskGraspSkill, make_imitation_env, run_episode
        >>> env = make_imitation_env("sdh", seed=1000)  # doctest: +SKIP
        >>> out = run_episode(env, TaskGraspSkill("sdh"), episode=0)  # doctest: +SKIP
        >>> print(out.true_task, out.inferred_task, out.success)  # doctest: +SKIP
    """
    t0 = time.perf_counter()
    env.reset()
    out = execute_plan(env, skill, episode, observers, noise, constraints, max_steps)
    out.seconds["reset"] = out.seconds["total"] = 0.0
    out.seconds["reset"] = time.perf_counter() - t0 - sum(v for k, v in out.seconds.items() if k != "reset")
    out.seconds["total"] = time.perf_counter() - t0
    return out


def execute_plan(env: TaskGraspImitation, skill: TaskGraspSkill, episode: int = 0,
                 observers: Sequence[EpisodeObserver] = (), noise: float = 0.0, constraints: bool = True,
                 max_steps: int | None = None) -> EpisodeOutcome:
    """Everything after the demonstration: observe it, reason, execute, judge (the env is already reset).

    Args:
        env: The imitation world, reset (the human has demonstrated).
        skill: The robot's skill for the env's hand.
        episode: The episode's index in its run.
        observers: Watchers of the episode's stages, called in this order at each stage.
        noise: Perception noise on the demonstration.
        constraints: Whether the skill observes the demonstration's constraints.
        max_steps: At most this many env steps of execution (None: `MAX_STEPS`).

    Returns:
        The outcome (wall times of planning and execution in `seconds`).
    """
    t_reset = time.perf_counter()
    for o in observers:
        o.on_demonstration(env, episode)
    skill.observe(env.demo_observation, noise=noise, constraints=constraints)
    goal = skill.infer_goal()
    plan = skill.plan_episode(env, goal)
    t_plan = time.perf_counter()
    for o in observers:
        o.on_plan(env, plan)
    cand = plan.object.candidate
    z0 = env.body_pose(cand.body)[2, 3]
    if plan.grasp is None:
        verdict = False, 0.0, False, "no reachable, collision-free grasp"
    else:
        _drive(env, skill, observers, max_steps or MAX_STEPS)
        verdict = _verdict(env, cand, plan, z0)
    t_end = time.perf_counter()
    out = _outcome(env, episode, goal, plan, verdict,
                   seconds={"plan": t_plan - t_reset, "execute": t_end - t_plan, "total": t_end - t_reset})
    for o in observers:
        o.on_outcome(env, out)
    return out


def _drive(env: TaskGraspImitation, skill: TaskGraspSkill, observers: Sequence[EpisodeObserver],
           limit: int) -> None:
    """Step the env with the skill's actions until its plan is done or `limit` steps have run."""
    obs = None
    n = 0
    while not skill.done and n < limit:
        action = skill.act(obs, world=env)
        obs, _, _, _ = env.step(action)
        n += 1
        for o in observers:
            o.on_step(env, n, action)


def _verdict(env: TaskGraspImitation, cand: Candidate, plan: Plan, z0: float) -> tuple[bool, float, bool, str]:
    """(held, lifted, task satisfied, reason) once the plan is executed: physics first, then the tutor."""
    lifted = float(env.body_pose(cand.body)[2, 3] - z0)
    in_hand = bool(env.contacts_with(cand.body, env.hand_geoms))
    held = lifted >= LIFT_SUCCESS and in_hand
    if held:
        satisfied, reason = judge_grasp(env, cand, plan)
    else:
        satisfied, reason = False, "dropped" if lifted < LIFT_SUCCESS else "not in the hand"
    return held, lifted, satisfied, reason


def _outcome(env: TaskGraspImitation, episode: int, goal: GoalEstimate, plan: Plan,
             verdict: tuple[bool, float, bool, str], seconds: dict[str, float]) -> EpisodeOutcome:
    """The episode's outcome from the goal, the plan and the verdict (held, lifted, satisfied, reason)."""
    held, lifted, satisfied, reason = verdict
    choice, cand = plan.object, plan.object.candidate
    return EpisodeOutcome(
        episode=episode, robot_hand=env.robot_hand, true_task=env.demo.task, demo_object=env.demo.object_class,
        inferred_task=goal.task, task_probability=float(goal.probabilities[goal.task]),
        task_probabilities={t: float(p) for t, p in goal.probabilities.items()},
        chosen_object=cand.name, object_class=cand.instance.object_class,
        object_probability=float(choice.probabilities[choice.index]),
        grasp_probability=float(plan.grasp.probability) if plan.grasp else 0.0,
        grasp_feasible=plan.grasp is not None, held=held, lifted=lifted, task_satisfied=satisfied,
        success=held and satisfied, reason=reason, seconds=seconds,
        affording_simulated=affording_simulated(env.robot_hand, cand, plan, env.demo.task),
        chosen_affording=chosen_affording(env.robot_hand, cand, plan, env.demo.task),
        rehearsed_held=None if plan.grasp is None or plan.grasp.rehearsed is None else plan.grasp.rehearsed.held,
    )


def episode_experience(skill: TaskGraspSkill, outcome: EpisodeOutcome) -> Experience:
    """What the skill can learn from the episode it just ran: the executed grasp's features as it perceived
    them before acting, whether it held, and whether it served the demonstrated task (the one verdict an
    episode gives; the other tasks' networks learn nothing from it).

    Raises:
        InvalidInputError: the skill's last plan is not the outcome's, or it executed no grasp.
    """
    plan = skill.plan
    if plan is None or plan.object.candidate.name != outcome.chosen_object or plan.grasp is None:
        raise InvalidInputError("the skill's last plan did not execute the grasp of this outcome")
    if plan.grasp.features is None:
        raise InvalidInputError("the executed grasp was never closed in simulation: no features to learn from")
    return Experience(plan.grasp.features, outcome.held, {outcome.true_task: bool(outcome.task_satisfied)})
