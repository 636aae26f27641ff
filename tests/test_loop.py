"""The imitation loop end to end: episodes judged by physics and the tutor, rerun recordings, bad input."""

from __future__ import annotations

import dataclasses
import json
import math

import mujoco
import numpy as np
import pytest

robosuite = pytest.importorskip("robosuite")

from taskgrasp_skill.envs import SceneConfig, make_imitation_env  # noqa: E402
from taskgrasp_skill.envs.imitation import TABLE_TOP  # noqa: E402
from taskgrasp_skill.exceptions import DimensionError, InvalidInputError, UnknownNameError  # noqa: E402
from taskgrasp_skill.loop import run_episode  # noqa: E402
from taskgrasp_skill.record import EpisodeRecorder, RerunObserver, read_recording  # noqa: E402
from taskgrasp_skill.skill import PlanExecutor, SkillConfig, TaskGraspSkill, observe_grasp  # noqa: E402
from taskgrasp_skill.skill.check import GraspCheck  # noqa: E402
from taskgrasp_skill.skill.rehearsal import Rehearser  # noqa: E402
from taskgrasp_skill.model_files import default_models_dir, load_demos  # noqa: E402
from taskgrasp_skill.trials import volume_samples  # noqa: E402
from taskgrasp_skill.tutor import AFFORDING_CLASSES  # noqa: E402

MODELS = default_models_dir()
pytestmark = pytest.mark.skipif(not (MODELS / "manifest.json").exists(), reason="no shipped models")


def _in_hand(env, body: int) -> bool:
    """Hand-object contact read straight from MuJoCo's contact list."""
    m, d = env.sim.model._model, env.sim.data._data
    hand = set(int(g) for g in env.hand_geoms)
    for c in d.contact[: d.ncon]:
        g1, g2 = int(c.geom1), int(c.geom2)
        if (g1 in hand and m.geom_bodyid[g2] == body) or (g2 in hand and m.geom_bodyid[g1] == body):
            return True
    return False


@pytest.mark.parametrize("robot", ["sdh", "armar"])
def test_episodes_report_what_physics_and_the_tutor_say(robot, tmp_path):
    demos = load_demos(MODELS)
    skill = TaskGraspSkill(robot, models_dir=MODELS, seed=1)
    rrd = tmp_path / f"{robot}.rrd"
    outcomes, coc_gaps = [], []
    with EpisodeRecorder(rrd) as rec:
        for ep in range(2):
            env = make_imitation_env(robot, demos=demos, seed=100 + ep)
            out = run_episode(env, skill, ep, observers=[RerunObserver(rec)])
            outcomes.append(out)
            assert out.true_task == env.demo.task
            assert sum(out.task_probabilities.values()) == pytest.approx(1.0)
            assert out.inferred_task == max(out.task_probabilities, key=out.task_probabilities.get)
            assert out.object_class in {o.instance.object_class for o in env.objects}
            body = next(c.body for c in env.candidates() if c.name == out.chosen_object)
            lifted = env.body_pose(body)[2, 3] - (TABLE_TOP + 0.5 * next(
                c.instance.size[2] for c in env.candidates() if c.name == out.chosen_object))
            assert out.held == (lifted > 0.045 and _in_hand(env, body))
            if out.task_satisfied:
                assert out.held and out.object_class in AFFORDING_CLASSES[out.true_task]
            assert out.success == (out.held and out.task_satisfied)
            assert out.seconds["total"] > 0
            # the skill rehearsed its choice with the robot before executing it: the rehearsal foretold the
            # physics, and the grasp it made is the one executed (contact centre, object frame)
            g = skill.plan.grasp
            assert g.rehearsed is not None and out.rehearsed_held == g.rehearsed.held == out.held
            if out.held:
                cand = skill.plan.object.candidate
                now = observe_grasp(env, skill.hand, cand, g.object_T_palm, volume_samples(cand.instance))
                coc_gaps.append(float(np.linalg.norm(now.features["coc"] - g.rehearsed.grasp.features["coc"])))
            env.close()
    assert coc_gaps and max(coc_gaps) < 0.01, coc_gaps
    summary = read_recording(rrd)
    assert len(summary.episodes) == 2
    paths = " ".join(summary.entity_paths)
    assert "world" in paths and "plots/p_task" in paths and "outcome" in paths
    for ep, out in enumerate(outcomes):
        prefix = [e for e in summary.episodes if e.startswith(f"{ep:04d}")][0]
        bars = summary.bar_chart(f"episodes/{prefix}/plots/p_task")
        np.testing.assert_allclose(bars, list(out.task_probabilities.values()), atol=1e-6)
        assert any(out.true_task in t for t in summary.texts(f"episodes/{prefix}/outcome"))


def test_bad_input_is_refused(tmp_path):
    demos = load_demos(MODELS)
    with pytest.raises(UnknownNameError, match="sdh"):
        make_imitation_env("shadow", demos=demos)
    with pytest.raises(UnknownNameError, match="handover"):
        make_imitation_env("sdh", demos=demos, task="juggling")
    with pytest.raises(UnknownNameError):
        TaskGraspSkill("shadow", models_dir=MODELS)
    for bad in (-0.01, 0.2, float("nan"), "1cm", True):
        with pytest.raises(InvalidInputError, match="check_advance"):
            TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", check_advance=bad), models_dir=MODELS)
    for bad in (-1, 2.0, "4", True):
        with pytest.raises(InvalidInputError, match="rehearse"):
            TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", rehearse=bad), models_dir=MODELS)
        with pytest.raises(InvalidInputError, match="rehearse_more"):
            TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", rehearse_more=bad), models_dir=MODELS)
    with pytest.raises(UnknownNameError, match="rehearsal pool"):
        TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", rehearse_pool="all"), models_dir=MODELS)
    for bad in ((), (1.0,), (-0.2,), (float("nan"),), ("low",), 0.5):
        with pytest.raises(InvalidInputError, match="face_points"):
            TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", face_points=bad), models_dir=MODELS)
    skill = TaskGraspSkill("sdh", models_dir=MODELS)
    env = make_imitation_env("sdh", demos=demos, seed=3)
    demo = dataclasses.replace(env.demo_observation, fcon=np.zeros(7))  # a robot-sized finger vector: no human's
    with pytest.raises(DimensionError, match="20"):
        skill.observe(demo)
    with pytest.raises(UnknownNameError):
        skill.select_object(env.candidates(), "juggling")
    env.close()
    # models for another hand: armar's networks put where the SDH's belong
    import shutil

    fake = tmp_path / "models"
    shutil.copytree(MODELS / "human", fake / "human")
    shutil.copytree(MODELS / "armar", fake / "sdh")
    with pytest.raises(InvalidInputError, match="another hand"):
        TaskGraspSkill("sdh", models_dir=fake)


def test_the_layout_is_configurable_and_objects_rest_where_it_says():
    """Custom slots and stand height: each object settles on its stand at its slot (physics, after reset)."""
    from taskgrasp_skill.envs.imitation import TABLE_TOP

    slots, height = ((0.05, -0.2), (-0.15, 0.2)), 0.08
    env = make_imitation_env("sdh", scene=SceneConfig(objects=("mug", "hammer"), slots=slots, riser_height=height),
                             demos=[], seed=5)
    m, d = env.sim.model._model, env.sim.data._data
    for i, (c, (x, y)) in enumerate(zip(env.candidates(), slots)):
        pos = c.world_T_object[:3, 3]
        np.testing.assert_allclose(pos[:2], (x, y), atol=0.005)  # it stayed where it was put
        assert abs(pos[2] - (TABLE_TOP + height + 0.5 * c.instance.size[2])) < 0.005  # resting on the stand
        tops = [d.geom_xpos[g][2] + m.geom_size[g][2] for g in range(m.ngeom) if m.geom(g).name.startswith(f"riser{i}_")]
        assert tops and min(tops) >= TABLE_TOP + height - 1e-6  # the stands rise at least riser_height
    env.close()


def test_the_mug_stands_upside_down_by_default_and_upright_on_request():
    """After reset (physics settled), the default scene's mug stands on its rim on its stand; upright if asked."""
    from taskgrasp_skill.envs.imitation import TABLE_TOP

    for upside_down, z_sign in (((("mug",)), -1.0), ((), 1.0)):
        env = make_imitation_env("sdh", scene=SceneConfig(objects=("mug",), upside_down=upside_down), demos=[],
                                 seed=5)
        cand = env.candidates()[0]
        assert z_sign * cand.world_T_object[2, 2] > 0.999  # its opening's axis points down (up)
        assert (cand.rest is not None) == bool(upside_down)  # the skill's grasp world rests it the same way
        # it rests on the stand's top, at the stand's height
        assert abs(cand.world_T_object[2, 3] - (TABLE_TOP + env.riser_height + 0.5 * cand.instance.size[2])) < 0.005
        env.close()


def test_a_mug_laid_on_its_side_rests_on_its_rails():
    """After reset (physics settled), a mug asked to lie on its side lies level on its rails and stays there."""
    env = make_imitation_env("sdh", scene=SceneConfig(objects=("mug",), upside_down=(), on_side=("mug",)), demos=[],
                             seed=5)
    cand = env.candidates()[0]
    axis = cand.world_T_object[:3, 2]  # the mug's axis (base to opening)
    assert abs(axis[2]) < 0.02 and cand.world_T_object[2, 0] > -0.02  # level, the handle not below it
    np.testing.assert_allclose(cand.rest, env.rest_rotation("mug"))  # the skill's grasp world rests it alike
    before = cand.world_T_object.copy()
    for _ in range(20):  # a second of physics: it neither rolls off nor slides along the rails
        env.step(np.concatenate([env.arm_q(), np.zeros(len(env.finger_q()))]))
    after = env.candidates()[0].world_T_object
    assert np.linalg.norm(after[:3, 3] - before[:3, 3]) < 0.003
    assert np.degrees(np.arccos(np.clip(after[:3, 2] @ before[:3, 2], -1.0, 1.0))) < 2.0
    env.close()


@pytest.mark.parametrize("kwargs, match", [
    ({"slots": ((0.0, 0.0), (0.0, 0.1), (0.0, 0.3))}, "apart"),
    ({"slots": ((0.0, 0.0), (0.9, 0.0), (0.0, 0.3))}, "on the table"),
    ({"slots": ((0.0, 0.0), (0.0, 0.3))}, "one per slot"),
    ({"slots": ((0.0, float("nan")), (0.0, 0.3), (0.0, -0.3))}, "on the table"),
    ({"slots": (0.0, 0.3, 0.0)}, "pairs"),
    ({"riser_height": 0.0}, "riser_height"),
    ({"riser_height": float("nan")}, "riser_height"),
    ({"upside_down": ("sedan",)}, "cannot stand upside down"),
    ({"on_side": ("hammer",)}, "cannot lie on its side"),
    ({"on_side": ("mug",)}, "cannot stand upside down and lie on its side"),  # the default turns it over
    ({"on_side": ("teapot",)}, "teapot"),
])
def test_a_bad_layout_is_refused(kwargs, match):
    from taskgrasp_skill.envs.gym import ImitationGymEnv

    with pytest.raises(InvalidInputError, match=match):
        make_imitation_env("sdh", scene=SceneConfig(**kwargs))
    with pytest.raises(InvalidInputError, match=match):  # the gym env refuses it when made, not at reset
        ImitationGymEnv(models_dir=MODELS, scene=SceneConfig(**kwargs))


def test_demonstration_is_performed_in_physics():
    demos = load_demos(MODELS)
    env = make_imitation_env("sdh", demos=demos, seed=7)
    obs = env.demo_observation
    assert obs.contacts, "the human hand did not touch the demonstration object"
    assert {c.part for c in obs.contacts} <= set(obs.object.parts)
    # the perceived trigger pose is the demo's, in the demo object's frame
    np.testing.assert_allclose(obs.object_T_palm_trigger, env.demo.object_T_palm_trigger, atol=0.02)
    assert mujoco.mj_name2id(env.sim.model._model, mujoco.mjtObj.mjOBJ_BODY, "demo_object_main") >= 0
    env.close()


def test_an_arm_posture_that_folds_onto_itself_is_refused_as_the_physics_refuses_it():
    """Wrist turned far with joint 6 near zero: link 7 meets link 5, and the joint controller cannot get there."""
    from taskgrasp_skill.envs.imitation import HOME_QPOS

    env = make_imitation_env("armar", demos=load_demos(MODELS), seed=3)
    env.reset()
    skill = TaskGraspSkill("armar", models_dir=MODELS)
    q_open = np.asarray(skill.hand.preshapes[0].open)
    fingers = skill.finger_command(q_open)
    folded, free = np.array(HOME_QPOS), np.array(HOME_QPOS)
    folded[5], folded[6] = 0.0, 2.8
    free[6] = 2.8  # the same wrist turn with joint 6 at home: clear of link 5
    reached = {}
    for name, target in (("folded", folded), ("free", free)):
        env.reset()
        for _ in range(60):  # 3 s at 20 Hz: ample for a 2.3 rad move on a free arm
            env.step(np.concatenate([target, fingers]))
        reached[name] = float(np.abs(env.arm_q() - target).max())
    assert reached["free"] < 0.03
    assert reached["folded"] > 0.1, "the physics let the arm fold through itself"
    assert env.configuration_collides(folded, q_open)
    assert not env.configuration_collides(free, q_open)
    env.close()


def test_imitate_command_writes_a_recording(tmp_path, capsys):
    """One readable line per episode, a summary whose times add up, the recording, the outcomes as JSON, and a
    viewer command that exists."""
    import re
    import subprocess

    from taskgrasp_skill.cli import main

    rrd = tmp_path / "episode.rrd"
    assert main(["imitate", "--robot", "sdh", "--episodes", "1", "--rrd", str(rrd), "--quiet",
                 "--json", str(tmp_path / "out.json")]) == 0
    text = capsys.readouterr().out
    outcome = json.loads((tmp_path / "out.json").read_text())["sdh"][0]
    assert outcome["robot_hand"] == "sdh" and outcome["true_task"] in outcome["task_probabilities"]
    line = next(t for t in text.splitlines() if t.startswith("sdh episode 0"))
    assert f"demonstrated {outcome['true_task']}" in line and f"inferred {outcome['inferred_task']}" in line
    assert ("task satisfied" in line) == outcome["success"]
    assert "goal inference" in text and "task success" in text
    parts = re.search(r"time per episode ([\d.]+) s = world ([\d.]+) \+ demonstration ([\d.]+) \+ planning "
                      r"([\d.]+) \+ execution and judging ([\d.]+)", text)
    total, *phases = map(float, parts.groups())
    assert abs(sum(phases) - total) <= 0.25  # each printed to 0.1 s
    s = outcome["seconds"]
    assert abs(s["build"] + s["demonstration"] + s["plan"] + s["execute"] - s["total"]) < 1e-3
    summary = read_recording(rrd)
    assert len(summary.episodes) == 1
    viewer = re.search(r"view it with: (\S+) ", text).group(1)
    assert subprocess.run([viewer, "--version"], capture_output=True).returncode == 0


def test_imitate_command_stands_the_mug_upright_on_request(tmp_path, monkeypatch):
    """`--upright` reaches the env: every table the command builds then has the mug standing on its base."""
    from taskgrasp_skill.cli import main
    from taskgrasp_skill.envs.imitation import TaskGraspImitation

    seen = []
    init = TaskGraspImitation.__init__

    def spy(self, *args, **kwargs):
        init(self, *args, **kwargs)
        seen.append(self.upside_down)

    monkeypatch.setattr(TaskGraspImitation, "__init__", spy)
    assert main(["imitate", "--robot", "sdh", "--episodes", "1", "--quiet", "--task", "pouring", "--upright"]) == 0
    assert seen and all(u == () for u in seen)


def test_a_goal_distribution_is_served_in_proportion():
    """Under 'bayes', objects are scored by expected affordance and grasps by the goal-weighted mixture."""
    demos = load_demos(MODELS)
    env = make_imitation_env("sdh", demos=demos, seed=5)
    cands = env.candidates()
    skill = TaskGraspSkill("sdh", models_dir=MODELS, seed=0)

    def affords(task: str, inst) -> float:  # p(T = 1 | o) straight from the robot's network
        net = skill.robot_models.networks[task]
        ev = {"obcl": inst.object_class, "size": inst.size, "conv": np.array([inst.convexity]),
              "ecce": np.array([inst.eccentricity])}
        return float(net.posterior(net.target, ev)[list(net.classes_).index(1)])

    expected = np.array([0.3 * affords("handover", c.instance) + 0.7 * affords("playing", c.instance) for c in cands])
    mixed = skill.select_object(cands, {"handover": 0.3, "playing": 0.7, "pouring": 0.0})
    np.testing.assert_allclose(mixed.probabilities, expected / expected.sum(), atol=1e-12)
    assert mixed.index == int(np.argmax(expected))
    assert cands[mixed.index].instance.object_class == "sedan"  # the one object that affords both
    # a one-hot distribution is the task itself
    np.testing.assert_allclose(skill.select_object(cands, {"tool_use": 1.0, "handover": 0.0}).probabilities,
                               skill.select_object(cands, "tool_use").probabilities, rtol=1e-12, atol=1e-15)

    # grasps: same seed, same hypotheses reached; each hypothesis' mixed probability is the weighted sum
    sedan = next(c for c in cands if c.instance.object_class == "sedan")
    ranked = {t: TaskGraspSkill("sdh", models_dir=MODELS, seed=3).rank_grasps(sedan, t) for t in ("handover", "playing")}
    both = TaskGraspSkill("sdh", models_dir=MODELS, seed=3).rank_grasps(sedan, {"handover": 0.4, "playing": 0.6})

    def key(g):
        return (g.hypothesis, tuple(np.round(g.object_T_palm[:3, 3], 9)))

    p = {t: {key(g): g.probability for g in r} for t, r in ranked.items()}
    assert {key(g) for g in both} == set(p["handover"]) == set(p["playing"])
    for g in both:
        assert g.probability == pytest.approx(0.4 * p["handover"][key(g)] + 0.6 * p["playing"][key(g)], abs=1e-9)
    assert [g.probability for g in both] == sorted((g.probability for g in both), reverse=True)

    with pytest.raises(InvalidInputError, match="finite"):
        skill.select_object(cands, {"handover": float("nan"), "playing": 0.5})
    with pytest.raises(UnknownNameError):
        skill.select_object(cands, {"juggling": 1.0})
    with pytest.raises(UnknownNameError):
        TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", decision="greedy"), models_dir=MODELS)
    env.close()


def test_the_object_prior_is_the_table_or_the_database():
    """p(o | t) with a uniform prior over the table is the affordance p(T = 1 | o) normalised; with the
    network's own prior it is p(o | T = 1), which by Bayes' rule is p(T = 1 | o) p(o) / p(T = 1)."""
    demos = load_demos(MODELS)
    env = make_imitation_env("armar", demos=demos, seed=5)
    cands = env.candidates()
    table = TaskGraspSkill("armar", models_dir=MODELS, seed=0)
    database = TaskGraspSkill("armar", SkillConfig.for_hand("armar", object_prior="database"), models_dir=MODELS, seed=0)
    for task in ("handover", "pouring", "playing"):
        net = table.robot_models.networks[task]
        one = list(net.classes_).index(1)
        evs = [{"obcl": c.instance.object_class, "size": c.instance.size,
                "conv": np.array([c.instance.convexity]), "ecce": np.array([c.instance.eccentricity])} for c in cands]
        affords = np.array([net.posterior(net.target, ev)[one] for ev in evs])  # pyAgrum's posterior
        marginal = np.array([np.exp(net.log_joint(ev)) for ev in evs])  # p(o), T summed out
        got = table.select_object(cands, task)
        np.testing.assert_allclose(got.probabilities, affords / affords.sum(), rtol=1e-9)
        assert got.index == int(np.argmax(affords))
        bayes = affords * marginal
        np.testing.assert_allclose(database.select_object(cands, task).probabilities, bayes / bayes.sum(), rtol=1e-6)
    with pytest.raises(UnknownNameError, match="object prior"):
        TaskGraspSkill("armar", SkillConfig.for_hand("armar", object_prior="uniform"), models_dir=MODELS)
    env.close()


@pytest.mark.parametrize("robot", ["sdh", "armar"])
def test_each_hand_aims_at_its_default_face_points(robot):
    """The SDH's planner also aims at points 0.85 of the way from the mug's side faces' centres to their ends along
    its height (`SkillConfig.for_hand`: grasps by the upturned mug's base), the Armar-like hand's at the face centres alone,
    and face_points=(0,) gives the SDH the centres alone: the aim heights against the mug's boxes."""
    env = make_imitation_env(robot, demos=load_demos(MODELS), seed=5)
    env.reset()
    mug = next(c for c in env.candidates() if c.instance.object_class == "mug")
    centres, ends = [], []  # aim heights (object z) of face centres, and of the points towards a side face's ends
    for b in mug.instance.boxes:
        R = b.rotation()
        up = int(np.argmax(np.abs(R[2, :])))  # the box axis nearest the mug's height axis
        for axis in range(3):
            for sign in (1.0, -1.0):
                z = b.center[2] + sign * b.half_sizes[axis] * R[2, axis]
                centres.append(z)
                if axis != up and b.half_sizes[up] >= 0.03:
                    ends += [z + 0.85 * b.half_sizes[up] * R[2, up], z - 0.85 * b.half_sizes[up] * R[2, up]]
    assert ends and min(abs(e - c) for e in ends for c in centres) > 1e-3  # the two kinds of aim tell apart

    def aims_towards_ends(skill) -> int:
        face = [g.hypothesis for g in skill.rank_grasps(mug, "dish_washing") if g.hypothesis.source == "face"]
        z = np.array([h.target[2] for h in face])
        assert len(z) and np.all(np.abs(z[:, None] - np.array(centres + ends)[None, :]).min(axis=1) < 1e-9)
        return int((np.abs(z[:, None] - np.array(ends)[None, :]).min(axis=1) < 1e-9).sum())

    options = dict(rehearse=0, n_hypotheses=120)
    if robot == "sdh":
        assert aims_towards_ends(TaskGraspSkill(robot, SkillConfig.for_hand(robot, **options), models_dir=MODELS)) > 0
        assert aims_towards_ends(TaskGraspSkill(robot, SkillConfig.for_hand(robot, face_points=(0.0,), **options),
                                                models_dir=MODELS)) == 0
    else:
        assert aims_towards_ends(TaskGraspSkill(robot, SkillConfig.for_hand(robot, **options), models_dir=MODELS)) == 0
    env.close()


@pytest.mark.parametrize("robot", ["sdh", "armar"])
def test_each_hand_plans_for_its_default_decision(robot):
    """Both hands act on t* alone by default (`SkillConfig.for_hand`), and on the goal distribution with
    decision="bayes": the planned object's p(o) is the one `select_object` gives for that target, and not the
    other's."""
    from taskgrasp_skill.skill import GoalEstimate

    env = make_imitation_env(robot, demos=load_demos(MODELS), seed=5)
    env.reset()
    skill = TaskGraspSkill(robot, SkillConfig.for_hand(robot, rehearse=0, n_hypotheses=40, n_simulated=4),
                           models_dir=MODELS, seed=0)
    goal = GoalEstimate({"playing": 0.55, "handover": 0.45, "tool_use": 0.0, "pouring": 0.0, "dish_washing": 0.0},
                        "playing", {})
    cands = env.candidates()
    by_target = {"map": skill.select_object(cands, "playing").probabilities,
                 "bayes": skill.select_object(cands, goal).probabilities}
    assert np.abs(by_target["map"] - by_target["bayes"]).max() > 1e-3  # the two targets tell apart
    assert skill.config.decision == "map"
    for decision in ("map", "bayes"):
        chosen = {} if decision == "map" else {"decision": decision}
        planner = TaskGraspSkill(robot, SkillConfig.for_hand(robot, rehearse=0, n_hypotheses=40, n_simulated=4, **chosen),
                                 models_dir=MODELS, seed=0)
        plan = planner.plan_episode(env, goal)
        np.testing.assert_allclose(plan.object.probabilities, by_target[decision], rtol=1e-12)
    env.close()


def test_a_reseeded_skill_plans_alike_whatever_ran_before():
    demos = load_demos(MODELS)
    env = make_imitation_env("sdh", demos=demos, seed=5)
    sedan = next(c for c in env.candidates() if c.instance.object_class == "sedan")
    a, b = TaskGraspSkill("sdh", models_dir=MODELS, seed=0), TaskGraspSkill("sdh", models_dir=MODELS, seed=1)
    b.rank_grasps(sedan, "handover")  # b has drawn hypotheses before
    a.seed(7)
    b.seed(7)
    ra, rb = a.rank_grasps(sedan, "playing"), b.rank_grasps(sedan, "playing")
    # the same hypotheses reached, each with the same probability up to rounding (the networks' inference
    # caches, warmed by b's first call, may sum in another order, which reorders exact ties)
    pa = {(g.hypothesis, tuple(np.round(g.object_T_palm[:3, 3], 9))): g.probability for g in ra}
    pb = {(g.hypothesis, tuple(np.round(g.object_T_palm[:3, 3], 9))): g.probability for g in rb}
    assert pa.keys() == pb.keys() and len(pa) == len(ra)
    np.testing.assert_allclose([pa[k] for k in pa], [pb[k] for k in pa], rtol=1e-9, atol=1e-15)
    env.close()


def test_the_demonstration_reproduces_its_database_grasp():
    """The human in the scene grasps as the database trial did (palm pressed on while closing, grip locked), so
    BN^H sees the features it was trained on; checked against the trial redone in the object's own grasp world.
    Contacts are chaotic, so single grasps may differ: the typical (median) difference is what is asserted."""
    from taskgrasp_skill.envs.grasp_world import GraspWorld
    from taskgrasp_skill.hands import get_hand
    from taskgrasp_skill.trials import compute_features, volume_samples

    human = get_hand("human")
    skill = TaskGraspSkill("sdh")
    diffs = []
    for demo in load_demos(MODELS)[::20]:
        env = make_imitation_env("sdh", demos=[demo], seed=0)
        seen = skill.observe(env.demo_observation)
        env.close()
        obj, pre = demo.instance(), human.preshape(demo.preshape)
        w = GraspWorld(human, obj)
        w.set_fingers(np.asarray(pre.open))
        w.set_palm_pose(np.asarray(demo.object_T_palm_trigger))
        mujoco.mj_forward(w.model, w.data)
        w.grasp(np.asarray(pre.closed), advance=GraspWorld.squeeze_travel(w.palm_gap()))
        object_T_palm = np.linalg.inv(w.object_pose()) @ w.palm_pose()
        ref = compute_features(obj, human, w.hand_object_contacts(), object_T_palm,
                               np.asarray(demo.object_T_palm_trigger), w.finger_q(), volume_samples(obj))
        diffs.append((abs(seen["fvol"][0] - ref["fvol"][0]), np.linalg.norm(seen["coc"] - ref["coc"]),
                      abs(seen["radius"][0] - ref["radius"][0])))
    fvol, coc, radius = np.median(np.array(diffs), axis=0)
    # without the squeeze the medians are about 0.06, 0.016 m and 0.007 m
    assert fvol < 0.035 and coc < 0.013 and radius < 0.004, (fvol, coc, radius)


def test_fresh_hypotheses_are_drawn_only_while_none_holds(monkeypatch):
    """No simulated grasp holds: every allowed draw is tried and the grasp chosen is still the one the arm reaches.
    One holds: a single draw is enough."""
    from taskgrasp_skill.skill import check as check_module

    env = make_imitation_env("sdh", seed=5, demos=[])
    sedan = next(c for c in env.candidates() if c.instance.object_class == "sedan")
    sk = TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", n_hypotheses=40, n_simulated=2), models_dir=MODELS)
    draws = []
    real_rank = check_module.rank_grasps

    def counting_rank(*args):
        draws.append(1)
        return real_rank(*args)

    monkeypatch.setattr(check_module, "rank_grasps", counting_rank)
    for holds, n_draws in ((False, sk.config.hypothesis_batches), (True, 1)):
        def fake_simulate(self, sim, samples, candidate, g, weights, holds=holds):
            return {"stable": holds, "affordance": 0.5, "quality": 0.0}

        monkeypatch.setattr(GraspCheck, "simulate", fake_simulate)
        draws.clear()
        ranked, best = sk.select_grasp(sedan, "handover", env)
        assert len(draws) == n_draws
        assert best is not None and best.feasible and best.stable == holds
        assert sum(g.feasible for g in ranked) >= 1
    env.close()


def test_the_chosen_grasp_is_the_most_robust_of_the_near_best_affordances(monkeypatch):
    """Stable grasps within AFFORDANCE_TIE of the best affordance tie; robustness, then log p(o, a, c, T = 1)
    decide; checked against a brute-force pick over what was simulated."""
    env = make_imitation_env("sdh", seed=5, demos=[])
    sedan = next(c for c in env.candidates() if c.instance.object_class == "sedan")
    rng = np.random.default_rng(3)
    simulated = []

    def fake_simulate(self, sim, samples, candidate, g, weights):
        found = {"stable": bool(rng.random() < 0.7), "affordance": float(rng.choice([0.9, 0.93, 0.96, 0.5])),
                 "quality": float(rng.choice([0.5, 1.0])), "full_log_score": float(rng.normal(30.0, 5.0))}
        simulated.append(dataclasses.replace(g, **found))
        return found

    monkeypatch.setattr(GraspCheck, "simulate", fake_simulate)
    sk = TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", n_hypotheses=60, n_simulated=8), models_dir=MODELS)
    for _ in range(3):
        simulated.clear()
        _, best = sk.select_grasp(sedan, "playing", env)
        stable = [g for g in simulated if g.stable]
        assert stable, "the fake simulation made nothing stable"
        near = [g for g in stable if g.affordance >= max(s.affordance for s in stable) - sk.config.affordance_tie]
        expected = sorted(near, key=lambda g: (g.quality, g.full_log_score))[-1]
        assert best.object_T_palm is expected.object_T_palm and best.affordance == expected.affordance
    env.close()


def test_the_affording_count_is_the_tutors_verdict_on_the_simulated_grasps():
    """`affording_simulated` counts the stable simulated grasps the tutor accepts for the true task, and
    `chosen_affording` is its verdict on the executed one: each grasp closed again from scratch in the
    object's own grasp world, its record built from that physics."""
    from taskgrasp_skill.envs.grasp_world import GraspWorld
    from taskgrasp_skill.trials import GraspRecord, compute_features, volume_samples
    from taskgrasp_skill.tutor import Tutor

    skill = TaskGraspSkill("sdh", models_dir=MODELS, seed=1)
    tutor = Tutor(noise=None)
    counts, chosen = [], []
    for seed in (1000, 1031):  # a hammer for tool use, a mug for pouring
        env = make_imitation_env("sdh", demos=load_demos(MODELS), seed=seed)
        skill.seed(seed)
        out = run_episode(env, skill, seed)
        cand = skill.plan.object.candidate  # as planned: after the lift its supports lie elsewhere
        assert cand.name == out.chosen_object
        obj, samples = cand.instance, volume_samples(cand.instance)
        world = GraspWorld(skill.hand, obj, supports=cand.supports, rest=cand.rest)
        expected, verdicts = 0, {}
        for g in skill.plan.grasps:
            if g.simulated is None or not g.stable:
                continue
            pre = skill.hand.preshape(g.hypothesis.preshape)
            world.reset()
            world.set_fingers(np.asarray(pre.open))
            world.set_palm_pose(world.world_T_object @ g.object_T_palm)
            world.grasp(np.asarray(pre.closed), advance=g.advance)
            object_T_world = np.linalg.inv(world.object_pose())
            tips = world.fingertips()
            contacts = world.hand_object_contacts()
            rec = GraspRecord("sdh", 0, obj.object_class, obj.seed, dict(obj.params), g.hypothesis.to_dict(),
                              "stable", contacts=contacts, object_T_palm=object_T_world @ world.palm_pose(),
                              object_T_palm_trigger=g.object_T_palm,
                              fingertips=(object_T_world @ np.c_[tips, np.ones(len(tips))].T).T[:, :3])
            rec.features = compute_features(obj, skill.hand, contacts, rec.object_T_palm, g.object_T_palm,
                                            world.finger_q(), samples)
            # the extra features the robot networks score, from the same close's contacts and fingertips
            pts = np.array([c.pos for c in contacts])
            z = np.r_[pts[:, 2], rec.fingertips[:, 2]]
            np.testing.assert_allclose(g.features["rcoc"], pts.mean(axis=0) / obj.size, atol=1e-9)
            np.testing.assert_allclose(g.features["zspan"], np.array([z.min(), z.max()]) / (obj.size[2] / 2),
                                       atol=1e-9)
            np.testing.assert_allclose(g.features["wreach"], [np.abs(pts[:, 1]).max() / (obj.size[1] / 2)],
                                       atol=1e-9)
            verdicts[id(g)] = bool(tutor(rec)[out.true_task])
            expected += verdicts[id(g)]
        assert out.affording_simulated == expected
        # the chosen grasp is one of the simulated ones; one that did not hold would count as not affording
        assert out.chosen_affording == verdicts.get(id(skill.plan.grasp), False)
        counts.append(expected)
        chosen.append(out.chosen_affording)
        env.close()
    assert max(counts) > 0  # the check saw grasps the tutor accepts, not only zeros
    assert any(chosen)  # and a chosen one among them


def test_the_summary_splits_task_success_into_availability_choice_and_execution():
    """Task success = (an affording grasp was simulated) x (one was chosen) x (success then), plus the
    successes no simulated grasp foresaw; counted by hand here."""
    from taskgrasp_skill.loop import EpisodeOutcome, summarize

    def outcome(available: int, success: bool, chosen: bool | None = False) -> EpisodeOutcome:
        return EpisodeOutcome(0, "sdh", "pouring", "mug", "pouring", 0.9, {"pouring": 0.9}, "mug0", "mug", 0.9,
                              0.5, True, success, 0.1, success, success, seconds={"total": 1.0},
                              affording_simulated=available, chosen_affording=chosen)

    s = summarize([outcome(2, True, True), outcome(3, False, True), outcome(1, False), outcome(0, False),
                   outcome(-1, False, None), outcome(0, True)])
    assert s["affording_available"] == pytest.approx(3 / 6)
    assert s["success_when_available"] == pytest.approx(1 / 3)
    assert s["chosen_when_available"] == pytest.approx(2 / 3)  # of the three with an affording grasp
    assert s["success_when_chosen"] == pytest.approx(1 / 2)  # the second was executed off its simulation
    assert s["task_success"] == pytest.approx(2 / 6)


def test_rate_intervals_are_wilson_score_intervals():
    """The 95% intervals beside the rates, against the Wilson score formula written out here."""
    from taskgrasp_skill.loop import EpisodeOutcome, rate_interval, summarize

    z = 1.959963984540054  # the standard normal's 97.5% quantile
    for k, n in ((77, 100), (0, 100), (100, 100), (211, 300), (3, 7)):
        p = k / n
        centre = (p + z * z / (2 * n)) / (1 + z * z / n)
        half = z / (1 + z * z / n) * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
        assert rate_interval(k, n) == pytest.approx((centre - half, centre + half), abs=1e-9)
    outcomes = [EpisodeOutcome(i, "sdh", "pouring", "mug", "pouring" if i % 4 else "handover", 0.9, {}, "mug0",
                               "mug", 0.9, 0.5, True, True, 0.1, True, i % 2 == 0, seconds={"total": 1.0})
                for i in range(20)]
    s = summarize(outcomes)
    assert s["task_success_interval"] == pytest.approx(rate_interval(10, 20))
    assert s["goal_accuracy_interval"] == pytest.approx(rate_interval(15, 20))


def test_the_checks_palm_advance_can_be_capped():
    """`check_advance` caps how far the simulated check's palm moves while the fingers close: measured on the
    palm's final pose in the object's frame, on a grasp whose closes shove the mug neither way (a shove moves
    the object's frame too)."""
    from taskgrasp_skill.envs.grasp_world import GraspWorld
    from taskgrasp_skill.envs.transforms import invert
    from taskgrasp_skill.trials import volume_samples

    skill = TaskGraspSkill("sdh", models_dir=MODELS, seed=1)
    env = make_imitation_env("sdh", demos=load_demos(MODELS), seed=1038)
    skill.seed(1038)
    env.reset()
    skill.observe(env.demo_observation)
    plan = skill.plan_episode(env, skill.infer_goal())
    cand = plan.object.candidate
    measured = []
    for g in [g for g in plan.grasps if g.simulated is not None and g.advance > 0.02]:
        travelled, shoved = {}, False
        for cap in (math.inf, 0.0):
            checker = GraspCheck(skill.hand, skill.arm, skill.scorer, dataclasses.replace(skill.config, check_advance=cap))
            world = GraspWorld(skill.hand, cand.instance, supports=cand.supports, rest=cand.rest)
            found = checker.simulate(world, volume_samples(cand.instance), cand, g, {plan.goal.task: 1.0})
            # along the approach (+z of the palm), from where the close started to where it ended
            settled = found.get("simulated", g.simulated)
            travelled[cap] = float(invert(g.object_T_palm)[2, 3] - invert(settled.object_T_palm)[2, 3])
            shoved |= found.get("reason", "").startswith("shoves")
        if not shoved:
            measured.append(travelled)
    env.close()
    assert measured
    assert all(t[0.0] < 0.006 for t in measured), measured  # capped at zero: the palm stays within 6 mm
    # uncapped, it advances by the gap to the object (up to 3 cm), so in some close by more than a centimetre
    assert max(t[math.inf] for t in measured) > 0.012, measured


def _physics_state(env) -> np.ndarray:
    m, d = env.sim.model._model, env.sim.data._data
    spec = mujoco.mjtState.mjSTATE_INTEGRATION
    state = np.empty(mujoco.mj_stateSize(m, spec))
    mujoco.mj_getState(m, d, state, spec)
    return state


def test_a_rehearsal_leaves_the_episode_as_it_was():
    """Whatever the robot does inside `rehearsal`, the physics comes out bit for bit as it went in, and the
    episode then runs exactly as in a twin env (same seed) in which nothing was rehearsed."""
    demos = load_demos(MODELS)
    env, twin = (make_imitation_env("sdh", demos=demos, seed=9)
                 for _ in range(2))
    for e in (env, twin):
        e.reset()
    np.testing.assert_array_equal(_physics_state(env), _physics_state(twin))
    before, steps = _physics_state(env), env.timestep
    q_home, f_open = env.arm_q(), env.finger_q()
    with env.rehearsal():
        env.place_robot(q_home + 0.3, f_open + 0.2)
        for _ in range(10):
            env.rehearse_step(np.concatenate([q_home - 0.2, np.ones(len(f_open))]))
        assert np.abs(env.arm_q() - q_home).max() > 0.1  # the robot did move in there
    np.testing.assert_array_equal(_physics_state(env), before)
    assert env.timestep == steps
    action = np.concatenate([q_home + 0.1, -np.ones(len(f_open))])
    for _ in range(5):
        env.step(action)
        twin.step(action)
    np.testing.assert_array_equal(_physics_state(env), _physics_state(twin))
    env.close()
    twin.close()


@pytest.mark.parametrize("hand", ["sdh", "armar"])
def test_the_substeps_shortcut_is_robosuites_step_bit_for_bit(hand):
    """The later substeps' own arm torques (`fast_substeps`, in `step` and `rehearse_step`) give the physics
    robosuite's controllers give at every substep: three twin envs, one stepped by robosuite's own code
    (`fast_substeps=False`), one by `step`, one by `rehearse_step`, under a moving arm and closing fingers, and
    again after a reset (which rebuilds the sim and the controllers the shortcut reads)."""
    demos = load_demos(MODELS)
    ref, env, twin = (make_imitation_env(hand, demos=demos, seed=9)
                      for _ in range(3))
    ref.fast_substeps = False
    for _ in range(2):
        for e in (ref, env, twin):
            e.reset()
        assert env._substep_control() is not None  # the shortcut is what runs below
        q_home, f_open = env.arm_q(), env.finger_q()
        for k in range(12):
            action = np.concatenate([q_home + 0.04 * k * np.sin(np.arange(len(q_home)) + k),
                                     np.full(len(f_open), 1.0 if k > 5 else -1.0)])
            obs_ref, *_ = ref.step(action)
            obs, *_ = env.step(action)
            twin.rehearse_step(action)
            assert obs.keys() == obs_ref.keys()
            for key in obs:  # an agent sees the same observations
                np.testing.assert_array_equal(obs[key], obs_ref[key])
            np.testing.assert_array_equal(_physics_state(env), _physics_state(ref))
            np.testing.assert_array_equal(_physics_state(twin), _physics_state(ref))
        assert ref._later is None and env._later is not None  # each ran the path it was meant to
        assert np.abs(env.arm_q() - q_home).max() > 0.05
    for e in (ref, env, twin):
        e.close()


@pytest.mark.parametrize("pool, more", [("stable", 0), ("closed", 0), ("closed", 5)])
def test_the_rehearsed_choice_follows_the_rule_on_what_the_robot_did(monkeypatch, pool, more):
    """The check's choice and the next rehearse - 1 grasps of the pool (stable in the check, or every one it
    closed) by affordance are tried, then up to `rehearse_more` further ones, REHEARSAL_BLOCK at a time, while
    none the robot held reaches REHEARSAL_CONFIDENT; among those the robot held, the highest rehearsed
    affordance wins (ties by robustness, then log p); none held: the check's choice. Checked against a
    brute-force pick over fake rehearsals."""
    from taskgrasp_skill.skill import GraspChoice, Reach, Rehearsal

    rng = np.random.default_rng(4)
    sk = TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", rehearse=3, rehearse_pool=pool, rehearse_more=more),
                        models_dir=MODELS)
    tie = sk.config.affordance_tie
    tried, outcome = [], {}  # the grasps rehearsed in order; what each rehearsal found, by its pose's identity

    def fake_rehearse(self, world, candidate, g, weights, samples):
        held = bool(rng.random() < 0.6)
        r = Rehearsal(held, 0.1 if held else 0.0, float(rng.choice([0.9, 0.93, 0.5, 0.49, 0.3])) if held else None,
                      float(rng.normal(30.0, 5.0)) if held else None)
        tried.append(g)
        outcome[id(g.object_T_palm)] = r
        return r

    blocked = set()  # poses of grasps whose way to the pregrasp pushes something, drawn per trial
    monkeypatch.setattr(Rehearser, "rehearse", fake_rehearse)
    monkeypatch.setattr(Rehearser, "transit_clear", lambda self, world, candidate, g: id(g.object_T_palm) not in blocked)
    env = make_imitation_env("sdh", seed=5, demos=[])
    cand = env.candidates()[0]
    extended = 0  # trials in which no early rehearsal was confident, so more were tried
    for trial in range(20):
        ranked = [GraspChoice(None, np.eye(4), 0.0, 0.0,
                              reach=Reach(np.zeros(7), np.zeros(7), ()) if rng.random() < 0.8 else None,
                              stable=bool(rng.random() < 0.7), affordance=float(rng.choice([0.9, 0.92, 0.6, 0.3])),
                              quality=float(rng.choice([0.5, 1.0])), full_log_score=float(rng.normal(30, 5)),
                              features={"obcl": "mug"} if rng.random() < 0.7 else None)  # None: closed on nothing
                  for _ in range(14)]
        chosen = ranked[int(rng.integers(6))]
        blocked = {id(g.object_T_palm) for g in ranked if rng.random() < 0.3}
        tried.clear()
        out, best = sk.rehearser.choose(env, cand, ranked, chosen, "handover")
        assert [g.object_T_palm for g in out] == [g.object_T_palm for g in ranked]
        # the check's order, by brute force: its near-best (within the tie window) most robust, then most
        # typical first, then the rest by affordance
        stable = [g for g in ranked if g.feasible and g is not chosen
                  and (g.stable or pool == "closed" and g.features is not None)]
        if stable:
            top = max(g.affordance for g in stable)
            key = lambda g: (g.affordance < top - tie,  # noqa: E731
                             (-g.quality, -g.full_log_score) if g.affordance >= top - tie else (-g.affordance, 0.0))
            stable.sort(key=key)
        expected, rest = [chosen] + stable[:2], stable[2:2 + more]
        seen = lambda g: outcome[id(g.object_T_palm)]  # noqa: E731
        while rest and not any(seen(g).held and seen(g).affordance >= 0.5 for g in expected):
            expected, rest = expected + rest[:4], rest[4:]
        assert [g.object_T_palm for g in tried] == [g.object_T_palm for g in expected]
        extended += len(tried) > 3
        held = [g for g in tried if seen(g).held]
        if not held:
            assert best.object_T_palm is chosen.object_T_palm and best.rehearsed is seen(chosen)
            continue
        # the rule on the rehearsed values, brute force: near-best most robust, then most typical, then
        # the rest by affordance; the first whose way there is clear, else the rule's first
        top = max(seen(g).affordance for g in held)
        key = lambda g: (seen(g).affordance < top - tie,  # noqa: E731
                         (-g.quality, -seen(g).full_log_score) if seen(g).affordance >= top - tie
                         else (-seen(g).affordance, 0.0))
        order = sorted(held, key=key)
        clear = [g for g in order if id(g.object_T_palm) not in blocked]
        assert best.object_T_palm is (clear[0] if clear else order[0]).object_T_palm
        assert best.rehearsed.transit_clear is bool(clear)
    assert (extended > 0) == (more > 0)
    env.close()


def test_planning_spread_over_workers_is_the_serial_plan(monkeypatch):
    """With plan_workers=2 the simulated closes and the rehearsals run partly in a forked copy of the process;
    every grasp comes out as planned serially (the same checks, verdicts and rehearsals), the same grasp is
    chosen, and the episode's physics after planning is the serial one bit for bit."""
    import os

    from taskgrasp_skill.skill import rehearsal as rehearsal_module

    real_fork_map, pids = rehearsal_module.fork_map, set()

    def fork_map_where(fn, items, workers):  # which process rehearsed each grasp, carried back with the result
        out = real_fork_map(lambda item: (os.getpid(), fn(item)), items, workers)
        pids.update(pid for pid, _ in out)
        return [r for _, r in out]

    monkeypatch.setattr(rehearsal_module, "fork_map", fork_map_where)
    demos = load_demos(MODELS)
    plans, states = {}, {}
    for workers in (1, 2):
        pids.clear()
        env = make_imitation_env("sdh", demos=demos, seed=11)
        env.reset()
        skill = TaskGraspSkill("sdh", SkillConfig.for_hand("sdh", n_hypotheses=120, n_simulated=8, rehearse=4,
                                                           plan_workers=workers), models_dir=MODELS, seed=3)
        skill.observe(env.demo_observation)
        plans[workers] = skill.plan_episode(env)
        states[workers] = _physics_state(env)
        env.close()
    serial, parallel = plans[1], plans[2]
    assert parallel.grasp is not None and len(serial.grasps) == len(parallel.grasps)
    assert os.getpid() in pids and len(pids) == 2  # the parallel plan rehearsed here and in a child
    for a, b in zip(serial.grasps, parallel.grasps):
        assert (a.reason, a.feasible, a.stable, a.quality) == (b.reason, b.feasible, b.stable, b.quality)
        np.testing.assert_array_equal(a.object_T_palm, b.object_T_palm)
        if a.feasible:
            np.testing.assert_array_equal(a.q_grasp, b.q_grasp)
        # the networks' sums may round in another order between two skills (test above): 1e-9
        assert (a.affordance is None) == (b.affordance is None)
        if a.affordance is not None:
            np.testing.assert_allclose(a.affordance, b.affordance, rtol=1e-9)
        assert (a.rehearsed is None) == (b.rehearsed is None)
        if a.rehearsed is not None:
            assert (a.rehearsed.held, a.rehearsed.lifted) == (b.rehearsed.held, b.rehearsed.lifted)
    assert serial.grasps.index(serial.grasp) == parallel.grasps.index(parallel.grasp)
    np.testing.assert_array_equal(states[1], states[2])


@pytest.mark.parametrize("obstacle", [False, True])
def test_the_way_to_the_pregrasp_is_driven_before_the_choice(obstacle):
    """`Rehearser.transit_clear` drives the arm to a grasp's pregrasp pose as the episode will and tells whether any
    object moved; against a twin env in which that motion is executed for real with robosuite's step. With
    another object put where the arm passes halfway (gravity off, so only the arm can move it), it must."""
    from taskgrasp_skill.skill import GoalEstimate

    demos = load_demos(MODELS)
    env, twin = (make_imitation_env("armar", demos=demos, seed=5)
                 for _ in range(2))
    skill = TaskGraspSkill("armar", SkillConfig.for_hand("armar", rehearse=0, n_hypotheses=40, n_simulated=4),
                           models_dir=MODELS, seed=0)
    goal = GoalEstimate({"handover": 1.0}, "handover", {})
    for e in (env, twin):
        e.reset()
        e.sim.model._model.opt.gravity[:] = 0.0
    plan = skill.plan_episode(env, goal)
    g, cand = plan.grasp, plan.object.candidate
    assert g is not None
    others = [c for c in env.candidates() if c.body != cand.body]
    if obstacle:  # another object's centre where the palm passes along the joint interpolation, touching nothing yet
        m, d = env.sim.model._model, env.sim.data._data
        q0 = env.arm_q()
        for frac, other in ((f, o) for f in (0.5, 0.6, 0.4, 0.7, 0.3, 0.8) for o in others):
            with env.rehearsal():
                env.place_robot((1 - frac) * q0 + frac * g.q_pregrasp, env.finger_q())
                spot = env.robot_palm_pose()[:3, 3].copy()
            adr = m.jnt_qposadr[m.body_jntadr[other.body]]
            saved = d.qpos[adr:adr + 3].copy()
            d.qpos[adr:adr + 3] = spot
            mujoco.mj_forward(m, d)
            if not any(other.body in (m.geom_bodyid[c.geom1], m.geom_bodyid[c.geom2]) for c in d.contact[:d.ncon]):
                break
            d.qpos[adr:adr + 3] = saved
            mujoco.mj_forward(m, d)
        else:
            pytest.fail("no free spot on the way for an obstacle")
        m, d = twin.sim.model._model, twin.sim.data._data
        d.qpos[adr:adr + 3] = spot
        mujoco.mj_forward(m, d)
        others = [other]
        with env.rehearsal():  # left alone, it floats where it was put: only the arm can push it
            hold = np.concatenate([env.arm_q(), skill.finger_command(env.finger_q())])
            for _ in range(skill.plan.waypoints[0].steps):
                env.rehearse_step(hold)
            assert np.linalg.norm(env.body_pose(others[0].body)[:3, 3] - spot) < 1e-4
    before = _physics_state(env)
    clear = skill.rehearser.transit_clear(env, cand, g)
    np.testing.assert_array_equal(_physics_state(env), before)  # tried, then undone

    executor = PlanExecutor(skill.hand, skill.plan.waypoints[:1])  # executed for real in the twin: the way there
    start = [twin.body_pose(c.body)[:3, 3].copy() for c in twin.candidates()]
    while not executor.done:
        twin.step(executor.act(twin))
    moved = max(np.linalg.norm(twin.body_pose(c.body)[:3, 3] - p) for c, p in zip(twin.candidates(), start))
    assert clear == (moved <= skill.config.max_transit_push)
    assert clear is not obstacle  # the way is clear as planned, and the object put in it is pushed
    env.close()
    twin.close()
