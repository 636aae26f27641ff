"""The `taskgrasp` command line: one subcommand per job (python -m taskgrasp_skill works too)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

DESCRIPTION = """\
taskgrasp-skill: a robot watches a human grasp an object, infers what the grasp was for
(handover, pouring, tool use, dish washing, playing) and grasps for the same goal with its own hand.
"""


def _show_hands(args: argparse.Namespace) -> int:
    from taskgrasp_skill.envs.gallery import render_gallery

    paths = render_gallery(args.out, seeds=tuple(range(args.seeds)))
    print(f"wrote {len(paths)} pictures to {args.out} (overview: {paths[-1]})")
    return 0


def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{value} must be at least 1")
    return value


def _generate(args: argparse.Namespace) -> int:
    from taskgrasp_skill.database.generate import LabelOverride, generate, resolve_tutor
    from taskgrasp_skill.hands import HAND_NAMES
    from taskgrasp_skill.trials import TrialConfig

    hands = list(HAND_NAMES) if "all" in args.hand else list(dict.fromkeys(args.hand))
    tutor = resolve_tutor(args.tutor, seed=args.seed)
    if args.labels:
        tutor = LabelOverride(tutor, args.labels)
    report = generate(args.out, hands, trials=args.trials, workers=args.workers,
                      config=TrialConfig(base_seed=args.seed), tutor=tutor, executor=args.executor,
                      chunk_size=args.chunk_size, progress=not args.quiet, overwrite=args.overwrite)
    print(report.summary())
    return 0


def _stats(args: argparse.Namespace) -> int:
    from taskgrasp_skill.database.storage import database_hands
    from taskgrasp_skill.database.tables import format_status_counts, format_table_one, status_counts, table_one
    from taskgrasp_skill.exceptions import InvalidInputError

    hands = database_hands(args.dir)
    if not hands:
        raise InvalidInputError(f"{args.dir} holds no grasp database (no <hand>/metadata.json)")
    print(format_table_one(table_one(args.dir, hands)))
    print()
    print(format_status_counts(status_counts(args.dir, hands)))
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    from taskgrasp_skill.experiments import EvalConfig, run_evaluation

    config = EvalConfig.make(trials=args.trials, quick=args.quick, workers=args.workers, seed=args.seed,
                             hands=args.hand)
    report = run_evaluation(args.db, args.out, config, progress=not args.quiet)
    print(report.summary())
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="taskgrasp", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    from taskgrasp_skill import __version__

    parser.add_argument("--version", action="version", version=f"taskgrasp-skill {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    p = sub.add_parser("show-hands", help="render the three hands and the four object classes to PNG files",
                       description="Render each hand open and closed, seeded instances of each object class, and "
                                   "each hand holding each class with its reference grasp (offscreen; set "
                                   "MUJOCO_GL=egl or osmesa on a machine without a display).")
    p.add_argument("--out", default="taskgrasp_pictures", help="output folder (default: %(default)s)")
    p.add_argument("--seeds", type=int, default=3, help="instances per object class (default: %(default)s)")
    p.set_defaults(func=_show_hands)

    p = sub.add_parser(
        "generate", help="simulate grasp trials into a resumable Parquet grasp database",
        description="Run grasp trials 0..N-1 of each hand (approach, close, lift/shake/hold), label the stable "
                    "grasps with the tutor and store every trial in DIR/<hand>/chunk-<first>-<last>.parquet. "
                    "Chunks are written atomically: after an interruption, rerun the same command and only "
                    "the missing chunks run (no grasp lost or duplicated). Rerunning with a larger --trials "
                    "extends the database; other settings than the database's are refused unless --overwrite.",
        epilog="--labels FILE: a .csv or .parquet table with a grasp_id column (e.g. sdh-00000042) and one "
               "column per task, named <task> or task_<task> (handover, pouring, tool_use, dish_washing, "
               "playing); cells 1/0, true/false or yes/no replace the tutor's label of that grasp and task, "
               "empty cells keep it. Only stable grasps carry labels.")
    p.add_argument("--hand", nargs="+", choices=["human", "armar", "sdh", "all"], default=["all"],
                   help="hand(s) to simulate (default: all)")
    p.add_argument("--trials", type=_positive_int, default=None,
                   help="trials per hand (default: per hand, taskgrasp_skill.database.generate.DEFAULT_TRIALS)")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="parallel worker processes (default: the number of CPUs)")
    p.add_argument("--out", default="taskgrasp_db", help="database folder (default: %(default)s)")
    p.add_argument("--executor", choices=["process", "ray"], default="process",
                   help="process: a local pool of spawned processes; ray: Ray tasks (connects to a running "
                        "cluster if ray.init was done, else starts a local one) (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0,
                   help="base seed of the trials (object instances, hypotheses) and of the tutor (default: 0)")
    p.add_argument("--chunk-size", type=_positive_int, default=None,
                   help="trials per chunk file, a multiple of the trials per object instance (default: the "
                        "existing database's, else 100)")
    p.add_argument("--overwrite", action="store_true",
                   help="delete the hand's existing database in --out instead of resuming it")
    p.add_argument("--tutor", default=None, metavar="MODULE:CALLABLE",
                   help="the labelling tutor: a tutor object or a factory (called with seed=--seed if it takes "
                        "one) (default: taskgrasp_skill.tutor:default_tutor)")
    p.add_argument("--labels", default=None, metavar="FILE",
                   help="CSV/Parquet of grasp_id + task columns overriding the tutor's labels (see below)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_generate)

    from taskgrasp_skill.cli_loop import add_loop_commands

    add_loop_commands(sub)
    p = sub.add_parser("stats", help="print Table I (beside the paper's) and the trials by status",
                       description="Print, for each hand in the database folder, the stable grasps labelled with "
                                   "at least one task and the positives of each task (as N*2, the balanced sample "
                                   "size) beside the paper's Table I, then the counts of trials by status.")
    p.add_argument("dir", metavar="DIR", help="database folder (as given to generate --out)")
    p.set_defaults(func=_stats)

    p = sub.add_parser(
        "evaluate", help="reproduce the paper's experiments (Table I, Figs. 8, 10-12, runtimes) into a report",
        description="Run the paper's Sec. VI on a grasp database: Table I; HITON-selected task networks (Fig. 8); "
                    "M trials of 20% hold-out with BN and KLR under full and partial observation (Algorithm VI.2, "
                    "Fig. 10); likelihood maps of npos (Fig. 11); fcon prediction with SOM / GP-LVM naive Bayes vs GP "
                    "regression (Fig. 12); a runtime table; and each of the paper's statements checked against the "
                    "results. Writes OUT/report.md with PNG figures and CSV tables.")
    p.add_argument("--db", required=True, metavar="DIR", help="grasp database folder (as given to generate --out)")
    p.add_argument("--out", required=True, metavar="REPORT_DIR", help="report folder (created if missing)")
    p.add_argument("--trials", type=_positive_int, default=None,
                   help="hold-out trials per (hand, task) (default: 30, or 3 with --quick)")
    p.add_argument("--quick", action="store_true",
                   help="smoke run in a few minutes: 3 trials, <= 600 rows per task, smaller grids")
    p.add_argument("--workers", type=_positive_int, default=None,
                   help="parallel worker processes (default: the number of CPUs)")
    p.add_argument("--seed", type=int, default=0, help="seed of every split, subsample and model (default: 0)")
    p.add_argument("--hand", nargs="+", default=None, metavar="HAND",
                   help="hands to evaluate (default: every hand in the database)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_evaluate)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    from taskgrasp_skill.exceptions import TaskGraspError

    try:
        return int(args.func(args) or 0)
    except TaskGraspError as exc:
        print(f"taskgrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
