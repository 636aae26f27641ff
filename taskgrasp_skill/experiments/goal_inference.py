"""Experiment I (Sec. VI-C, Algorithm VI.2, Fig. 10): task classification by BN and KLR, full and partial evidence.

One trial of (hand, task): a stratified 20% hold-out split; on the training rows, HITON-MB + SVM selects the
features (Algorithm VI.1), a TaskNetwork is learned on their discretisation, and KLR (10-fold CV over eta and
the bandwidth) is fitted on the continuous selected features. On the test rows: p(T = 1 | x) from the BN
with every selected feature observed (full) and with the constraint features left unobserved (partial: the
same network, C simply missing), and from KLR trained with (full) and without (partial) them.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import pandas as pd
from sklearn.metrics import roc_auc_score, roc_curve

from taskgrasp_skill.experiments.common import (
    EvalConfig,
    TaskData,
    derive_seed,
    klr_matrix,
    partial_features,
    stratified_split,
)

__all__ = ["FPR_GRID", "MODELS", "OBSERVATIONS", "SCORE_COLUMNS", "TrialResult", "auc_table", "plot_fig10",
           "roc_band", "roc_table", "run_trial", "scores_table", "summary_table"]

MODELS = ("bn", "klr")
OBSERVATIONS = ("full", "partial")
SCORE_COLUMNS = tuple(f"{m}_{o}" for m in MODELS for o in OBSERVATIONS)
FPR_GRID = np.linspace(0.0, 1.0, 101)
FULL_COLOUR, PARTIAL_COLOUR = "#d6337a", "#2c7fb8"  # the paper's pink (full) and blue (partial)


@dataclass
class TrialResult:
    """The test scores and fitted choices of one (hand, task, trial) of Algorithm VI.2."""

    hand: str
    task: str
    trial: int
    seed: int
    n_train: int
    selected: list[str]
    partial: list[str]
    arcs: list[tuple[str, str]]
    grasp_ids: np.ndarray
    labels: np.ndarray
    scores: dict[str, np.ndarray]  # SCORE_COLUMNS -> p(T = 1 | x) on the test rows
    klr_params: dict[str, dict] = field(default_factory=dict)
    timings: dict[str, float] = field(default_factory=dict)

    def auc(self, column: str) -> float:
        """ROC AUC of one score column on this trial's test rows."""
        return float(roc_auc_score(self.labels, self.scores[column]))


def _fit_klr(X: np.ndarray, y: np.ndarray, config: EvalConfig, seed: int):
    """KLRCV with the run's grid: bandwidth factors times sqrt(n_features) (inputs are standardised)."""
    from taskgrasp_skill.baselines import KLRCV

    bws = tuple(float(f * np.sqrt(X.shape[1])) for f in config.klr_bandwidth_factors)
    return KLRCV(etas=config.klr_etas, bandwidths=bws, cv=config.klr_cv, method="nystroem",
                 n_components=config.klr_components, random_state=seed).fit(X, y)


def run_trial(data: TaskData, trial: int, config: EvalConfig) -> TrialResult:
    """One trial of Algorithm VI.2 on one (hand, task) data set (runs in a worker process)."""
    from taskgrasp_skill.train import select_task_features, train_task_network

    seed = derive_seed(config.seed, "trial", data.hand, data.task, trial)
    y = np.asarray(data.features["T"], dtype=np.int64)
    train, test = stratified_split(y, config.holdout, seed)
    ftr = {k: v[train] for k, v in data.features.items()}
    fte = {k: v[test] for k, v in data.features.items()}
    timings: dict[str, float] = {}

    t = time.perf_counter()
    selected = select_task_features(ftr, data.hand, seed=seed)
    timings["select_s"] = time.perf_counter() - t
    t = time.perf_counter()
    net = train_task_network(ftr, data.hand, selected, seed=seed)
    timings["bn_fit_s"] = time.perf_counter() - t
    part = partial_features(selected)
    one = list(net.classes_).index(1)

    scores: dict[str, np.ndarray] = {}
    t = time.perf_counter()
    scores["bn_full"] = net.predict_proba({k: fte[k] for k in selected})[:, one]
    timings["bn_predict_per_row_s"] = (time.perf_counter() - t) / len(test)
    if part == selected:  # no C feature was selected: both observation conditions are the same evidence
        scores["bn_partial"] = scores["bn_full"]
    elif part:
        scores["bn_partial"] = net.predict_proba({k: fte[k] for k in part})[:, one]
    else:  # only C features were selected: without them the BN has nothing but its prior p(T)
        scores["bn_partial"] = np.full(len(test), float(net.posterior("T")[one]))

    klr_params: dict[str, dict] = {}
    t = time.perf_counter()
    full = _fit_klr(klr_matrix(ftr, selected), ftr["T"], config, seed)
    timings["klr_fit_s"] = time.perf_counter() - t
    scores["klr_full"] = full.predict_proba(klr_matrix(fte, selected))[:, 1]
    klr_params["full"] = dict(full.best_params_)
    if part == selected:
        scores["klr_partial"] = scores["klr_full"]
        klr_params["partial"] = klr_params["full"]
    elif part:
        t = time.perf_counter()
        klr_p = _fit_klr(klr_matrix(ftr, part), ftr["T"], config, seed)
        timings["klr_partial_fit_s"] = time.perf_counter() - t
        scores["klr_partial"] = klr_p.predict_proba(klr_matrix(fte, part))[:, 1]
        klr_params["partial"] = dict(klr_p.best_params_)
    else:  # no feature left: an uninformed classifier
        scores["klr_partial"] = np.full(len(test), 0.5)
        klr_params["partial"] = {}
    return TrialResult(data.hand, data.task, trial, seed, len(train), list(selected), part,
                       [tuple(a) for a in net.arcs], data.grasp_ids[test], y[test],
                       {k: np.asarray(v, dtype=np.float64) for k, v in scores.items()}, klr_params, timings)


def scores_table(results: list[TrialResult]) -> pd.DataFrame:
    """Every trial's test rows with their label and the four scores (the data behind every AUC)."""
    frames = []
    for r in results:
        frame = pd.DataFrame({"hand": r.hand, "task": r.task, "trial": r.trial, "grasp_id": r.grasp_ids.astype(str),
                              "label": r.labels.astype(np.int8)})
        for c in SCORE_COLUMNS:
            frame[c] = r.scores[c]
        frames.append(frame)
    return pd.concat(frames, ignore_index=True) if frames else pd.DataFrame(
        columns=["hand", "task", "trial", "grasp_id", "label", *SCORE_COLUMNS])


def auc_table(results: list[TrialResult]) -> pd.DataFrame:
    """One row per (hand, task, trial, model, observation): the AUC and what the model saw."""
    rows = []
    for r in results:
        for m in MODELS:
            for o in OBSERVATIONS:
                feats = r.selected if o == "full" else r.partial
                rows.append({"hand": r.hand, "task": r.task, "trial": r.trial, "model": m, "observation": o,
                             "auc": r.auc(f"{m}_{o}"), "n_train": r.n_train, "n_test": len(r.labels),
                             "features": " ".join(feats) if feats else "-"})
    return pd.DataFrame(rows, columns=["hand", "task", "trial", "model", "observation", "auc", "n_train", "n_test",
                                       "features"])


def summary_table(aucs: pd.DataFrame) -> pd.DataFrame:
    """Mean and standard deviation of the AUC over trials per (hand, task, model, observation)."""
    g = aucs.groupby(["hand", "task", "model", "observation"], sort=False)["auc"]
    out = g.agg(auc_mean="mean", auc_std=lambda a: float(np.std(a, ddof=0)), trials="count").reset_index()
    return out


def roc_band(labels: list[np.ndarray], scores: list[np.ndarray], grid: np.ndarray = FPR_GRID
             ) -> tuple[np.ndarray, np.ndarray]:
    """Mean and std over trials of the TPR interpolated on a common FPR grid (starting at TPR 0)."""
    tprs = []
    for y, s in zip(labels, scores):
        fpr, tpr, _ = roc_curve(y, s, drop_intermediate=False)
        interp = np.interp(grid, fpr, tpr)
        interp[0] = 0.0
        tprs.append(interp)
    tprs = np.asarray(tprs)
    return tprs.mean(axis=0), tprs.std(axis=0)


def roc_table(results: list[TrialResult], grid: np.ndarray = FPR_GRID) -> pd.DataFrame:
    """The mean ROC curves of Fig. 10 with their TPR standard deviation, per (hand, task, model, observation)."""
    rows = []
    keys = sorted({(r.hand, r.task) for r in results}, key=lambda k: (k[0], k[1]))
    for hand, task in keys:
        rs = [r for r in results if r.hand == hand and r.task == task]
        for c in SCORE_COLUMNS:
            mean, std = roc_band([r.labels for r in rs], [r.scores[c] for r in rs], grid)
            m, o = c.split("_")
            rows += [{"hand": hand, "task": task, "model": m, "observation": o, "fpr": f, "tpr_mean": a,
                      "tpr_std": b} for f, a, b in zip(grid, mean, std)]
    return pd.DataFrame(rows, columns=["hand", "task", "model", "observation", "fpr", "tpr_mean", "tpr_std"])


def plot_fig10(roc: pd.DataFrame, summary: pd.DataFrame, hand: str, tasks: list[str], trials: int,
               path: str) -> None:
    """Fig. 10 for one hand: rows BN and KLR, one column per task; mean ROC +- 2 std, AUC mean +- std."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, len(tasks), figsize=(3.0 * len(tasks), 6.4), squeeze=False, sharex=True,
                             sharey=True)
    for i, model in enumerate(MODELS):
        for j, task in enumerate(tasks):
            ax = axes[i, j]
            ax.plot([0, 1], [0, 1], ls=":", c="0.6", lw=0.8)
            sel = roc[(roc.hand == hand) & (roc.task == task) & (roc.model == model)]
            text = []
            for obs, colour in (("full", FULL_COLOUR), ("partial", PARTIAL_COLOUR)):
                cur = sel[sel.observation == obs]
                if cur.empty:
                    continue
                f, m, s = cur.fpr.to_numpy(), cur.tpr_mean.to_numpy(), cur.tpr_std.to_numpy()
                ax.fill_between(f, np.clip(m - 2 * s, 0, 1), np.clip(m + 2 * s, 0, 1), color=colour, alpha=0.18,
                                lw=0)
                ax.plot(f, m, color=colour, lw=1.6, label=obs)
                row = summary[(summary.hand == hand) & (summary.task == task) & (summary.model == model)
                              & (summary.observation == obs)]
                text.append(f"{obs}: {row.auc_mean.iloc[0]:.3f} ± {row.auc_std.iloc[0]:.3f}")
            if sel.empty:
                ax.text(0.5, 0.5, "skipped\n(too few positives)", ha="center", va="center", fontsize=9, c="0.4")
            else:
                ax.text(0.97, 0.04, "AUC\n" + "\n".join(text), ha="right", va="bottom", fontsize=8,
                        bbox=dict(boxstyle="round,pad=0.3", fc="white", ec="0.8", alpha=0.9))
            ax.set_xlim(0, 1)
            ax.set_ylim(0, 1.01)
            ax.set_aspect("equal")
            if i == 0:
                ax.set_title(task.replace("_", " "), fontsize=11)
            if j == 0:
                ax.set_ylabel(f"{model.upper()}\ntrue positive rate")
            if i == 1:
                ax.set_xlabel("false positive rate")
    handles = [plt.Line2D([], [], color=FULL_COLOUR, lw=2, label="full observation"),
               plt.Line2D([], [], color=PARTIAL_COLOUR, lw=2, label="partial (no C features)")]
    fig.legend(handles=handles, loc="upper right", ncol=2, fontsize=9, frameon=False)
    fig.suptitle(f"Fig. 10 (ours), {hand} hand: mean ROC over {trials} trials of 20% hold-out, "
                 "shaded ±2 std of TPR", x=0.01, ha="left", fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 0.95))
    fig.savefig(path, dpi=110)
    plt.close(fig)
