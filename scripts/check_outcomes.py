"""Check that seeded imitation episodes come out as recorded: every field of each outcome but its wall times.

    python scripts/check_outcomes.py [--reference scripts/reference/outcomes_seeds_1000_1019.json]
        [--robots sdh armar] [--seeds S ...] [--workers 2] [--record FILE]

Runs the episodes of the reference (each robot hand's seeds; `--seeds` a subset) on the shipped models and
the default scene, the way `taskgrasp benchmark` does (one skill per worker, reseeded per episode),
and compares each `EpisodeOutcome` with the recorded one field by field: exactly, except the probabilities
read off single network queries (`task_probability`, `task_probabilities`, `object_probability`), which are
compared to 1e-12 relative, because pyAgrum's junction-tree inference rounded its sums in an order that
differed between loads of the same network (the code that recorded the reference, run again, differed from
it in the last digit of some of them). Exits 1 on any difference.
`--record FILE` writes the episodes' outcomes instead, as a new reference.

The reference in scripts/reference/ was recorded with the code before the pipeline's restructuring.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

HERE = Path(__file__).resolve().parent
DEFAULT_REFERENCE = HERE / "reference" / "outcomes_seeds_1000_1019.json"
TIMINGS = ("seconds", "baseline_step_seconds", "steps")
POSTERIORS = ("task_probability", "task_probabilities", "object_probability")
RTOL_POSTERIORS = 1e-12  # pyAgrum's rounding varied in the last digit between loads of a network


def _episodes(job: tuple[str, list[int]]) -> list[dict]:
    """The outcomes of one worker's episodes, as plain data without wall times."""
    robot, seeds = job
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    from threadpoolctl import threadpool_limits

    threadpool_limits(1)
    from taskgrasp_skill import TaskGraspSkill, make_imitation_env, run_episode
    from taskgrasp_skill.model_files import default_models_dir, load_demos

    demos = load_demos(default_models_dir())
    skill = TaskGraspSkill(robot, seed=seeds[0])
    out = []
    for s in seeds:
        env = make_imitation_env(robot, seed=s, demos=demos)
        skill.seed(s)
        row = run_episode(env, skill, s).to_dict()
        env.close()
        out.append({k: v for k, v in row.items() if k not in TIMINGS})
    return out


def differences(expected: dict, got: dict) -> dict[str, tuple]:
    """The fields in which two outcomes differ: {field: (expected, got)}."""
    out = {}
    for k in sorted(set(expected) | set(got)):
        if k in TIMINGS:
            continue
        a, b = expected.get(k), got.get(k)
        pa, pb = ({k: a}, {k: b}) if isinstance(a, float) and isinstance(b, float) else (a, b)
        if k in POSTERIORS and isinstance(pa, dict) and isinstance(pb, dict) and pa.keys() == pb.keys():
            if all(math.isclose(pa[t], pb[t], rel_tol=RTOL_POSTERIORS, abs_tol=0.0) for t in pa):
                continue
        if a != b:
            out[k] = (a, b)
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--reference", type=Path, default=DEFAULT_REFERENCE)
    ap.add_argument("--robots", nargs="+", default=None, help="default: every hand in the reference")
    ap.add_argument("--seeds", nargs="+", type=int, default=None, help="default: every seed in the reference")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--record", type=Path, default=None, help="write the outcomes as a new reference instead")
    args = ap.parse_args()
    reference = json.loads(args.reference.read_text()) if args.record is None else {}
    robots = args.robots or list(reference)
    results = {}
    with ProcessPoolExecutor(args.workers) as pool:
        for robot in robots:
            seeds = args.seeds or [e["episode"] for e in reference[robot]]
            parts = [p for p in (seeds[i::args.workers] for i in range(args.workers)) if p]
            rows = [r for chunk in pool.map(_episodes, [(robot, p) for p in parts]) for r in chunk]
            results[robot] = sorted(rows, key=lambda r: r["episode"])
    if args.record is not None:
        from taskgrasp_skill.io import atomic_write_text

        atomic_write_text(args.record, json.dumps(results, indent=1))
        print(f"recorded {sum(map(len, results.values()))} episodes to {args.record}")
        return 0
    bad = 0
    for robot, rows in results.items():
        recorded = {e["episode"]: e for e in reference[robot]}
        for row in rows:
            diff = differences(recorded[row["episode"]], row)
            bad += bool(diff)
            print(f"{robot} seed {row['episode']}: " + ("same" if not diff else f"DIFFERENT {diff}"))
    n = sum(map(len, results.values()))
    print(f"{n - bad} of {n} episodes as recorded")
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
