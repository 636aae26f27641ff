"""The benchmark's report: per hand, policy and true task the rates with 95% intervals, where success was
lost, paired differences between policies, a chart, the outcomes as Parquet, and the run's settings."""

from __future__ import annotations

import itertools
import json
import platform
from collections.abc import Sequence
from importlib import metadata
from pathlib import Path

import matplotlib.pyplot as plt
import pandas as pd

from taskgrasp_skill._version import __version__
from taskgrasp_skill.benchmark.protocol import LOSS_CAUSES, BenchmarkConfig, loss_cause, mcnemar_exact, wilson
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.io import atomic_write_bytes, atomic_write_text
from taskgrasp_skill.tutor import AFFORDING_CLASSES

LIBRARIES = ("mujoco", "robosuite", "numpy", "scipy", "pyAgrum", "scikit-learn", "gymnasium", "rerun-sdk")
RATES = (("goal inference", "goal_ok"), ("object", "object_ok"), ("held", "held"), ("task success", "success"))


def outcomes_table(rows: Sequence[dict]) -> pd.DataFrame:
    """One row per episode, with the derived columns the report counts (goal_ok, object_ok, loss)."""
    df = pd.DataFrame([{k: v for k, v in r.items() if k not in ("seconds", "task_probabilities")} for r in rows])
    df["goal_ok"] = df["inferred_task"] == df["true_task"]
    df["object_ok"] = [c in AFFORDING_CLASSES[t] for c, t in zip(df["object_class"], df["true_task"])]
    df["loss"] = [loss_cause(r, AFFORDING_CLASSES) for r in rows]
    df["chosen_affording"] = df["chosen_affording"].astype("object")
    df["rehearsed_held"] = df["rehearsed_held"].astype("object")
    return df


def _rate(k: int, n: int) -> str:
    lo, hi = wilson(k, n)
    return f"{k}/{n} {k / n:.0%} ({lo:.0%}-{hi:.0%})" if n else "-"


def _rates_table(df: pd.DataFrame) -> list[str]:
    """Markdown rows: the rates per true task and over all, each with its 95% Wilson interval."""
    lines = ["| true task | episodes | " + " | ".join(name for name, _ in RATES) + " |",
             "|---|---:|" + "---:|" * len(RATES)]
    groups = [(t, df[df["true_task"] == t]) for t in TASKS if (df["true_task"] == t).any()] + [("all", df)]
    for task, g in groups:
        lines.append(f"| {task} | {len(g)} | " + " | ".join(_rate(int(g[c].sum()), len(g)) for _, c in RATES) + " |")
    return lines


def _summary_table(df: pd.DataFrame, robots: Sequence[str], policies: Sequence[str]) -> list[str]:
    """Markdown rows: per hand and policy, goal inference and task success with intervals, and episode time."""
    lines = ["| hand | policy | episodes | goal inference | task success | mean episode (s) |",
             "|---|---|---:|---:|---:|---:|"]
    for robot, policy in itertools.product(robots, policies):
        g = df[(df["robot_hand"] == robot) & (df["policy"] == policy)]
        lines.append(f"| {robot} | {policy} | {len(g)} | {_rate(int(g['goal_ok'].sum()), len(g))} | "
                     f"{_rate(int(g['success'].sum()), len(g))} | {g['wall_seconds'].mean():.1f} |")
    return lines


def _losses_table(df: pd.DataFrame) -> list[str]:
    """Markdown rows: failed episodes counted by their first cause."""
    counts = df["loss"].value_counts()
    lines = ["| where success was lost | episodes |", "|---|---:|"]
    lines += [f"| {text} | {int(counts.get(key, 0))} |" for key, text in LOSS_CAUSES if counts.get(key, 0)]
    return lines if len(lines) > 2 else ["No episode failed."]


def _paired_table(df: pd.DataFrame, policies: Sequence[str]) -> list[str]:
    """Markdown rows: each pair of policies on the same episodes, wins, losses and McNemar's exact p."""
    lines = ["| hand | policy A | policy B | A succeeded, B not | B succeeded, A not | McNemar exact p |",
             "|---|---|---|---:|---:|---:|"]
    for robot in df["robot_hand"].unique():
        by = df[df["robot_hand"] == robot].pivot_table(index="seed", columns="policy", values="success", aggfunc="first")
        for a, b in itertools.combinations(policies, 2):
            both = by[[a, b]].dropna()
            wins, losses = int((both[a] & ~both[b]).sum()), int((~both[a] & both[b]).sum())
            lines.append(f"| {robot} | {a} | {b} | {wins} | {losses} | {mcnemar_exact(wins, losses):.3g} |")
    return lines


def plot_success(df: pd.DataFrame, policies: Sequence[str], path: Path) -> None:
    """A PNG: task success per hand and true task, a bar per policy with its 95% Wilson interval."""
    robots = list(df["robot_hand"].unique())
    fig, axes = plt.subplots(1, len(robots), figsize=(5.5 * len(robots), 4.2), squeeze=False, sharey=True)
    tasks = [t for t in TASKS if (df["true_task"] == t).any()] + ["all"]
    width = 0.8 / len(policies)
    for ax, robot in zip(axes[0], robots):
        for k, policy in enumerate(policies):
            g = df[(df["robot_hand"] == robot) & (df["policy"] == policy)]
            cells = [g if t == "all" else g[g["true_task"] == t] for t in tasks]
            rates = [c["success"].mean() if len(c) else 0.0 for c in cells]
            lows, highs = zip(*[wilson(int(c["success"].sum()), len(c)) if len(c) else (0.0, 0.0) for c in cells])
            x = [i + (k - (len(policies) - 1) / 2) * width for i in range(len(tasks))]
            ax.bar(x, rates, width, label=policy, yerr=[[r - lo for r, lo in zip(rates, lows)],
                                                         [hi - r for r, hi in zip(rates, highs)]], capsize=3)
        ax.set_xticks(range(len(tasks)), [t.replace("_", " ") for t in tasks], rotation=20)
        ax.set_ylim(0, 1.05)
        ax.set_title(f"{robot}: task success (95% Wilson intervals)")
        ax.grid(axis="y", alpha=0.3)
    axes[0][0].set_ylabel("share of episodes")
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(policies), frameon=False)
    fig.tight_layout(rect=(0, 0.08, 1, 1))  # room for the legend under the panels
    tmp = path.with_suffix(".tmp.png")
    fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
    atomic_write_bytes(path, tmp.read_bytes())
    tmp.unlink()


def _versions() -> dict[str, str]:
    out = {"python": platform.python_version(), "taskgrasp-skill": __version__}
    for lib in LIBRARIES:
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[lib] = "not installed"
    return out


def write_report(out_dir: str | Path, rows: Sequence[dict], config: BenchmarkConfig, run: dict) -> Path:
    """report.md, success.png, outcomes.parquet and run.json in `out_dir`; returns the report's path.

    Args:
        out_dir: the run's folder.
        rows: every episode's outcome (`run_benchmark`'s result).
        config: what the run measured.
        run: how it ran: workers, executor, cores, demonstrations file, the machine probe before and after
            (seconds), probe steps.
    """
    out = Path(out_dir)
    df = outcomes_table(rows)
    df.to_parquet(out / "outcomes.tmp.parquet", index=False)
    (out / "outcomes.tmp.parquet").replace(out / "outcomes.parquet")
    plot_success(df, config.policies, out / "success.png")
    versions = _versions()
    info = {"split": config.split, "scene": config.scene, "seeds": [config.seeds[0], config.seeds[-1]],
            "episodes": config.episodes,
            "robots": list(config.robots), "policies": list(config.policies), **run, "versions": versions}
    atomic_write_text(out / "run.json", json.dumps(info, indent=1, default=str))
    mean_episode = float(df["wall_seconds"].mean())
    lines = [f"# Benchmark of the imitation loop: split `{config.split}`", "",
             f"Seeds {config.seeds[0]}-{config.seeds[-1]} ({config.episodes} episodes per hand and policy), "
             f"the {config.scene} table, policies {', '.join(config.policies)}, demonstrations "
             f"`{run.get('demos', '?')}`; "
             f"{run['workers']} {'Ray tasks at once' if run.get('executor') == 'ray' else 'worker processes'} "
             f"on {run['cores']} cores. "
             f"Machine probe ({run['probe_steps']} env steps at rest): {run['probe_before']:.2f} s before, "
             f"{run['probe_after']:.2f} s after; mean episode {mean_episode:.1f} s wall "
             f"({mean_episode / max(run['probe_before'], 1e-9):.1f} probes).", "",
             "Each rate is given as successes/episodes, share and its 95% Wilson interval; a failed episode is "
             "put down to the first cause that explains it, in the loop's order.", "",
             "![Task success per hand and true task](success.png)", "",
             *_summary_table(df, config.robots, config.policies), ""]
    for robot in config.robots:
        for policy in config.policies:
            g = df[(df["robot_hand"] == robot) & (df["policy"] == policy)]
            lines += [f"## {robot}, policy {policy}", "", *_rates_table(g), "", *_losses_table(g), ""]
    if len(config.policies) > 1:
        lines += ["## Paired differences (the same episodes)", "", *_paired_table(df, config.policies), ""]
    lines += ["## Versions", "", ", ".join(f"{k} {v}" for k, v in versions.items()), ""]
    path = out / "report.md"
    atomic_write_text(path, "\n".join(lines))
    return path
