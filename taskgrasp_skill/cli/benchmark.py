"""The `benchmark` subcommand: the loop on a sealed split, per hand, policy and task, with 95% intervals."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from taskgrasp_skill.cli.common import positive_int
from taskgrasp_skill.parallel import available_cpus

# The handler imports what it runs when it runs, so `taskgrasp --help` stays light (nothing imports the CLI).


def _benchmark(args: argparse.Namespace) -> int:
    from taskgrasp_skill.benchmark import BenchmarkConfig, machine_probe, run_benchmark, write_report
    from taskgrasp_skill.benchmark.protocol import QUICK_EPISODES
    from taskgrasp_skill.benchmark.runner import PROBE_STEPS, demos_file
    from taskgrasp_skill.hands import ROBOT_HAND_NAMES
    from taskgrasp_skill.model_files import default_models_dir

    robots = ROBOT_HAND_NAMES if "all" in args.robot else tuple(args.robot)
    episodes = QUICK_EPISODES if args.quick else args.episodes
    config = BenchmarkConfig(robots=robots, policies=tuple(args.policy), split=args.split, episodes=episodes,
                             scene=args.scene)
    models = args.models or default_models_dir()
    probe_before = machine_probe(models)
    try:
        rows = run_benchmark(args.out, config, models_dir=models, workers=args.workers, progress=not args.quiet,
                             executor=args.executor, demos=args.demos)
    except KeyboardInterrupt:
        kept = len(list(Path(args.out, "episodes").glob("*/*/*.json")))
        print(f"interrupted: stopped at once, {kept} finished episodes kept in {args.out}; to resume, rerun the "
              f"same command", file=sys.stderr)
        return 130  # the shell's code for a process ended by SIGINT
    demos = Path(args.demos) if args.demos else demos_file(models, config.split)
    run = {"workers": args.workers, "executor": args.executor, "cores": available_cpus(), "demos": demos.name,
           "probe_steps": PROBE_STEPS,
           "probe_before": probe_before, "probe_after": machine_probe(models),
           "models": str(models) if args.models else "the shipped models"}  # no machine path in a shipped report
    path = write_report(args.out, rows, config, run)
    for robot in robots:
        for policy in config.policies:
            mine = [r for r in rows if r["robot_hand"] == robot and r["policy"] == policy]
            print(f"{robot} {policy}: task success {sum(r['success'] for r in mine)} of {len(mine)}")
    print(f"report written to {path}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add `benchmark` to the subcommand parser."""
    p = sub.add_parser("benchmark", help="measure the loop on a sealed seed split, policy against policy",
                       description="Runs the imitation loop on the first N seeds of a split (dev: for choosing "
                                   "settings; test: for reporting only) for each robot hand and grasp policy, on "
                                   "the same episodes, and writes OUT/report.md (rates per hand and true task with "
                                   "95%% Wilson intervals, where success was lost, paired differences with "
                                   "McNemar's exact p), success.png, outcomes.parquet and run.json. Rerun the same "
                                   "command after an interruption: only the missing episodes run.")
    p.add_argument("--robot", nargs="+", default=["all"], choices=("sdh", "armar", "all"),
                   help="robot hands (default: all)")
    p.add_argument("--episodes", type=positive_int, default=100, help="episodes per hand and policy (default: 100)")
    p.add_argument("--split", default="test", choices=("dev", "test"),
                   help="dev: seeds for choosing settings; test: seeds for reporting only (default: test)")
    p.add_argument("--policy", nargs="+", default=["bn-rehearse"], metavar="NAME",
                   help="grasp policies: bn-rehearse (the skill's default), bn (BN^R's choice, no rehearsal), "
                        "random (a random reachable grasp), klr (the paper's KLR baseline in BN^R's place), "
                        "oracle (every reachable grasp tried and judged for the true task: the ceiling), or "
                        "module:callable (default: bn-rehearse)")
    p.add_argument("--out", required=True, metavar="DIR", help="the run's folder (a rerun resumes it)")
    p.add_argument("--models", default=None, help="models folder (default: the models shipped with the package)")
    p.add_argument("--workers", type=positive_int, default=available_cpus(),
                   help="worker processes (or Ray tasks at once), each running whole episodes (default: the CPUs "
                        "available)")
    p.add_argument("--executor", choices=("process", "ray"), default="process",
                   help="process: a local pool; ray: Ray tasks (on a running cluster if ray.init was done, else a "
                        "local one); the outcomes are the same (default: %(default)s)")
    p.add_argument("--demos", default=None, metavar="FILE",
                   help="the demonstrations file (default: the split's in the models folder: demos_dev.json for dev, "
                        "demos_test.json for test)")
    p.add_argument("--scene", choices=("staged", "natural"), default="staged",
                   help="the robot's table: staged (a pedestal per object, the mug upside down) or natural (a "
                        "kitchen table: every object on one surface as at home) (default: %(default)s)")
    p.add_argument("--quick", action="store_true", help="a smoke run: 2 episodes per hand and policy")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_benchmark)

    p = sub.add_parser("demos", help="draw a split's demonstrations from a human database of unseen trials",
                       description="Draws, from a human grasp database of the split's trials past the training "
                                   "database's (test: taskgrasp generate --hand human --first-trial 15000 --trials "
                                   "15000; dev: --first-trial 30000), up to --per-task demonstrations per task, "
                                   "evenly over the object classes that afford it, labelled by the tutor's rules "
                                   "without noise, and writes them as a demonstrations file (the shipped models' "
                                   "demos_test.json and demos_dev.json are made so).")
    p.add_argument("--db", required=True, help="the human database folder")
    p.add_argument("--split", default="test", choices=("dev", "test"), help="whose trials (default: test)")
    p.add_argument("--out", required=True, metavar="FILE", help="the demonstrations file to write")
    p.add_argument("--per-task", type=positive_int, default=60, help="demonstrations per task (default: 60)")
    p.add_argument("--seed", type=int, default=0, help="seed of the draw (default: 0)")
    p.set_defaults(func=_demos)


def _demos(args: argparse.Namespace) -> int:
    from taskgrasp_skill.benchmark.demos import demonstration_counts, select_demonstrations, write_demonstrations
    from taskgrasp_skill.io import check_output_file

    check_output_file(args.out, "--out")
    entries = select_demonstrations(args.db, split=args.split, per_task=args.per_task, seed=args.seed)
    write_demonstrations(args.out, entries)
    for task, by_class in demonstration_counts(entries).items():
        print(f"{task}: {sum(by_class.values())} ({', '.join(f'{c} {n}' for c, n in sorted(by_class.items()))})")
    print(f"{len(entries)} demonstrations written to {args.out}")
    return 0
