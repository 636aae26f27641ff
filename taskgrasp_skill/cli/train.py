"""The `train` subcommand: every (hand, task) Bayesian network from a grasp database."""

from __future__ import annotations

import argparse

# The handlers import what they run when they run, so `taskgrasp --help` stays light (nothing imports the CLI).


def _parse_by_hand(items: list[str], bare: dict[str, tuple[str, ...]]) -> dict[str, tuple[str, ...]]:
    """{hand: names} from HAND=F,... items; a bare HAND gets `bare`'s entry (none if it has no entry)."""
    given = {}
    for item in items:
        hand, sep, names = item.partition("=")
        given[hand] = tuple(n for n in names.split(",") if n) if sep else bare.get(hand, ())
    return given  # train_models checks the names


def _train(args: argparse.Namespace) -> int:
    from taskgrasp_skill.io import check_output_dir

    check_output_dir(args.out, "--out")  # before the training's imports (train_models checks every folder it writes)
    from taskgrasp_skill.train import TrainConfig, train_models

    hands = ("human", "armar", "sdh") if "all" in args.hand else tuple(args.hand)
    defaults = TrainConfig()
    settings: dict = {}
    if args.robot_same_class_negatives is not None:
        settings["robot_same_class_negatives"] = args.robot_same_class_negatives
    if args.robot_extra_features is not None:  # HAND (its default extras) or HAND=F,...
        settings["robot_extra_features"] = _parse_by_hand(args.robot_extra_features, defaults.robot_extra_features)
    if args.robot_label_states is not None:  # HAND=F,... (HAND alone: none); hands not named keep their defaults
        settings["robot_label_states"] = {**defaults.robot_label_states, **_parse_by_hand(args.robot_label_states, {})}
    if args.robot_all_grasps is not None:
        settings["robot_all_grasps"] = tuple(args.robot_all_grasps)
    if args.experience_weight is not None:
        settings["experience_weight"] = args.experience_weight
    config = TrainConfig(**settings)
    manifest = train_models(args.db, args.out, hands=hands, seed=args.seed, progress=not args.quiet, config=config,
                            experience=args.experience)
    robots = [h for h in hands if h != "human"]
    if robots and not args.no_klr:
        from taskgrasp_skill.train_klr import train_klr_models

        manifest = train_klr_models(args.db, args.out, robots, seed=args.seed, progress=not args.quiet, config=config)
    for hand, entry in manifest["hands"].items():
        picked = "; ".join(f"{t}: {', '.join(e['selected'])}" for t, e in entry["tasks"].items())
        learnt = f" + {entry['experience']['grasps']} executed" if "experience" in entry else ""
        print(f"{hand}: {entry['n_train']} training grasps{learnt}; selected features -> {picked}")
    print(f"models written to {args.out}")
    return 0


def add_commands(sub: argparse._SubParsersAction) -> None:
    """Add `train` to the subcommand parser."""
    p = sub.add_parser("train", help="learn every (hand, task) Bayesian network from a grasp database",
                       description="Algorithm VI.1 per hand and task: balanced set, soft discretisation, HITON "
                                   "feature selection, structure and parameter learning. Writes the networks, a "
                                   "manifest and the held-out human demonstrations to OUT, and for each robot "
                                   "hand and task the paper's KLR baseline (OUT/<hand>/klr/<task>.npz).")
    p.add_argument("--db", required=True, help="grasp database folder (from taskgrasp generate)")
    p.add_argument("--out", required=True, help="models folder to write")
    p.add_argument("--hand", nargs="+", default=["all"], choices=("human", "armar", "sdh", "all"),
                   help="hands to train (default: all)")
    p.add_argument("--seed", type=int, default=0, help="seed of splits, discretisers and selection (default: 0)")
    # the default stays TrainConfig.robot_same_class_negatives: not imported here, so building the parser stays light
    p.add_argument("--robot-same-class-negatives", type=float, default=None, metavar="SHARE",
                   help="share of a robot hand's negatives drawn from the classes that afford the task "
                        "(default: half; the human hand's are drawn uniformly)")
    p.add_argument("--robot-extra-features", nargs="*", default=None, metavar="HAND[=F,...]",
                   help="robot hands whose networks also see features beyond Fig. 9: HAND for its default ones "
                        "(SDH: rcoc, zspan, hcoc; Armar: also wreach, oaxis), "
                        "HAND=F,... for these (default: both hands "
                        "with their defaults; none given: neither)")
    p.add_argument("--robot-label-states", nargs="+", default=None, metavar="HAND[=F,...]",
                   help="which 1-D extra features of a robot hand get states cut where the task label changes "
                        "instead of label-blind bins: HAND=F,... (HAND alone: none); hands not named keep "
                        "their defaults (SDH: hcoc; Armar: hcoc, wreach, oaxis)")
    p.add_argument("--robot-all-grasps", nargs="*", default=None, metavar="HAND",
                   help="robot hands whose full networks (the skill's grasp choice) learn from all their stable "
                        "labelled grasps instead of the balanced per-task sets (default: armar; none given: "
                        "neither)")
    p.add_argument("--experience", default=None, metavar="DIR",
                   help="a practice folder (taskgrasp practice): each robot hand's full networks also learn their "
                        "parameters from the grasps it executed there")
    p.add_argument("--experience-weight", type=float, default=None, metavar="W",
                   help="how many database grasps one executed grasp counts as (default: 1)")
    p.add_argument("--no-klr", action="store_true",
                   help="skip the robot hands' KLR baselines (the benchmark's klr policy), trained by default")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=_train)
