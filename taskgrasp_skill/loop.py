"""The closed imitation loop: demonstrate, infer the goal, choose object and grasp, execute, judge, record.

`run_episode` drives a `TaskGraspImitation` env with a `TaskGraspSkill` and returns an `EpisodeOutcome`:
the true (hidden) task, the inferred task and its probability, the chosen object and grasp with their
probabilities, whether the grasp held through the lift (physics) and whether it satisfies the true task
by the tutor's rules (independent of the networks), timings, how many of the grasps the skill simulated
on the object held and afford the true task by those rules (whether success was possible at all), and
whether the grasp it executed did so as simulated (whether the choice was right, so that a failure after
it is the execution's).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from taskgrasp_skill.hands import get_hand
from taskgrasp_skill.skill import LIFT_HELD, observe_grasp
from taskgrasp_skill.trials import GraspRecord, volume_samples
from taskgrasp_skill.tutor import AFFORDING_CLASSES, Tutor

LIFT_SUCCESS = LIFT_HELD  # metres the object must rise with the hand


@dataclass
class EpisodeOutcome:
    """What happened in one episode (all plain data, so it serialises to JSON)."""

    episode: int
    robot_hand: str
    true_task: str
    demo_object: str
    inferred_task: str
    task_probability: float
    task_probabilities: dict[str, float]
    chosen_object: str
    object_class: str
    object_probability: float
    grasp_probability: float
    grasp_feasible: bool
    held: bool
    lifted: float
    task_satisfied: bool
    success: bool
    reason: str = ""
    seconds: dict[str, float] = field(default_factory=dict)
    # grasps simulated on the chosen object that held and afford the true task by the tutor (-1: none
    # simulated): 0 means no choice of the networks could have succeeded
    affording_simulated: int = -1
    # whether the executed grasp, as the skill simulated it, held and affords the true task by the tutor
    # (None: no grasp executed); True with success False means the execution departed from the simulation
    chosen_affording: bool | None = None
    # whether the executed grasp held when the skill rehearsed it with the robot (None: not rehearsed)
    rehearsed_held: bool | None = None

    def to_dict(self) -> dict:
        """Plain-data form."""
        return asdict(self)

    @classmethod
    def from_dict(cls, row: dict) -> "EpisodeOutcome":
        """The outcome of a `to_dict` row; keys it does not know (a bench's extra columns) are ignored."""
        fields = cls.__dataclass_fields__
        return cls(**{k: v for k, v in row.items() if k in fields})


def _record(hand, candidate, grasp, contacts, object_T_palm, fingertips, features) -> GraspRecord:
    """A grasp of the candidate as the tutor sees it (a database record): contacts and hand, object frame."""
    rec = GraspRecord(hand.name, 0, candidate.instance.object_class, candidate.instance.seed,
                      dict(candidate.instance.params), grasp.hypothesis.to_dict(), "stable", contacts=contacts,
                      object_T_palm=object_T_palm, object_T_palm_trigger=grasp.object_T_palm, fingertips=fingertips)
    rec.features = features
    return rec


def judge_grasp(env, candidate, plan) -> tuple[bool, str]:
    """Whether the robot's grasp, as it stands in the physics now, affords the true task (tutor rules, no noise)."""
    hand = get_hand(env.robot_hand)
    g = plan.grasp
    seen = observe_grasp(env, hand, candidate, g.object_T_palm, volume_samples(candidate.instance))
    if seen is None:
        return False, "no contact"
    rec = _record(hand, candidate, g, seen.contacts, seen.object_T_palm, seen.fingertips, seen.features)
    tutor = Tutor(noise=None)
    task = env.demo.task
    ok = bool(tutor(rec)[task])
    return ok, "" if ok else f"the grasp does not afford {task} (tutor margin {tutor.margins(rec)[task]:.2f})"


def affording_simulated(hand_name: str, candidate, plan, task: str) -> int:
    """How many grasps the skill simulated on the chosen object held and afford `task` by the tutor (-1: none
    simulated).

    The judge's view of what the selection had to choose from, so a bench can tell the grasps that were
    never there from the ones the networks passed over; the skill itself never sees the tutor.
    """
    if not any(g.simulated is not None for g in plan.grasps):
        return -1
    return len(affording_grasps(hand_name, candidate, plan.grasps, task))


def affording_grasps(hand_name: str, candidate, grasps, task: str) -> list:
    """The grasps among `grasps` that were simulated, held, and afford `task` by the tutor as simulated."""
    hand, tutor = get_hand(hand_name), Tutor(noise=None)
    return [g for g in grasps if _affords_as_simulated(hand, tutor, candidate, g, task)]


def chosen_affording(hand_name: str, candidate, plan, task: str) -> bool | None:
    """Whether the grasp the skill chose held and affords `task` by the tutor as it was simulated (None: none
    chosen); the judge's view of the choice itself, apart from how the robot then executed it."""
    if plan.grasp is None:
        return None
    return _affords_as_simulated(get_hand(hand_name), Tutor(noise=None), candidate, plan.grasp, task)


def _affords_as_simulated(hand, tutor: Tutor, candidate, g, task: str) -> bool:
    """The tutor's verdict on a grasp as the skill's check simulated it: False unless it was simulated and held."""
    if g.simulated is None or not g.stable:
        return False
    rec = _record(hand, candidate, g, g.simulated.contacts, g.simulated.object_T_palm, g.simulated.fingertips,
                  g.features)
    return bool(tutor(rec)[task])


def run_episode(env, skill, episode: int = 0, recorder=None, noise: float = 0.0, constraints: bool = True,
                max_steps: int | None = None) -> EpisodeOutcome:
    """One episode: reset (the human demonstrates), reason, execute, judge; optionally record it."""
    t0 = time.perf_counter()
    env.reset()
    out = execute_plan(env, skill, episode, recorder, noise, constraints, max_steps)
    out.seconds["reset"] = out.seconds["total"] = 0.0
    out.seconds["reset"] = time.perf_counter() - t0 - sum(v for k, v in out.seconds.items() if k != "reset")
    out.seconds["total"] = time.perf_counter() - t0
    return out


def execute_plan(env, skill, episode: int = 0, recorder=None, noise: float = 0.0, constraints: bool = True,
                 max_steps: int | None = None) -> EpisodeOutcome:
    """Everything after the demonstration: observe it, reason, execute, judge (the env is already reset)."""
    t_reset = time.perf_counter()
    obs = None
    if recorder is not None:
        recorder.begin_episode(f"{episode:04d}_{env.robot_hand}")
        recorder.log_scene(env.sim.model._model)
        for k, (xpos, xquat) in enumerate(env.demo_frames):
            d = env.sim.data._data
            saved = d.xpos.copy(), d.xquat.copy()
            d.xpos[:], d.xquat[:] = xpos, xquat
            recorder.log_state(d, step=k, sim_time=k * 10 * env.sim.model._model.opt.timestep)
            d.xpos[:], d.xquat[:] = saved
        recorder.log_text("log", f"demonstration: {env.demo.grasp_id} on a {env.demo.object_class} (task hidden)")
    skill.observe(env.demo_observation, noise=noise, constraints=constraints)
    goal = skill.infer_goal()
    plan = skill.plan_episode(env, goal)
    t_plan = time.perf_counter()
    choice = plan.object
    step0 = len(env.demo_frames)
    if recorder is not None:
        recorder.log_probabilities("p_task", list(goal.probabilities), list(goal.probabilities.values()), step=step0)
        recorder.log_probabilities("p_object", [c.name for c in env.candidates()], list(choice.probabilities),
                                   step=step0)
        top = plan.grasps[:10]
        recorder.log_probabilities("grasp_scores", [f"{i}:{g.hypothesis.preshape}{'' if g.feasible else ' (x)'}"
                                                    for i, g in enumerate(top)], [g.probability for g in top],
                                   step=step0)
        recorder.log_text("log", f"inferred {goal.task} (p={goal.probabilities[goal.task]:.2f}); "
                                 f"object {choice.candidate.name} (p={choice.probabilities[choice.index]:.2f})")
        tried = [g for g in plan.grasps if g.rehearsed is not None]
        if tried:
            recorder.log_text("log", "rehearsed with the robot: " + ", ".join(
                f"{'chosen ' if g is plan.grasp else ''}{g.hypothesis.preshape} "
                + (f"held, affordance {g.rehearsed.affordance:.2f} (check {g.affordance:.2f})" if g.rehearsed.held
                   else "dropped") for g in tried))
    cand = choice.candidate
    z0 = env.body_pose(cand.body)[2, 3]
    held, lifted, satisfied, reason = False, 0.0, False, ""
    if plan.grasp is None:
        reason = "no reachable, collision-free grasp"
    else:
        if recorder is not None:
            _log_ghost(recorder, env, plan, step0)
        palm_path = []
        n = 0
        limit = max_steps or 10_000
        while not skill.done and n < limit:
            action = skill.act(obs, world=env)
            obs, _, _, _ = env.step(action)
            n += 1
            palm_path.append(env.robot_palm_pose()[:3, 3].copy())
            if recorder is not None:
                recorder.log_state(env.sim.data._data, step=step0 + n, sim_time=env.sim.data._data.time)
        lifted = float(env.body_pose(cand.body)[2, 3] - z0)
        in_hand = bool(env.contacts_with(cand.body, env.hand_geoms))
        held = lifted >= LIFT_SUCCESS and in_hand
        if held:
            satisfied, reason = judge_grasp(env, cand, plan)
        else:
            reason = "dropped" if lifted < LIFT_SUCCESS else "not in the hand"
        if recorder is not None:
            recorder.log_trajectory("palm", np.array(palm_path), color=(1.0, 0.63, 0.0))
    t_end = time.perf_counter()
    out = EpisodeOutcome(
        episode=episode, robot_hand=env.robot_hand, true_task=env.demo.task, demo_object=env.demo.object_class,
        inferred_task=goal.task, task_probability=float(goal.probabilities[goal.task]),
        task_probabilities={t: float(p) for t, p in goal.probabilities.items()},
        chosen_object=cand.name, object_class=cand.instance.object_class,
        object_probability=float(choice.probabilities[choice.index]),
        grasp_probability=float(plan.grasp.probability) if plan.grasp else 0.0,
        grasp_feasible=plan.grasp is not None, held=held, lifted=lifted, task_satisfied=satisfied,
        success=held and satisfied, reason=reason,
        seconds={"plan": t_plan - t_reset, "execute": t_end - t_plan, "total": t_end - t_reset},
        affording_simulated=affording_simulated(env.robot_hand, cand, plan, env.demo.task),
        chosen_affording=chosen_affording(env.robot_hand, cand, plan, env.demo.task),
        rehearsed_held=None if plan.grasp is None or plan.grasp.rehearsed is None else plan.grasp.rehearsed.held,
    )
    if recorder is not None:
        recorder.log_text("outcome", _summary(out), level="INFO" if out.success else "WARN")
    return out


def _summary(o: EpisodeOutcome) -> str:
    return (f"true task {o.true_task}; inferred {o.inferred_task} (p={o.task_probability:.2f}); "
            f"object {o.chosen_object} (p={o.object_probability:.2f}); held={o.held} "
            f"(lifted {o.lifted * 100:.1f} cm); task satisfied={o.task_satisfied}; success={o.success}"
            + (f"; {o.reason}" if o.reason else "")
            + (f"; {o.affording_simulated} of the simulated grasps held and afford {o.true_task}"
               if o.affording_simulated >= 0 else "")
            + (f", the chosen one {'among them' if o.chosen_affording else 'not'}" if o.chosen_affording is not None
               and o.affording_simulated >= 0 else ""))


def _log_ghost(recorder, env, plan, step: int) -> None:
    """The chosen grasp as a ghost hand: the robot hand's geoms at the planned grasp configuration."""
    from taskgrasp_skill.record import ghost_geoms

    m, d = env.sim.model._model, env.sim.data._data
    import mujoco

    saved = d.qpos.copy()
    d.qpos[env.arm_qadr] = plan.grasp.q_grasp
    mujoco.mj_kinematics(m, d)
    bodies = sorted({int(m.geom_bodyid[g]) for g in env.hand_geoms})
    recorder.log_ghost("grasp", ghost_geoms(m, d, bodies=bodies), step=step)
    d.qpos[:] = saved
    mujoco.mj_forward(m, d)


def rate_interval(k: int, n: int, level: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval of a success rate k / n: how closely n episodes pin the rate down."""
    from scipy.stats import binomtest

    ci = binomtest(int(k), int(n)).proportion_ci(confidence_level=level, method="wilson")
    return float(ci.low), float(ci.high)


def summarize(outcomes: list[EpisodeOutcome]) -> dict[str, float | tuple[float, float]]:
    """Goal-inference accuracy, object accuracy, grasp success, task success (with 95% Wilson intervals for
    goal inference and task success) and its three factors, mean episode time."""
    if not outcomes:
        return {}
    n = len(outcomes)
    available = [o for o in outcomes if o.affording_simulated > 0]
    chosen = [o for o in available if o.chosen_affording]
    goal = sum(o.inferred_task == o.true_task for o in outcomes)
    success = sum(bool(o.success) for o in outcomes)
    return {
        "episodes": n,
        "goal_accuracy": goal / n,
        "goal_accuracy_interval": rate_interval(goal, n),
        "object_accuracy": sum(o.object_class in AFFORDING_CLASSES[o.true_task] for o in outcomes) / n,
        "grasp_success": sum(o.held for o in outcomes) / n,
        "task_success": success / n,
        "task_success_interval": rate_interval(success, n),
        # the factors of task success: an affording grasp was among the simulated ones; the networks chose
        # one when there was; the robot's execution kept it so
        "affording_available": len(available) / n,
        "success_when_available": sum(o.success for o in available) / len(available) if available else 0.0,
        "chosen_when_available": len(chosen) / len(available) if available else 0.0,
        "success_when_chosen": sum(o.success for o in chosen) / len(chosen) if chosen else 0.0,
        "seconds_per_episode": float(np.mean([o.seconds["total"] for o in outcomes])),
    }

