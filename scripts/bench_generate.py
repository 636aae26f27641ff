"""Benchmark grasp-trial generation: trials per second per core, and trial overhead over bare stepping.

For each hand, runs N trials in one process (BLAS capped to one thread), then re-simulates the same
number of physics steps with bare `mj_step` on the same worlds, so the ratio shows what the trial
machinery (collision queries, screening, feature extraction, Python loops) costs beyond the physics.
It also projects the wall time of the default database (DEFAULT_TRIALS) on W worker processes.

    python scripts/bench_generate.py [--trials 200] [--workers 2]
"""

from __future__ import annotations

import argparse
import time

import mujoco
from threadpoolctl import threadpool_limits

import taskgrasp_skill  # noqa: F401  (headless GL default)
from taskgrasp_skill.database.generate import DEFAULT_TRIALS
from taskgrasp_skill.hands import HAND_NAMES
from taskgrasp_skill.trials import TrialRunner


class CountingRunner(TrialRunner):
    """A TrialRunner that counts the physics steps its worlds take."""

    def _load(self, cls, seed):
        super()._load(cls, seed)
        world = self.world
        if not getattr(world, "_counted", False):
            original = world.step
            world.steps_taken = 0

            def step(n: int = 1) -> None:
                world.steps_taken += n
                original(n)

            world.step = step
            world._counted = True
            self.worlds = getattr(self, "worlds", []) + [world]


def bench_hand(hand: str, n: int) -> dict:
    runner = CountingRunner(hand)
    t0 = time.perf_counter()
    records = [runner.run(i) for i in range(n)]
    wall = time.perf_counter() - t0
    steps = sum(w.steps_taken for w in runner.worlds)
    # bare stepping: the same number of steps on the same worlds, from a held-object-like state
    t1 = time.perf_counter()
    per_world = max(1, steps // len(runner.worlds))
    for w in runner.worlds:
        w.reset()
        for _ in range(per_world):
            mujoco.mj_step(w.model, w.data)
    bare = time.perf_counter() - t1
    stable = sum(r.stable for r in records)
    return {"hand": hand, "trials": n, "wall": wall, "trials_per_s": n / wall, "stable": stable,
            "steps": steps, "bare": bare, "overhead": wall / bare if bare > 0 else float("nan")}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--workers", type=int, default=2)
    args = ap.parse_args()
    with threadpool_limits(1):
        rows = [bench_hand(h, args.trials) for h in HAND_NAMES]
    print(f"{'hand':6} {'trials/s/core':>13} {'stable':>7} {'steps':>8} {'trial s':>8} {'bare mj_step s':>14} "
          f"{'trial/bare':>10}")
    total = 0.0
    for r in rows:
        print(f"{r['hand']:6} {r['trials_per_s']:13.1f} {r['stable']:7d} {r['steps']:8d} {r['wall']:8.2f} "
              f"{r['bare']:14.2f} {r['overhead']:10.2f}x")
        total += DEFAULT_TRIALS[r["hand"]] / r["trials_per_s"]
    print(f"default database ({sum(DEFAULT_TRIALS.values())} trials) projected on {args.workers} workers: "
          f"{total / args.workers / 60:.1f} min (target 20 min: ratio {total / args.workers / 60 / 20:.2f})")


if __name__ == "__main__":
    main()
