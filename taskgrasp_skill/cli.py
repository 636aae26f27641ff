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
