"""The `taskgrasp` command line: one subcommand per job (python -m taskgrasp_skill works too)."""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from taskgrasp_skill._version import __version__
from taskgrasp_skill.cli import benchmark, database, evaluate, loop, practice, train, world
from taskgrasp_skill.exceptions import TaskGraspError

DESCRIPTION = """\
taskgrasp-skill: a robot watches a human grasp an object, infers what the grasp was for
(handover, pouring, tool use, dish washing, playing) and grasps for the same goal with its own hand.
"""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every subcommand."""
    parser = argparse.ArgumentParser(prog="taskgrasp", description=DESCRIPTION,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--version", action="version", version=f"taskgrasp-skill {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for module in (world, database, train, loop, practice, benchmark, evaluate):  # the order `--help` lists them in
        module.add_commands(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except TaskGraspError as exc:
        print(f"taskgrasp {args.command}: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
