"""Practice: episodes on training seeds in which the robot executes many of its own grasps and records each.

A practice episode is an imitation episode whose teacher names the task: the human demonstrates, the skill
serves the demonstrated task (not an inferred one, so every task is practised as often as it is shown),
chooses the object with BN^R, ranks and checks its hypotheses, and then executes, one after the other and
each undone, its first `tries` reachable hypotheses that the check closed (`PracticePolicy`), in ranking
order: approach, close, lift and hold with the arm, as a real episode does. Each becomes a row of the
experience table (`practice.experience`): what the skill perceived before acting, what the arm did, and
the tutor's verdict on every task for the grasp as executed. Seeds come from `PRACTICE_SEEDS`, disjoint from
the benchmark's splits.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
from tqdm import tqdm

from taskgrasp_skill.benchmark.protocol import PRACTICE_SEEDS
from taskgrasp_skill.envs.factory import make_imitation_env
from taskgrasp_skill.envs.scene import SCENES, SceneConfig, scene_named
from taskgrasp_skill.episode_jobs import EXECUTORS, run_jobs, worker_state
from taskgrasp_skill.exceptions import InvalidInputError, check_name
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.hands import ROBOT_HAND_NAMES, HandSpec
from taskgrasp_skill.io import check_output_dir
from taskgrasp_skill.loop.judge import tutor_labels
from taskgrasp_skill.model_files import DEMOS, MANIFEST, check_models_dir, default_models_dir, read_demos
from taskgrasp_skill.parallel import fork_map
from taskgrasp_skill.practice.experience import FORMAT, VERSION, episode_file, write_episode, write_settings
from taskgrasp_skill.skill import (Candidate, GoalEstimate, GraspChoice, PolicyInput, PolicySkill, Rehearsal,
                                   TaskGraspSkill)
from taskgrasp_skill.trials import volume_samples

DEFAULT_TRIES = 8  # grasps executed per episode: the rehearsal's default, so practice costs about an episode's


def _offsets(planned: np.ndarray, executed: np.ndarray) -> tuple[float, float, float]:
    """(short, offset, turn): the executed palm's lag along the planned approach (m), distance (m), angle (deg)."""
    delta = planned[:3, 3] - executed[:3, 3]
    cos = (np.trace(planned[:3, :3].T @ executed[:3, :3]) - 1.0) / 2.0
    turn = float(np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))))
    return float(delta @ planned[:3, 2]), float(np.linalg.norm(delta)), turn


class PracticePolicy:
    """Executes (in the world's twin, each undone) the first `tries` reachable, closed hypotheses; keeps the rows.

    As a grasp policy it returns the check's choice, so an episode planned with it is executed as "bn" would.
    """

    def __init__(self, tries: int = DEFAULT_TRIES):
        if isinstance(tries, bool) or not isinstance(tries, int) or tries < 1:
            raise InvalidInputError(f"tries must be a positive whole number; got {tries!r}")
        self.tries = tries
        self.rows: list[dict] = []

    def __call__(self, skill: PolicySkill, given: PolicyInput) -> tuple[list[GraspChoice], GraspChoice | None]:
        rehearser, candidate = skill.rehearser, given.object.candidate
        weights, samples = rehearser.scorer.task_weights(given.target), volume_samples(candidate.instance)
        ranked = list(given.grasps)
        chosen = [(k, g) for k, g in enumerate(ranked) if g.feasible and g.features is not None][: self.tries]
        # each try starts from the episode's state and undoes itself: they run in parallel
        tried = fork_map(lambda kg: rehearser.rehearse(given.world, candidate, kg[1], weights, samples), chosen,
                         skill.config.plan_workers)
        for (k, g), r in zip(chosen, tried):
            self.rows.append(self._row(rehearser.hand, candidate, g, r, k, given.goal.task))
        return ranked, given.check_choice

    @staticmethod
    def _row(hand: HandSpec, candidate: Candidate, g: GraspChoice, r: Rehearsal, rank: int, task: str) -> dict:
        """One executed grasp as an experience row (see `practice.experience`)."""
        inst = candidate.instance
        labels = tutor_labels(hand, candidate, g, r.grasp)
        planned = g.simulated.object_T_palm if g.simulated is not None else g.object_T_palm
        offsets = (np.nan, np.nan, np.nan) if r.grasp is None else _offsets(np.asarray(planned),
                                                                           np.asarray(r.grasp.object_T_palm))
        row = {"hand": hand.name, "task": task, "rank": rank, "object_class": inst.object_class,
               "object_seed": int(inst.seed), "object_params": json.dumps(dict(inst.params), sort_keys=True,
                                                                          default=float),
               "hypothesis": json.dumps(g.hypothesis.to_dict(), sort_keys=True), "sim_stable": bool(g.stable),
               "sim_quality": float(g.quality), "held": bool(r.held), "lifted": float(r.lifted),
               "short": offsets[0], "palm_offset": offsets[1], "palm_turn": offsets[2]}
        row |= dict(g.features)
        row |= {f"task_{t}": None if labels is None else bool(labels[t]) for t in TASKS}
        return row


def practice_episode(robot: str, seed: int, skill: TaskGraspSkill, demos: list, tries: int,
                     scene: SceneConfig = SceneConfig()) -> list[dict]:
    """The experience rows of one practice episode (the skill is reseeded by `seed`; its policy is replaced)."""
    env = make_imitation_env(robot, seed=seed, demos=demos, scene=scene)
    try:
        env.reset()
        task = env.demo.task
        policy = PracticePolicy(tries)
        skill.policy = policy
        skill.seed(seed)
        skill.plan_episode(env, GoalEstimate({t: float(t == task) for t in TASKS}, task, {}))
    finally:
        env.close()
    return [r | {"seed": int(seed)} for r in policy.rows]


def _practice_job(job: tuple) -> dict:
    """One practice episode in a worker: its rows."""
    robot, seed, tries = job
    state = worker_state()
    if robot not in state["skills"]:
        state["skills"][robot] = TaskGraspSkill(robot, models_dir=state["models"])
    rows = practice_episode(robot, seed, state["skills"][robot], state["demos"], tries,
                            scene_named(state["context"]["scene"]))
    return {"rows": rows}


def practice_settings(robot: str, models: str, demos: str, tries: int, scene: str) -> dict:
    """What a practice run's rows depend on (a rerun with other settings is refused)."""
    manifest = Path(models) / MANIFEST
    return {"format": FORMAT, "version": VERSION, "hand": robot, "tries": tries, "scene": scene,
            "demos": Path(demos).name,
            "demos_sha256": hashlib.sha256(Path(demos).read_bytes()).hexdigest(),
            "models_sha256": hashlib.sha256(manifest.read_bytes()).hexdigest() if manifest.exists() else ""}


def run_practice(out_dir: str | Path, robots: tuple[str, ...], episodes: int, models_dir: str | Path | None = None,
                 workers: int = 1, executor: str = "process", tries: int = DEFAULT_TRIES,
                 progress: bool = True, scene: str = "staged") -> dict[str, int]:
    """Run the practice episodes of `robots` not yet in `out_dir` (the first `episodes` practice seeds).

    `scene` names the table (`envs.SCENES`); the rows depend on it, on `tries`, the models and the
    demonstrations, and a folder holding practice made with others is refused.

    Returns:
        Per hand, the number of grasps its experience now holds from these episodes.

    Raises:
        InvalidInputError: a bad count, folder or executor, or a folder holding practice of other settings.
        UnknownNameError: an unknown robot hand.
    """
    check_name("executor", executor, EXECUTORS)
    check_name("scene", scene, SCENES)
    for r in robots:
        check_name("robot hand", r, ROBOT_HAND_NAMES)
    if isinstance(episodes, bool) or not isinstance(episodes, int) or not 1 <= episodes <= len(PRACTICE_SEEDS):
        raise InvalidInputError(f"episodes must be a whole number from 1 to {len(PRACTICE_SEEDS)}; got {episodes!r}")
    PracticePolicy(tries)  # a bad count is refused before anything runs
    out = check_output_dir(out_dir, "--out")
    models = str(check_models_dir(models_dir if models_dir is not None else default_models_dir()))
    demos = str(Path(models) / DEMOS)
    read_demos(demos)
    settings = {r: practice_settings(r, models, demos, tries, scene) for r in robots}
    for r in robots:
        write_settings(out, r, settings[r])
    jobs = [(r, s, tries) for r in robots for s in PRACTICE_SEEDS[:episodes]]
    todo = [j for j in jobs if not episode_file(out, j[0], j[1]).exists()]
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="practice", unit="episode", disable=not progress)
    counts = dict.fromkeys(robots, 0)

    def keep(job: tuple, result: dict) -> None:
        write_episode(out, job[0], job[1], result["rows"], settings[job[0]])
        counts[job[0]] += len(result["rows"])
        bar.set_postfix_str(f"{job[0]} seed {job[1]}: {len(result['rows'])} grasps", refresh=False)
        bar.update(1)

    run_jobs(todo, models, demos, workers, keep, _practice_job, executor, {"scene": scene})
    bar.close()
    return counts
