"""Table I: stable labelled grasps and positives per task for each hand, ours beside the paper's."""

from __future__ import annotations

import os
from collections.abc import Sequence

import pandas as pd

from taskgrasp_skill.database import PAPER_TABLE_ONE, table_one
from taskgrasp_skill.features import TASKS

__all__ = ["table_one_frame", "table_one_markdown"]


def table_one_frame(db_dir: str | os.PathLike, hands: Sequence[str]) -> pd.DataFrame:
    """Rows (hand, source = ours | paper) with the total and the positives N of each task (sample size 2N)."""
    ours = table_one(db_dir, list(hands))
    rows = []
    for hand in hands:
        row = {"hand": hand, "source": "ours", "total": int(ours.loc[hand, "total"])}
        row.update({t: int(ours.loc[hand, t]) if t in ours.columns else 0 for t in TASKS})
        rows.append(row)
        if hand in PAPER_TABLE_ONE:
            rows.append({"hand": hand, "source": "paper", **PAPER_TABLE_ONE[hand]})
    return pd.DataFrame(rows, columns=["hand", "source", "total", *TASKS])


def table_one_markdown(df: pd.DataFrame) -> str:
    """The table in the paper's layout (positives as N*2) as Markdown."""
    head = "| hand | source | total | " + " | ".join(t.replace("_", " ") for t in TASKS) + " |"
    sep = "|" + "---|" * (3 + len(TASKS))
    lines = [head, sep]
    for _, r in df.iterrows():
        lines.append(f"| {r['hand']} | {r['source']} | {int(r['total'])} | "
                     + " | ".join(f"{int(r[t])}*2" for t in TASKS) + " |")
    return "\n".join(lines)
