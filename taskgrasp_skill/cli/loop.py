"""The `imitate` subcommand: imitation episodes, a human demonstrating and the robot inferring and acting.

Each episode prints one line (its seed, what was demonstrated and inferred, the object taken, whether it
held and served the task, and why not); the run ends with a summary per robot hand whose times add up to
the episode's wall time. A progress line names the phase the current episode is in.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

from taskgrasp_skill.cli.common import positive_int
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.parallel import available_cpus

ROBOTS = ("sdh", "armar", "both")
# The handler imports what it runs when it runs, so `taskgrasp --help` stays light (nothing imports the CLI).


def non_negative_float(text: str) -> float:
    """argparse type: a finite number >= 0."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value) or value < 0:
        raise argparse.ArgumentTypeError(f"{text} must be a finite number >= 0")
    return value


class _Progress:
    """An episode observer that names the current phase on the progress bar."""

    def __init__(self, bar) -> None:
        self.bar = bar

    def phase(self, text: str) -> None:
        """Show `text` as the current phase."""
        self.bar.set_postfix_str(text, refresh=True)

    def on_demonstration(self, env, episode: int) -> None:
        self.phase(f"{env.robot_hand}: planning (ranking, checking and rehearsing grasps)")

    def on_plan(self, env, plan) -> None:
        self.phase(f"{env.robot_hand}: executing the grasp" if plan.grasp is not None else "judging")

    def on_step(self, env, step: int, action) -> None:
        pass

    def on_outcome(self, env, outcome) -> None:
        self.phase(f"{env.robot_hand}: judged")


def _viewer_hint(rrd: str) -> str:
    """A command that opens the recording: the `rerun` viewer installed beside this interpreter."""
    viewer = Path(sys.executable).with_name("rerun")
    if not viewer.exists():
        return f"rerun {rrd}  (the viewer of rerun-sdk)"
    rel = os.path.relpath(viewer)
    return f"{rel if not rel.startswith('..') else viewer} {rrd}"


def _summary_lines(robot: str, outcomes: list, seconds: list[dict[str, float]]) -> list[str]:
    """The run's summary for one hand: rates with 95% intervals, and the mean times, which add up."""
    from taskgrasp_skill.loop.outcome import rate_interval
    from taskgrasp_skill.tutor import AFFORDING_CLASSES

    n = len(outcomes)
    rows = [("goal inference", sum(o.inferred_task == o.true_task for o in outcomes)),
            ("object affords the task", sum(o.object_class in AFFORDING_CLASSES[o.true_task] for o in outcomes)),
            ("grasp held", sum(o.held for o in outcomes)),
            ("task success", sum(o.success for o in outcomes))]
    lines = [f"{robot}: {n} episode{'s' if n != 1 else ''}"]
    for name, k in rows:
        lo, hi = rate_interval(k, n)
        lines.append(f"  {name:<24} {k:>4} of {n:<4} {k / n:>4.0%}  (95% interval {lo:.0%}-{hi:.0%})")
    mean = {k: sum(s[k] for s in seconds) / n for k in ("build", "demonstration", "plan", "execute", "total")}
    lines.append(f"  time per episode {mean['total']:.1f} s = world {mean['build']:.1f} + demonstration "
                 f"{mean['demonstration']:.1f} + planning {mean['plan']:.1f} + execution and judging "
                 f"{mean['execute']:.1f}")
    return lines


def _check_outputs(args: argparse.Namespace) -> None:
    """Refuse output files that cannot be written before any episode runs."""
    from taskgrasp_skill.io import check_output_file

    for option, path in (("--rrd", args.rrd), ("--json", args.json)):
        if path is not None:
            check_output_file(path, option)


def _imitate(args: argparse.Namespace) -> int:
    import numpy as np
    from tqdm import tqdm

    import dataclasses

    from taskgrasp_skill.envs import make_imitation_env, scene_named
    from taskgrasp_skill.io import atomic_write_text
    from taskgrasp_skill.loop import run_episode
    from taskgrasp_skill.model_files import default_models_dir, load_demos
    from taskgrasp_skill.record import EpisodeRecorder, RerunObserver
    from taskgrasp_skill.skill import SkillConfig, TaskGraspSkill

    _check_outputs(args)
    models = Path(args.models) if args.models else default_models_dir()
    robots = ("sdh", "armar") if args.robot == "both" else (args.robot,)
    demos = load_demos(models)
    skills = {r: TaskGraspSkill(r, SkillConfig.for_hand(r, plan_workers=args.plan_workers), models_dir=models,
                                seed=args.seed) for r in robots}
    scene = scene_named(args.scene)
    if args.upright:
        scene = dataclasses.replace(scene, upside_down=())
    outcomes: dict[str, list] = {r: [] for r in robots}
    seconds: dict[str, list] = {r: [] for r in robots}
    rng = np.random.default_rng(args.seed)
    recorder = EpisodeRecorder(args.rrd) if args.rrd else None
    bar = tqdm(total=args.episodes * len(robots), desc="imitate", unit="episode", disable=args.quiet, file=sys.stderr)
    progress = _Progress(bar)
    try:
        for ep in range(args.episodes):
            seed = int(rng.integers(2**31 - 1))
            for r in robots:  # the same seed gives the same table and demonstration for both hands
                t0 = time.perf_counter()
                progress.phase(f"{r}: building the world; the human demonstrates")
                env = make_imitation_env(r, seed=seed, scene=scene, demos=demos, task=args.task)
                skills[r].seed(seed)
                observers = [progress] + ([RerunObserver(recorder)] if recorder is not None else [])
                out = run_episode(env, skills[r], ep, observers=observers, noise=args.noise,
                                  constraints=not args.no_constraints)
                env.close()
                wall = time.perf_counter() - t0
                # the world's build and close are the rest of the episode's wall time, so the parts add up
                seconds[r].append({"build": wall - out.seconds["total"], "demonstration": out.seconds["reset"],
                                   "plan": out.seconds["plan"], "execute": out.seconds["execute"], "total": wall})
                outcomes[r].append(out)
                bar.write(f"{r} episode {ep} (seed {seed}): {out.describe()}  [{wall:.1f} s]", file=sys.stdout)
                bar.update(1)
    finally:
        bar.close()
        if recorder is not None:
            recorder.close()
    for r in robots:
        print("\n".join(_summary_lines(r, outcomes[r], seconds[r])))
    if args.rrd:
        print(f"recording written to {args.rrd}; view it with: {_viewer_hint(args.rrd)}")
    if args.json:
        rows = {r: [o.to_dict() | {"seconds": s} for o, s in zip(outcomes[r], seconds[r])] for r in robots}
        atomic_write_text(args.json, json.dumps(rows, indent=1))
        print(f"outcomes written to {args.json}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add `imitate` to the subcommand parser."""
    p = sub.add_parser("imitate", help="run imitation episodes: a human demonstrates, the robot infers and acts",
                       description="Each episode: a human hand demonstrates a held-out grasp for a hidden task; the "
                                   "robot infers the task with BN^H, picks an object and a grasp with BN^R, "
                                   "executes it with the Panda and its hand in MuJoCo, and the outcome is judged by "
                                   "physics (held) and by the tutor's rules (task satisfied). One line per "
                                   "episode, then a summary per robot hand.")
    p.add_argument("--robot", default="sdh", choices=ROBOTS, help="robot hand; both runs each demo twice")
    p.add_argument("--episodes", type=positive_int, default=1, help="number of episodes (default: 1)")
    p.add_argument("--rrd", default=None, help="write a rerun recording of every episode to this .rrd file")
    p.add_argument("--models", default=None, help="models folder (default: the models shipped with the package)")
    p.add_argument("--task", default=None, choices=TASKS, help="fix the hidden task (default: random)")
    p.add_argument("--seed", type=int, default=0, help="seed of tables and demonstrations (default: 0)")
    p.add_argument("--noise", type=non_negative_float, default=0.0,
                   help="sensor noise (std, >= 0) on the perceived features (default: 0)")
    p.add_argument("--no-constraints", action="store_true", help="perceive no constraint features (partial)")
    p.add_argument("--scene", choices=("staged", "natural"), default="staged",
                   help="the robot's table: staged (a pedestal per object, the mug upside down) or natural (a "
                        "kitchen table: every object on one surface as at home) (default: %(default)s)")
    p.add_argument("--upright", action="store_true", help="stand the mug upright (the staged table turns it over)")
    p.add_argument("--json", default=None, help="also write every outcome, with its times, to this JSON file")
    p.add_argument("--plan-workers", type=positive_int, default=available_cpus(), metavar="N",
                   help="processes the planning's simulated grasps and rehearsals are spread over (default: the "
                        "CPUs available, here %(default)s; the plan is the same for any N)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_imitate)
