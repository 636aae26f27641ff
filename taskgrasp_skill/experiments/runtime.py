"""The runtime table: each expensive step measured in the run, beside the paper's figures (Sec. VI-E, VII).

The paper's numbers come from an unoptimised MATLAB implementation on a 2.4 GHz Core 2 Duo (OS X 10.6):
SOM discretisation of the 1,594 x 20-D human fcon 12.31 s, GP-LVM discretisation 97.43 s, and BN inference
"a fraction of a second". Ours: one process, one BLAS thread, on the machine that ran the report.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

__all__ = ["PAPER_RUNTIME", "runtime_table"]

PAPER_RUNTIME = {"som_fcon_s": 12.31, "gplvm_fcon_s": 97.43, "query_s": "< 1 s (\"a fraction of a second\")"}


def _median(values: Sequence[float]) -> float:
    vals = [v for v in values if v is not None and np.isfinite(v)]
    return float(np.median(vals)) if vals else float("nan")


def runtime_table(trials: Sequence[object], finals: Sequence[object], fcon: object | None,
                  wall_seconds: float, workers: int) -> pd.DataFrame:
    """One row per measured step: what, how many times, the median (or single) seconds, the paper's value."""
    rows = []

    def add(step: str, seconds: float, count: int, paper: object = "-", note: str = "") -> None:
        rows.append({"step": step, "seconds": seconds, "count": count, "paper": paper, "note": note})

    if fcon is not None:
        som, gpl = fcon.timings["som_fcon_s"], fcon.timings["gplvm_fcon_s"]
        shape = f"{fcon.n_train} x {fcon.truth.shape[1]}-D human fcon"
        add("SOM discretisation of fcon", som, 1, PAPER_RUNTIME["som_fcon_s"], shape)
        add("GP-LVM discretisation of fcon", gpl, 1, PAPER_RUNTIME["gplvm_fcon_s"], shape)
        add("ratio GP-LVM / SOM", gpl / som if som > 0 else float("nan"), 1, round(97.43 / 12.31, 2), "")
        add("naive Bayes fit, SOM fcon (all discretisers + structure)", fcon.timings["nb_som_fit_s"], 1)
        add("naive Bayes fit, GP-LVM fcon", fcon.timings["nb_gplvm_fit_s"], 1)
        add("GP regression fit (ML-II)", fcon.timings["gp_fit_s"], 1, "-", f"{fcon.n_train} cases, 11-D -> 20-D")
    add("HITON-MB + SVM feature selection, per trial", _median([t.timings["select_s"] for t in trials]), len(trials),
        "-", "discretises all 11 features, then selects")
    add("BN fit on selected features (discretisation + structure + CPTs), per trial",
        _median([t.timings["bn_fit_s"] for t in trials]), len(trials))
    add("BN structure + CPT learning only, selected features",
        _median([f.timings["structure_selected_s"] for f in finals]), len(finals), "-", "no discretisation")
    add("BN structure + CPT learning only, all 12 variables",
        _median([f.timings["structure_full_s"] for f in finals]), len(finals), "-",
        "worst case O(n^2 2(n-1)!) in the paper")
    add("BN inference, one query p(T | x), selected network", _median([f.timings["query_selected_s"] for f in finals]),
        len(finals), PAPER_RUNTIME["query_s"], "single observation, soft evidence, exact junction tree")
    add("BN inference, one query p(T | x), all-feature network", _median([f.timings["query_full_s"] for f in finals]),
        len(finals), PAPER_RUNTIME["query_s"])
    add("BN inference, batch path, per test row", _median([t.timings["bn_predict_per_row_s"] for t in trials]),
        len(trials))
    add("KLR fit incl. 10-fold CV grid, full observation, per trial", _median([t.timings["klr_fit_s"] for t in trials]),
        len(trials), "-", "Nystroem KLR, grid of eta x bandwidth")
    partial = [t.timings["klr_partial_fit_s"] for t in trials if "klr_partial_fit_s" in t.timings]
    add("KLR fit incl. CV, partial observation, per trial (when C was selected)", _median(partial), len(partial))
    add("whole evaluation run (wall clock)", wall_seconds, 1, "-", f"{workers} worker processes")
    return pd.DataFrame(rows, columns=["step", "seconds", "count", "paper", "note"])
