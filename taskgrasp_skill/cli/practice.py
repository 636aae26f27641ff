"""The `practice` subcommand: the robot executes its own grasps on practice seeds and records each one."""

from __future__ import annotations

import argparse

from taskgrasp_skill.cli.common import positive_int
from taskgrasp_skill.parallel import available_cpus

# The handler imports what it runs when it runs, so `taskgrasp --help` stays light (nothing imports the CLI).


def _practice(args: argparse.Namespace) -> int:
    from taskgrasp_skill.io import check_output_dir

    check_output_dir(args.out, "--out")
    from taskgrasp_skill.practice import run_practice

    robots = ("sdh", "armar") if "all" in args.robot else tuple(dict.fromkeys(args.robot))
    counts = run_practice(args.out, robots, args.episodes, models_dir=args.models, workers=args.workers,
                          executor=args.executor, tries=args.tries, progress=not args.quiet, scene=args.scene)
    for robot, n in counts.items():
        print(f"{robot}: {n} executed grasps recorded in this run")
    print(f"experience written to {args.out}; learn from it with: taskgrasp train --db DB --out MODELS "
          f"--experience {args.out}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add `practice` to the subcommand parser."""
    p = sub.add_parser("practice", help="the robot executes its own grasps on practice seeds and records each",
                       description="Runs imitation episodes on the practice seeds (never a benchmark split's) in "
                                   "which the skill serves the demonstrated task and executes, each undone, its "
                                   "first --tries reachable grasps that the check closed, and writes every one "
                                   "(perceived features, what the arm did, the tutor's labels of the grasp as "
                                   "executed) to OUT/<hand>/episode-<seed>.parquet. Rerun the same command after "
                                   "an interruption: only the missing episodes run.")
    p.add_argument("--robot", nargs="+", default=["all"], choices=("sdh", "armar", "all"),
                   help="robot hands (default: all)")
    p.add_argument("--episodes", type=positive_int, required=True, help="episodes per hand: the first practice seeds")
    p.add_argument("--out", required=True, metavar="DIR", help="the experience folder (a rerun resumes it)")
    p.add_argument("--scene", choices=("staged", "natural"), default="staged",
                   help="the robot's table (default: %(default)s)")
    p.add_argument("--tries", type=positive_int, default=8, help="grasps executed per episode (default: 8)")
    p.add_argument("--models", default=None, help="models folder (default: the models shipped with the package)")
    p.add_argument("--workers", type=positive_int, default=available_cpus(),
                   help="worker processes (or Ray tasks at once), each running whole episodes (default: the CPUs "
                        "available)")
    p.add_argument("--executor", choices=("process", "ray"), default="process",
                   help="process: a local pool; ray: Ray tasks (default: %(default)s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_practice)
