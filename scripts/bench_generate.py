"""Benchmark grasp-trial generation: trials per second per core, and trial overhead over bare stepping.

For each hand, runs N trials in one process (BLAS capped to one thread). The trials are whole object
instances (25 trials each) spread evenly over the default database's trial range, so the mix of
object classes is the database's, not that of its first few instances.

"Bare stepping" is the time spent inside `mujoco.mj_step` during those very trials (same states, same
contacts, same simulated time), so the trial/bare ratio is what the trial machinery (collision queries,
screening, feature extraction, Python loops) costs on top of the physics. It also projects the wall
time of the default database (DEFAULT_TRIALS) on W worker processes.

    python scripts/bench_generate.py [--trials 400] [--workers 2]
"""

from __future__ import annotations

import argparse
import time

import mujoco
import numpy as np
from threadpoolctl import threadpool_limits

import taskgrasp_skill  # noqa: F401  (headless GL default)
from taskgrasp_skill.database.generate import DEFAULT_TRIALS
from taskgrasp_skill.hands import HAND_NAMES
from taskgrasp_skill.trials import TrialConfig, TrialRunner


class StepClock:
    """Wraps `mujoco.mj_step` to count the steps taken and the seconds spent inside it."""

    def __init__(self):
        self.steps, self.seconds = 0, 0.0
        self._original = mujoco.mj_step

    def __enter__(self) -> "StepClock":
        original = self._original

        def mj_step(m, d, nstep: int = 1) -> None:
            t = time.perf_counter()
            original(m, d, nstep)
            self.seconds += time.perf_counter() - t
            self.steps += nstep

        mujoco.mj_step = mj_step
        return self

    def __exit__(self, *exc) -> None:
        mujoco.mj_step = self._original


def trial_indices(hand: str, n: int) -> list[int]:
    """`n` trials as whole instances spread evenly over the default database's trials of `hand`."""
    per = TrialConfig().trials_per_instance
    blocks = np.linspace(0, DEFAULT_TRIALS[hand] // per - 1, max(1, n // per)).round().astype(int)
    return [int(b) * per + k for b in blocks for k in range(per)]


def bench_hand(hand: str, n: int) -> dict:
    runner = TrialRunner(hand)
    trials = trial_indices(hand, n)
    with StepClock() as clock:
        t0 = time.perf_counter()
        records = [runner.run(i) for i in trials]
        wall = time.perf_counter() - t0
    stable = sum(r.stable for r in records)
    return {"hand": hand, "trials": len(trials), "wall": wall, "trials_per_s": len(trials) / wall,
            "stable": stable, "steps": clock.steps, "bare": clock.seconds,
            "overhead": wall / clock.seconds if clock.seconds > 0 else float("nan")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=400, help="trials per hand (rounded to whole instances)")
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    with threadpool_limits(1):
        rows = [bench_hand(h, args.trials) for h in HAND_NAMES]
    print(f"{'hand':6} {'trials/s/core':>13} {'stable':>7} {'steps':>8} {'trial s':>8} {'in mj_step s':>12} "
          f"{'trial/bare':>10}")
    total = 0.0
    for r in rows:
        print(f"{r['hand']:6} {r['trials_per_s']:13.1f} {r['stable']:7d} {r['steps']:8d} {r['wall']:8.2f} "
              f"{r['bare']:12.2f} {r['overhead']:9.2f}x")
        total += DEFAULT_TRIALS[r["hand"]] / r["trials_per_s"]
    print(f"default database ({sum(DEFAULT_TRIALS.values())} trials) projected on {args.workers} workers: "
          f"{total / args.workers / 60:.1f} min (target 20 min: ratio {total / args.workers / 60 / 20:.2f}); "
          f"trial overhead target 2x")


if __name__ == "__main__":
    main()
