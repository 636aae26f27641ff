"""Benchmark the benchmark: episodes per second with one worker, and with W on the process pool and on Ray.

Runs the same dev episodes (the `bn` policy, shipped models) four times into fresh folders: one worker
(the baseline), W worker processes, W Ray tasks at once on a local Ray of W CPUs that the run starts, and
the same on a Ray already running (as a user's cluster would be, its start not timed); prints each one's
wall time and its speed-up over the baseline measured in this run, beside the target 0.8 W, and checks that
the runs' outcomes agree. The machine probe is timed before and after, so a run slowed by other work shows.

    python scripts/bench_benchmark.py [--episodes 8] [--workers 2] [--robots sdh armar]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

import ray

import taskgrasp_skill  # noqa: F401  (headless GL default)
from taskgrasp_skill.benchmark import BenchmarkConfig, run_benchmark
from taskgrasp_skill.benchmark.runner import machine_probe
from taskgrasp_skill.model_files import default_models_dir

TIMINGS = ("wall_seconds", "seconds")  # what may differ between two runs of the same episodes


def _timed(out: Path, config: BenchmarkConfig, workers: int, executor: str) -> tuple[float, list[dict]]:
    """Wall seconds of one run of `config`, and its episodes."""
    t0 = time.perf_counter()
    rows = run_benchmark(out, config, workers=workers, progress=False, executor=executor)
    return time.perf_counter() - t0, rows


def _same(a: list[dict], b: list[dict]) -> bool:
    """Whether two runs' episodes agree in everything but their timings."""
    strip = [{k: v for k, v in r.items() if k not in TIMINGS} for r in a + b]
    return strip[: len(a)] == strip[len(a):]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--episodes", type=int, default=8, help="episodes per hand")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--robots", nargs="+", default=["sdh", "armar"])
    args = ap.parse_args()
    config = BenchmarkConfig(robots=tuple(args.robots), policies=("bn",), split="dev", episodes=args.episodes)
    n = len(config.robots) * args.episodes
    probe_before = machine_probe(default_models_dir())
    with tempfile.TemporaryDirectory() as tmp:
        base, rows = _timed(Path(tmp) / "one", config, 1, "process")
        print(f"{n} episodes, 1 worker: {base:.1f} s ({base / n:.2f} s an episode)  [baseline]")
        for executor, label in (("process", "process pool"), ("ray", "Ray, started by the run"),
                                ("ray", "Ray, already running")):
            if label == "Ray, already running":  # a user's cluster: ray.init done before, not timed
                ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
            wall, other = _timed(Path(tmp) / label.replace(" ", "_"), config, args.workers, executor)
            print(f"{n} episodes, {args.workers} workers, {label}: {wall:.1f} s; speed-up {base / wall:.2f}x "
                  f"(target {0.8 * args.workers:.1f}x); outcomes {'equal' if _same(rows, other) else 'DIFFER'}")
        ray.shutdown()
    print(f"machine probe: {probe_before:.2f} s before, {machine_probe(default_models_dir()):.2f} s after")


if __name__ == "__main__":
    main()
