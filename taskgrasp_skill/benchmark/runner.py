"""Running a benchmark: every (hand, policy, seed) episode once, resumably, over worker processes or Ray tasks.

Each finished episode is written at once, atomically, to `OUT/episodes/<hand>/<policy>/<seed>.json`; a
rerun of the same command runs only the episodes whose file is missing, so a killed run loses at most the
episodes in flight and repeats none. The run's settings are kept in `OUT/settings.json`, and a rerun with
another split, models folder or demonstrations is refused. An episode depends on its job alone (the skill
is reseeded per episode), so the process and Ray executors, and any worker count, give the same outcomes.

The demonstrations are the split's: `dev` draws from the models' `demos_dev.json` and `test` from
`demos_test.json`, human trials past the training database drawn by one rule (see `benchmark.demos`).
"""

from __future__ import annotations

import hashlib
import json
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from taskgrasp_skill.benchmark.policies import benchmark_policy
from taskgrasp_skill.benchmark.protocol import DEMO_FILES, BenchmarkConfig
from taskgrasp_skill.envs.factory import make_imitation_env
from taskgrasp_skill.envs.scene import scene_named
from taskgrasp_skill.episode_jobs import EXECUTORS, run_jobs, worker_state
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, check_name
from taskgrasp_skill.io import atomic_write_text, check_output_dir
from taskgrasp_skill.loop import run_episode
from taskgrasp_skill.model_files import check_models_dir, default_models_dir, load_demos, read_demos
from taskgrasp_skill.skill import TaskGraspSkill

PROBE_STEPS = 200  # env steps at rest on a fixed scene: the machine's speed, timed in the same run
PROBE_SEED = 1_000
SETTINGS = "settings.json"
Job = tuple[str, str, int]  # (robot hand, policy, seed)


def policy_slug(policy: str) -> str:
    """A folder name for a policy: built-in names as they are, a `module:callable` by a short hash too."""
    if ":" not in policy:
        return policy
    return policy.replace(":", "_").replace(".", "_")[:40] + "-" + hashlib.sha1(policy.encode()).hexdigest()[:8]


def episode_path(out: Path, job: Job) -> Path:
    """Where one episode's outcome is written."""
    robot, policy, seed = job
    return out / "episodes" / robot / policy_slug(policy) / f"{seed}.json"


def demos_file(models_dir: str | Path, split: str) -> Path:
    """The demonstrations a split's episodes draw from, in a models folder."""
    check_name("split", split, DEMO_FILES)
    return Path(models_dir) / DEMO_FILES[split]


def _episode(job: Job) -> dict:
    """One episode in a worker: its outcome as plain data, with the policy, the seed and the wall time."""
    robot, policy, seed = job
    state = worker_state()
    skills = state["skills"]
    if (robot, policy) not in skills:
        skills[robot, policy] = TaskGraspSkill(robot, models_dir=state["models"],
                                               policy=benchmark_policy(policy, state["models"]))
    skill = skills[robot, policy]
    t0 = time.perf_counter()
    env = make_imitation_env(robot, seed=seed, demos=state["demos"], scene=scene_named(state["context"]["scene"]))
    skill.seed(seed)  # the plan depends on the seed alone, not on which worker ran what before
    out = run_episode(env, skill, seed).to_dict()
    env.close()
    return out | {"policy": policy, "seed": seed, "wall_seconds": time.perf_counter() - t0}


def machine_probe(models: str | Path, steps: int = PROBE_STEPS) -> float:
    """Seconds for `steps` env steps with the arm held at rest on a fixed scene (the machine's speed now)."""
    env = make_imitation_env("sdh", seed=PROBE_SEED, demos=load_demos(models))  # the shipped demonstrations: a fixed scene
    env.reset()
    action = np.concatenate([env.arm_q(), np.zeros(len(env.robot_finger_qadr))])
    t0 = time.perf_counter()
    for _ in range(steps):
        env.step(action)
    seconds = time.perf_counter() - t0
    env.close()
    return seconds


def _check_settings(out: Path, settings: dict) -> None:
    """Refuse to resume a run made with another split, models folder or demonstrations; record the settings."""
    path = out / SETTINGS
    if path.exists():
        try:
            old = json.loads(path.read_text())
        except (OSError, ValueError) as exc:
            raise CorruptFileError(f"{path} cannot be read: {exc}") from exc
        old.setdefault("scene", "staged")  # runs made before tables had names were on the staged one
        for key in ("split", "models", "demos", "demos_sha256", "scene"):
            if old.get(key) != settings[key]:
                raise InvalidInputError(f"{out} holds a benchmark with {key} {old.get(key)!r}, not {settings[key]!r}: "
                                        f"use another --out")
    atomic_write_text(path, json.dumps(settings, indent=1))


def run_benchmark(out_dir: str | Path, config: BenchmarkConfig, models_dir: str | Path | None = None,
                  workers: int = 1, progress: bool = True, executor: str = "process",
                  demos: str | Path | None = None) -> list[dict]:
    """Run every episode of `config` not yet in `out_dir`, and return every episode's outcome there.

    Args:
        out_dir: the run's folder (made if missing; a rerun resumes it).
        config: hands, policies, split and episodes.
        models_dir: the trained models (None: the shipped ones).
        workers: worker processes (or Ray tasks at once), each running whole episodes.
        progress: show a progress bar.
        executor: "process" (a local pool) or "ray" (Ray tasks, on the running cluster if `ray.init` was done,
            else on a local one of `workers` CPUs).
        demos: the demonstrations file (None: the split's in the models folder, `demos_file`).

    Raises:
        InvalidInputError: an output folder that cannot be written, or one holding another run.
        CorruptFileError: a demonstrations file that cannot be read.
    """
    check_name("executor", executor, EXECUTORS)
    out = check_output_dir(out_dir, "--out")
    models = str(check_models_dir(models_dir if models_dir is not None else default_models_dir()))
    demos = str(Path(demos) if demos is not None else demos_file(models, config.split))
    read_demos(demos)  # a missing or malformed file is refused before anything runs
    for p in config.policies:
        benchmark_policy(p, models)  # an unknown policy is refused before anything runs
    jobs = [(r, p, s) for r in config.robots for p in config.policies for s in config.seeds]
    out.mkdir(parents=True, exist_ok=True)
    _check_settings(out, {"split": config.split, "models": models, "demos": Path(demos).name,
                          "demos_sha256": hashlib.sha256(Path(demos).read_bytes()).hexdigest(), "scene": config.scene})
    todo = [j for j in jobs if not episode_path(out, j).exists()]
    bar = tqdm(total=len(jobs), initial=len(jobs) - len(todo), desc="benchmark", unit="episode", disable=not progress)
    run_jobs(todo, models, demos, workers, lambda job, row: _keep(out, job, row, bar), _episode, executor,
             {"scene": config.scene})
    bar.close()
    return [json.loads(episode_path(out, j).read_text()) for j in jobs]


def _keep(out: Path, job: Job, row: dict, bar: tqdm) -> None:
    """Write one finished episode and advance the progress bar."""
    path = episode_path(out, job)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(row))
    bar.set_postfix_str(f"{job[0]} {job[1]} seed {job[2]}", refresh=False)
    bar.update(1)
