"""Benchmark EpisodeRecorder.log_state on an ~80-body model against one mj_step of the same model.

The model: a floor, F free boxes/spheres/capsules dropping onto it, and C hinge chains of L links
(default 20 + 6 x 10 = 80 moving bodies, 81 with the world). Timed in one run, on one core:
  * mj_step (median per call over the episode);
  * log_state as called in an episode (append to the buffer; per-call median and mean);
  * the whole episode's logging cost including the column flushes and the final flush to disk,
    divided by the number of steps (this is what an episode really pays per step);
  * for comparison, the naive path: one rr.log(Transform3D) per moving body per step.

    python scripts/bench_record.py [--steps 400] [--free 20] [--chains 6] [--links 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import tempfile
import time
import uuid
from pathlib import Path

import mujoco
import numpy as np
import rerun as rr

from taskgrasp_skill.record import EpisodeRecorder


def build_model(n_free: int, n_chains: int, n_links: int) -> mujoco.MjModel:
    """A floor, free objects of mixed primitive types and hinge chains of capsules."""
    shapes = ['type="box" size="0.03 0.02 0.04"', 'type="sphere" size="0.03"', 'type="capsule" size="0.02 0.03"']
    parts = ['<geom name="floor" type="plane" size="2 2 0.1"/>']
    for i in range(n_free):
        x, y = 0.15 * (i % 5) - 0.3, 0.15 * (i // 5) - 0.3
        parts.append(f'<body name="obj{i}" pos="{x} {y} {0.1 + 0.05 * i}"><freejoint/><geom {shapes[i % 3]}/></body>')
    for c in range(n_chains):
        chain = ""
        for k in reversed(range(n_links)):
            pos = f"0.6 {0.2 * c - 0.5} 0.8" if k == 0 else "0.08 0 0"
            chain = (
                f'<body name="c{c}_l{k}" pos="{pos}"><joint type="hinge" axis="0 1 0" damping="0.01"/>'
                f'<geom type="capsule" fromto="0 0 0 0.08 0 0" size="0.01"/>{chain}</body>'
            )
        parts.append(chain)
    xml = (
        '<mujoco><option timestep="0.002" integrator="implicitfast"/><worldbody>'
        + "".join(parts)
        + "</worldbody></mujoco>"
    )
    return mujoco.MjModel.from_xml_string(xml)


def bench_mj_step(model: mujoco.MjModel, steps: int) -> float:
    """Median seconds per mj_step over one episode from the initial state."""
    data = mujoco.MjData(model)
    times = np.empty(steps)
    for i in range(steps):
        t0 = time.perf_counter()
        mujoco.mj_step(model, data)
        times[i] = time.perf_counter() - t0
    return float(np.median(times))


def bench_recorder(model: mujoco.MjModel, steps: int, out: Path) -> tuple[float, float, float]:
    """(median log_state, mean log_state, whole-episode logging cost per step incl. flush/close) in seconds."""
    data = mujoco.MjData(model)
    rec = EpisodeRecorder(out)
    rec.log_scene(model)
    calls = np.empty(steps)
    logging = 0.0
    for i in range(steps):
        mujoco.mj_step(model, data)
        t0 = time.perf_counter()
        rec.log_state(data, i, data.time)
        calls[i] = time.perf_counter() - t0
        logging += calls[i]
    t0 = time.perf_counter()
    rec.close()
    logging += time.perf_counter() - t0
    return float(np.median(calls)), float(np.mean(calls)), logging / steps


def bench_naive(model: mujoco.MjModel, steps: int, out: Path) -> float:
    """Seconds per step of logging each moving body's Transform3D with its own rr.log call."""
    data = mujoco.MjData(model)
    rec = rr.RecordingStream("bench_naive", recording_id=uuid.uuid4().hex)
    rec.set_log_time_enabled(False)
    rec.save(out)
    moving = [b for b in range(model.nbody) if model.body_weldid[b] != 0]
    paths = [f"world/body{b}" for b in moving]
    total = 0.0
    for i in range(steps):
        mujoco.mj_step(model, data)
        t0 = time.perf_counter()
        rec.set_time("step", sequence=i)
        rec.set_time("sim_time", duration=data.time)
        for b, path in zip(moving, paths):
            q = data.xquat[b]
            rec.log(path, rr.Transform3D(translation=data.xpos[b], quaternion=[q[1], q[2], q[3], q[0]]))
        total += time.perf_counter() - t0
    t0 = time.perf_counter()
    rec.flush()
    rec.disconnect()
    total += time.perf_counter() - t0
    return total / steps


def main() -> None:
    """Parse arguments, run the benchmarks, print a table."""
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--free", type=int, default=20)
    ap.add_argument("--chains", type=int, default=6)
    ap.add_argument("--links", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()

    model = build_model(args.free, args.chains, args.links)
    n_moving = int(np.sum(model.body_weldid != 0))
    print(f"model: {model.nbody} bodies ({n_moving} moving), {model.ngeom} geoms; {args.steps} steps per episode")
    with tempfile.TemporaryDirectory() as tmp:
        step_t, med_t, mean_t, ep_t, naive_t = [], [], [], [], []
        for r in range(args.repeats):
            step_t.append(bench_mj_step(model, args.steps))
            med, mean, episode = bench_recorder(model, args.steps, Path(tmp) / f"rec{r}.rrd")
            med_t.append(med)
            mean_t.append(mean)
            ep_t.append(episode)
            naive_t.append(bench_naive(model, args.steps, Path(tmp) / f"naive{r}.rrd"))
        size = (Path(tmp) / "rec0.rrd").stat().st_size
    mj = float(np.median(step_t))
    rows = [
        ("mj_step (median)", mj),
        ("log_state per call (median)", float(np.median(med_t))),
        ("log_state per call (mean, incl. periodic flushes)", float(np.median(mean_t))),
        ("episode logging per step (incl. close)", float(np.median(ep_t))),
        ("naive: one rr.log per body, per step", float(np.median(naive_t))),
    ]
    for name, t in rows:
        print(f"{name:<52s} {t * 1e6:10.1f} us   {t / mj:8.1f} x mj_step")
    print(f"file size: {size / 1e6:.2f} MB for one episode (medians over {args.repeats} repeats)")


if __name__ == "__main__":
    main()
