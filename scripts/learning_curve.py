"""Task success against practice: practise N episodes, learn from them, benchmark the networks alone, repeat.

For each N of --practice (e.g. 20 40 80) and for none: the robot's first N practice episodes (`taskgrasp practice`,
run once and reused), the shipped models' robot networks trained again from the database with that
experience (`train --experience`), and a benchmark of the `bn` policy (the networks' choice, no rehearsal)
on the split's first --episodes seeds. Writes OUT/curve.csv and OUT/curve.png (task success with its 95%
interval against N). Every step resumes: rerun the same command after an interruption.

    python scripts/learning_curve.py --db DB --robot sdh --practice 0 20 40 --split dev --episodes 40 --out OUT
"""

from __future__ import annotations

import argparse
import os
import shutil
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pandas as pd  # noqa: E402

from taskgrasp_skill.benchmark import BenchmarkConfig, run_benchmark, wilson  # noqa: E402
from taskgrasp_skill.benchmark.protocol import PRACTICE_SEEDS  # noqa: E402
from taskgrasp_skill.model_files import default_models_dir  # noqa: E402
from taskgrasp_skill.practice import run_practice  # noqa: E402
from taskgrasp_skill.practice.experience import METADATA, episode_file  # noqa: E402
from taskgrasp_skill.train import TrainConfig, train_models  # noqa: E402


def first_episodes(practice: Path, robot: str, n: int, out: Path) -> Path:
    """A practice folder holding only the first `n` episodes of `practice` (links, not copies)."""
    folder = out / robot
    folder.mkdir(parents=True, exist_ok=True)
    shutil.copy(practice / robot / METADATA, folder / METADATA)
    for seed in PRACTICE_SEEDS[:n]:
        link = episode_file(out, robot, seed)
        if not link.exists():
            os.symlink(episode_file(practice, robot, seed).resolve(), link)
    return out


def point(args: argparse.Namespace, n: int) -> dict:
    """One point of the curve: the models trained with the first n practice episodes, benchmarked."""
    out = Path(args.out)
    tag = f"{n}" if args.weight == 1.0 or n == 0 else f"{n}_w{args.weight:g}"  # no practice: no weight to name
    models = out / f"models_{tag}"
    if not (models / "manifest.json").exists():
        tmp = out / f".models_{tag}"
        shutil.rmtree(tmp, ignore_errors=True)
        shutil.copytree(default_models_dir(), tmp)  # the human networks and demonstrations as shipped
        experience = first_episodes(out / "practice", args.robot, n, out / f"practice_{n}") if n else None
        config = TrainConfig(experience_weight=args.weight)
        train_models(args.db, tmp, hands=[args.robot], experience=experience, progress=False, config=config)
        tmp.rename(models)
    config = BenchmarkConfig(robots=(args.robot,), policies=("bn",), split=args.split, episodes=args.episodes,
                             scene=args.scene)
    rows = run_benchmark(out / f"benchmark_{tag}", config, models_dir=models, workers=args.workers, progress=False)
    k = sum(r["success"] for r in rows)
    low, high = wilson(k, len(rows))
    return {"practice_episodes": n, "weight": args.weight, "episodes": len(rows), "task_success": k / len(rows),
            "low": low, "high": high}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--db", required=True, help="the grasp database the shipped models were trained on")
    p.add_argument("--robot", default="sdh", choices=("sdh", "armar"))
    p.add_argument("--practice", type=int, nargs="+", default=[0, 20, 40, 80], help="practice episodes per point")
    p.add_argument("--split", default="dev", choices=("dev", "test"))
    p.add_argument("--episodes", type=int, default=40, help="benchmark episodes per point")
    p.add_argument("--scene", default="staged", choices=("staged", "natural"))
    p.add_argument("--weight", type=float, default=1.0, help="database grasps one executed grasp counts as")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", required=True)
    args = p.parse_args()
    out = Path(args.out)
    most = max(args.practice)
    if most:
        run_practice(out / "practice", (args.robot,), most, workers=args.workers, scene=args.scene)
    curve = pd.DataFrame([point(args, n) for n in sorted({0, *args.practice})])  # always beside no practice
    name = "curve" if args.weight == 1.0 else f"curve_w{args.weight:g}"
    curve.to_csv(out / f"{name}.csv", index=False)
    fig, ax = plt.subplots(figsize=(5, 3.5))
    ax.errorbar(curve["practice_episodes"], curve["task_success"],
                yerr=[curve["task_success"] - curve["low"], curve["high"] - curve["task_success"]], marker="o",
                capsize=3)
    ax.set_xlabel("practice episodes learnt from")
    ax.set_ylabel(f"task success, bn ({args.split}, {args.episodes} episodes)")
    ax.set_ylim(0, 1)
    ax.set_title(f"{args.robot}: learning from its own grasps ({args.scene} table)")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / f"{name}.png", dpi=120)
    print(curve.to_string(index=False))


if __name__ == "__main__":
    main()
