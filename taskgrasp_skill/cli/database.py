"""The `generate` and `stats` subcommands: the grasp database."""

from __future__ import annotations

import argparse
import sys

from taskgrasp_skill.cli.common import non_negative_int, positive_int

# The handlers import what they run when they run, so `taskgrasp --help` stays light (nothing imports the CLI).
STABILITY_CHOICES = ("dexgraspbench",)  # taskgrasp_skill.trials.STABILITY_PROTOCOLS, without importing MuJoCo


def _generate(args: argparse.Namespace) -> int:
    from taskgrasp_skill.io import check_output_dir

    check_output_dir(args.out, "--out")  # before the simulator's imports, so a bad folder is refused at once
    from taskgrasp_skill.database.generate import GenerationInterrupted, LabelOverride, generate, resolve_tutor
    from taskgrasp_skill.hands import HAND_NAMES
    from taskgrasp_skill.trials import TrialConfig

    hands = list(HAND_NAMES) if "all" in args.hand else list(dict.fromkeys(args.hand))
    tutor = resolve_tutor(args.tutor, seed=args.seed)
    if args.labels:
        tutor = LabelOverride(tutor, args.labels)
    config = TrialConfig(base_seed=args.seed, stability=tuple(dict.fromkeys(args.stability)))
    try:
        report = generate(args.out, hands, trials=args.trials, workers=args.workers, config=config, tutor=tutor,
                          executor=args.executor, chunk_size=args.chunk_size, progress=not args.quiet,
                          overwrite=args.overwrite, first_trial=args.first_trial)
    except GenerationInterrupted as exc:
        print(exc.summary(), file=sys.stderr)
        return 130  # the shell's code for a process ended by SIGINT
    print(report.summary())
    return 0


def _relabel(args: argparse.Namespace) -> int:
    from taskgrasp_skill.database.relabel import relabel

    for r in relabel(args.db, tutor=args.tutor, hands=args.hand, labels=args.labels, progress=not args.quiet):
        print(f"{r.hand}: {r.relabelled} chunks relabelled ({r.labelled} stable trials), {r.already_done} already done")
    return 0


def _stats(args: argparse.Namespace) -> int:
    from taskgrasp_skill.database.storage import database_hands
    from taskgrasp_skill.database.tables import (
        format_stability_rates,
        format_status_counts,
        format_table_one,
        stability_rates,
        status_counts,
        table_one,
    )
    from taskgrasp_skill.exceptions import InvalidInputError

    hands = database_hands(args.dir)
    if not hands:
        raise InvalidInputError(f"{args.dir} holds no grasp database (no <hand>/metadata.json)")
    print(format_table_one(table_one(args.dir, hands)))
    print()
    print(format_status_counts(status_counts(args.dir, hands)))
    rates = stability_rates(args.dir, hands)
    if len(rates):  # only databases made with --stability dexgraspbench have the verdicts
        print()
        print(format_stability_rates(rates))
    return 0


def _tutor_arguments(p: argparse.ArgumentParser, seed: str) -> None:
    """--tutor, --labels and --quiet, as generate and relabel take them."""
    p.add_argument("--tutor", default=None, metavar="MODULE:CALLABLE",
                   help=f"the labelling tutor: a tutor object or a factory (called with {seed} if it takes one) "
                        "(default: taskgrasp_skill.tutor:default_tutor)")
    p.add_argument("--labels", default=None, metavar="FILE",
                   help="CSV/Parquet of grasp_id + task columns overriding the tutor's labels (see generate --help)")
    p.add_argument("--quiet", action="store_true", help="no progress bar")


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add this module's subcommands to the parser."""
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
    p.add_argument("--trials", type=positive_int, default=None,
                   help="trials per hand (default: per hand, taskgrasp_skill.database.generate.DEFAULT_TRIALS)")
    p.add_argument("--first-trial", type=non_negative_int, default=0, metavar="I",
                   help="run trials I..I+N-1 instead of 0..N-1, I a multiple of the chunk size (e.g. 15000: human "
                        "trials past the default database, demonstrations no model saw) (default: 0)")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="parallel worker processes (default: the number of CPUs)")
    p.add_argument("--out", default="taskgrasp_db", help="database folder (default: %(default)s)")
    p.add_argument("--executor", choices=["process", "ray"], default="process",
                   help="process: a local pool of spawned processes; ray: Ray tasks (connects to a running "
                        "cluster if ray.init was done, else starts a local one) (default: %(default)s)")
    p.add_argument("--seed", type=int, default=0,
                   help="base seed of the trials (object instances, hypotheses) and of the tutor (default: 0)")
    p.add_argument("--chunk-size", type=positive_int, default=None,
                   help="trials per chunk file, a multiple of the trials per object instance (default: the "
                        "existing database's, else 100)")
    p.add_argument("--overwrite", action="store_true",
                   help="delete the hand's existing database in --out instead of resuming it")
    p.add_argument("--stability", nargs="+", choices=STABILITY_CHOICES, default=[], metavar="PROTOCOL",
                   help="also judge every grasp the hand closed on by another stability test, from the same squeezed "
                        "state (our own verdict unchanged): dexgraspbench, DexGraspBench's perturbation test "
                        "(object 0.1 kg, friction 0.6, pushes of its weight along +-x, +-y, +-z for 2 s each; "
                        "success if it moves < 5 cm and turns < 15 degrees), stored in the dgb_success, "
                        "dgb_delta_pos and dgb_delta_angle columns and printed by `stats`. A database made with "
                        "it has other settings than one without (default: none)")
    _tutor_arguments(p, "seed=--seed")
    p.set_defaults(func=_generate)

    p = sub.add_parser("relabel", help="relabel a database's stable grasps with another tutor, without simulating",
                       description="Apply a tutor's rules (or a labels file) to every stable trial a database "
                                   "recorded, chunk by chunk, each written back atomically with the new tutor in its "
                                   "metadata. Rerun the same command after an interruption: the chunks already "
                                   "relabelled are skipped; until it finishes, the database refuses to load.")
    p.add_argument("--db", required=True, help="the database folder")
    p.add_argument("--hand", nargs="+", choices=["human", "armar", "sdh"], default=None,
                   help="hands to relabel (default: every hand in the folder)")
    _tutor_arguments(p, "the database's tutor seed")
    p.set_defaults(func=_relabel)

    p = sub.add_parser("stats", help="print Table I (beside the paper's) and the trials by status",
                       description="Print, for each hand in the database folder, the stable grasps labelled with "
                                   "at least one task and the positives of each task (as N*2, the balanced sample "
                                   "size) beside the paper's Table I, then the counts of trials by status, and, for "
                                   "a database made with --stability dexgraspbench, DexGraspBench's success rate "
                                   "per hand beside our stable rate on the same grasps (95% Wilson intervals).")
    p.add_argument("dir", metavar="DIR", help="database folder (as given to generate --out)")
    p.set_defaults(func=_stats)
