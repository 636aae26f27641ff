"""Pool the episodes of several `bench_imitation.py --json` files into one summary per robot hand.

    python scripts/pool_imitation.py sdh_armar_1000.json sdh_armar_2000.json sdh_armar_3000.json

Three seed ranges of 100 episodes pin a rate down about 1.7 times more closely than one (the 95% Wilson
interval printed beside each rate). An episode seed that appears twice for a hand is refused: pooling a run
with itself would narrow the interval without any new evidence.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from taskgrasp_skill.loop import EpisodeOutcome, summarize


def load_runs(paths: list[Path]) -> dict[str, list[EpisodeOutcome]]:
    """The episodes of every file, by robot hand; ValueError on an unreadable file or a repeated seed."""
    pooled: dict[str, list[EpisodeOutcome]] = {}
    for path in paths:
        try:
            runs = json.loads(Path(path).read_text())
            items = [(robot, run["episodes"]) for robot, run in runs.items()]
        except (OSError, ValueError, TypeError, KeyError, AttributeError) as err:
            raise ValueError(f"{path}: not a bench_imitation.py --json file ({err})") from err
        for robot, rows in items:
            seen = {o.episode for o in pooled.get(robot, [])}
            for row in rows:
                if row["episode"] in seen:
                    raise ValueError(f"{path}: episode {row['episode']} of {robot} is already pooled")
                seen.add(row["episode"])
            pooled.setdefault(robot, []).extend(EpisodeOutcome.from_dict(r) for r in rows)
    return pooled


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("files", nargs="+", type=Path, help="JSON files written by bench_imitation.py --json")
    args = ap.parse_args(argv)
    try:
        pooled = load_runs(args.files)
    except ValueError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    for robot, outcomes in pooled.items():
        s = summarize(outcomes)
        (glo, ghi), (lo, hi) = s["goal_accuracy_interval"], s["task_success_interval"]
        print(f"{robot}: {s['episodes']} episodes; goal inference {s['goal_accuracy']:.1%} "
              f"(95% interval {100 * glo:.0f}-{100 * ghi:.0f}%), held {s['grasp_success']:.1%}, task success "
              f"{s['task_success']:.1%} (95% interval {100 * lo:.0f}-{100 * hi:.0f}%); "
              f"an affording grasp among the simulated in {s['affording_available']:.0%}, one chosen then "
              f"{s['chosen_when_available']:.0%}, success then {s['success_when_chosen']:.0%}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
