"""`taskgrasp evaluate --quick` on a tiny database: the report's numbers recomputed from its own data files."""

from __future__ import annotations

import json
import re
import tempfile
from pathlib import Path

import matplotlib.image
import numpy as np
import pandas as pd
import pyarrow.compute as pc
import pyarrow.parquet as pq
import pytest
from sklearn.metrics import roc_auc_score

from taskgrasp_skill.cli import main
from taskgrasp_skill.database import PAPER_TABLE_ONE, generate
from taskgrasp_skill.exceptions import InvalidInputError, UnknownNameError
from taskgrasp_skill.experiments import EvalConfig, run_evaluation
from taskgrasp_skill.experiments.common import load_hand_table, task_data
from taskgrasp_skill.experiments.goal_inference import SCORE_COLUMNS, roc_band, run_trial
from taskgrasp_skill.experiments.likelihood_maps import sphere_grid
from taskgrasp_skill.experiments.networks import layered_layout
from taskgrasp_skill.features import TASKS

HANDS = ["human", "sdh"]
TRIALS = {"human": 300, "sdh": 300}


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    """A tiny real database: 300 trials of the human and the SDH hand (12 object instances each)."""
    out = tmp_path_factory.mktemp("db")
    generate(out, HANDS, trials=TRIALS, workers=2, progress=False)
    return out


@pytest.fixture(scope="module")
def report(db, tmp_path_factory):
    """The quick report, written through the command line."""
    out = tmp_path_factory.mktemp("report") / "report"
    assert main(["evaluate", "--db", str(db), "--out", str(out), "--quick", "--workers", "2", "--quiet"]) == 0
    return out


def _png_links(md: str) -> list[str]:
    return re.findall(r"!\[[^\]]*\]\(([^)]+)\)", md)


def test_every_figure_exists_is_linked_relative_and_is_not_blank(report):
    md = (report / "report.md").read_text()
    links = _png_links(md)
    names = {Path(p).name for p in links}
    assert {"fig08_networks.png", "fig10_human.png", "fig10_sdh.png", "fig11_human.png", "fig11_sdh.png",
            "fig12_fcon.png"} <= names
    for link in links:
        assert not Path(link).is_absolute()
        img = matplotlib.image.imread(report / link)[..., :3]
        assert img.shape[0] > 200 and img.shape[1] > 300
        # not blank: many pixels differ from the background and the picture has contrast
        background = np.median(img.reshape(-1, 3), axis=0)
        assert np.mean(np.abs(img - background).sum(axis=-1) > 0.1) > 0.01, link
        assert img.std() > 0.02, link


def test_the_report_names_no_machine_path(report, db):
    for path in [report / "report.md", report / "run.json", *(report / "tables").glob("*.csv")]:
        text = path.read_text()
        assert str(db) not in text and str(report) not in text and tempfile.gettempdir() not in text, path.name
    for link in re.findall(r"\]\(([^)#]+)\)", (report / "report.md").read_text()):
        assert (report / link).exists(), link


def test_table_one_equals_counts_from_the_rows(report, db):
    t1 = pd.read_csv(report / "tables" / "table1.csv")
    for hand in HANDS:
        # count straight from the chunk files, independently of the package's readers
        tables = [pq.read_table(p) for p in sorted((db / hand).glob("chunk-*.parquet"))]
        stable = [t.filter(pc.equal(t.column("status"), "stable")) for t in tables]
        labels = {task: np.concatenate([np.asarray(pc.fill_null(t.column(f"task_{task}"), False)) for t in stable])
                  for task in TASKS}
        labelled = np.logical_or.reduce(list(labels.values()))
        ours = t1[(t1.hand == hand) & (t1.source == "ours")].iloc[0]
        assert ours["total"] == labelled.sum()
        for task in TASKS:
            assert ours[task] == (labels[task] & labelled).sum()
        paper = t1[(t1.hand == hand) & (t1.source == "paper")].iloc[0]
        assert {k: int(paper[k]) for k in PAPER_TABLE_ONE[hand]} == PAPER_TABLE_ONE[hand]


def test_every_auc_equals_sklearn_on_the_stored_scores(report):
    aucs = pd.read_csv(report / "tables" / "goal_inference_auc.csv")
    scores = pd.read_parquet(report / "tables" / "goal_inference_scores.parquet")
    assert len(aucs) > 0 and set(aucs.hand) <= set(HANDS)
    groups = dict(tuple(scores.groupby(["hand", "task", "trial"])))
    for r in aucs.itertuples():
        rows = groups[(r.hand, r.task, r.trial)]
        assert len(rows) == r.n_test
        assert roc_auc_score(rows.label, rows[f"{r.model}_{r.observation}"]) == pytest.approx(r.auc, abs=1e-12)
    summary = pd.read_csv(report / "tables" / "goal_inference_summary.csv")
    for r in summary.itertuples():
        sel = aucs[(aucs.hand == r.hand) & (aucs.task == r.task) & (aucs.model == r.model)
                   & (aucs.observation == r.observation)].auc
        assert r.trials == len(sel) == 3
        assert r.auc_mean == pytest.approx(sel.mean(), abs=1e-9)
        assert r.auc_std == pytest.approx(sel.std(ddof=0), abs=1e-9)
    # the classifiers learned something: most mean full-observation AUCs are well above chance
    full = summary[summary.observation == "full"].auc_mean
    assert (full > 0.7).mean() > 0.5


def test_roc_curves_are_the_mean_of_the_stored_trials(report):
    roc = pd.read_csv(report / "tables" / "roc_curves.csv")
    scores = pd.read_parquet(report / "tables" / "goal_inference_scores.parquet")
    hand, task = scores.iloc[0][["hand", "task"]]
    sub = scores[(scores.hand == hand) & (scores.task == task)]
    trials = [g for _, g in sub.groupby("trial")]
    for col in SCORE_COLUMNS:
        m, o = col.split("_")
        cur = roc[(roc.hand == hand) & (roc.task == task) & (roc.model == m) & (roc.observation == o)]
        mean, std = roc_band([t.label.to_numpy() for t in trials], [t[col].to_numpy() for t in trials],
                             cur.fpr.to_numpy())
        np.testing.assert_allclose(cur.tpr_mean, mean, atol=1e-9)
        np.testing.assert_allclose(cur.tpr_std, std, atol=1e-9)
        assert cur.tpr_mean.iloc[-1] == pytest.approx(1.0) and np.all(np.diff(cur.tpr_mean) >= -1e-12)


def test_likelihood_maps_integrate_and_normalise_as_stated(report):
    summary = pd.read_csv(report / "tables" / "likelihood_maps.csv")
    for hand in HANDS:
        z = np.load(report / "tables" / f"likelihood_maps_{hand}.npz")
        grid = sphere_grid(len(z["lat"]), len(z["lon"]))
        np.testing.assert_allclose(z["areas"], grid.areas)
        assert z["areas"].sum() == pytest.approx(4 * np.pi, rel=1e-12)
        dens, p_obcl = z["density"], z["p_obcl"]
        done = np.all(np.isfinite(p_obcl), axis=1)
        assert done.any()
        integral = np.einsum("tcij,ij->tc", dens, z["areas"])
        np.testing.assert_allclose(z["integral"][done], integral[done], rtol=1e-10)
        L = dens / integral[..., None, None] * p_obcl[..., None, None]
        # each task's four class maps together integrate to one over the sphere, and p(obcl | task) sums to one
        np.testing.assert_allclose(np.einsum("tcij,ij->t", L[done], z["areas"]), 1.0, rtol=1e-9)
        np.testing.assert_allclose(p_obcl[done].sum(axis=1), 1.0, rtol=1e-9)
        # normalised across every task and class: L / max L, so the brightest cell is exactly 1
        np.testing.assert_allclose(z["normalised"][done], (L / np.nanmax(L))[done], rtol=1e-6, atol=1e-7)
        assert np.nanmax(z["normalised"]) == pytest.approx(1.0, abs=1e-6)
        assert float(z["maximum"]) == pytest.approx(np.nanmax(L), rel=1e-9)
        assert float(z["scale"]) == pytest.approx(np.nanpercentile(L, 99), rel=1e-9)  # the colour scale's top
        rows = summary[summary.hand == hand]
        for r in rows.itertuples():
            i, j = list(z["tasks"]).index(r.task), list(z["classes"]).index(r.obcl)
            assert r.p_obcl_given_task == pytest.approx(p_obcl[i, j], rel=1e-9)
            assert r.likelihood_integral == pytest.approx(p_obcl[i, j], rel=1e-6, abs=1e-12)


def test_fcon_summary_matches_the_per_case_errors(report):
    errors = pd.read_csv(report / "tables" / "fcon_errors.csv")
    summary = pd.read_csv(report / "tables" / "fcon_summary.csv").set_index("method")
    assert set(summary.index) == {"som", "gplvm", "gp", "mean"}
    for method, row in summary.iterrows():
        col = errors[f"error_{method}"]
        assert row["n_test"] == len(col) == pytest.approx(0.2 * (row["n_train"] + row["n_test"]), abs=1)
        assert row["mean"] == pytest.approx(col.mean(), rel=1e-9)
        assert row["std"] == pytest.approx(col.std(ddof=0), rel=1e-9)
    assert (errors.filter(like="error_") >= 0).all().all()


def test_findings_are_computed_from_the_tables(report):
    findings = pd.read_csv(report / "tables" / "findings.csv").set_index("key")
    assert set(findings.verdict) <= {"holds", "does not hold", "not testable"}
    summary = pd.read_csv(report / "tables" / "goal_inference_summary.csv")
    bn_full = summary[(summary.model == "bn") & (summary.observation == "full")].auc_mean
    row = findings.loc["fig10_bn_full_084"]
    assert f"min {bn_full.min():.3f}" in row.ours
    assert row.verdict == ("holds" if bn_full.min() >= 0.84 else "does not hold")
    fcon = pd.read_csv(report / "tables" / "fcon_summary.csv").set_index("method")["mean"]
    assert findings.loc["fig12_som_lower"].verdict == ("holds" if fcon["som"] < fcon["gplvm"] else "does not hold")
    runtime = pd.read_csv(report / "tables" / "runtime.csv").set_index("step")
    assert runtime.loc["SOM discretisation of fcon", "paper"] == "12.31"
    assert runtime.loc["whole evaluation run (wall clock)", "seconds"] < 180  # --quick stays under 3 minutes
    run = json.loads((report / "run.json").read_text())
    assert run["config"]["quick"] is True and run["config"]["trials"] == 3


def test_a_trial_is_reproducible_from_its_seed(db):
    table, _ = load_hand_table(db, "sdh")
    config = EvalConfig.make(quick=True, workers=1)
    data = task_data(table, "sdh", "handover", config.seed, config.max_rows)
    a, b = run_trial(data, 0, config), run_trial(data, 0, config)
    assert a.selected == b.selected and a.arcs == b.arcs
    for col in SCORE_COLUMNS:
        np.testing.assert_array_equal(a.scores[col], b.scores[col])
    c = run_trial(data, 1, config)
    assert set(c.grasp_ids) != set(a.grasp_ids)  # another trial holds out other rows


def test_layered_layout_puts_parents_above_children():
    arcs = [("T", "fvol"), ("T", "obcl"), ("obcl", "size"), ("size", "fvol")]
    pos = layered_layout(["T", "obcl", "size", "fvol", "npos"], arcs)
    for a, b in arcs:
        assert pos[a][1] > pos[b][1]
    assert pos["fvol"][1] == -3.0 and pos["npos"][1] == 0.0  # longest path decides the layer
    wide = layered_layout(["T", "a", "b", "c", "d", "e"], [("T", n) for n in "abcde"])
    xs = sorted(wide[n][0] for n in "abcde")
    assert min(np.diff(xs)) == pytest.approx(0.2) and {round(wide[n][1] + 1, 2) for n in "abcde"} == {-0.28, 0.28}


def test_bad_input_raises_typed_errors(tmp_path, db, capsys):
    with pytest.raises(InvalidInputError, match="no grasp database"):
        run_evaluation(tmp_path / "missing", tmp_path / "out", EvalConfig.make(quick=True, workers=1))
    with pytest.raises(UnknownNameError, match="unknown hand 'robot'"):
        EvalConfig.make(quick=True, hands=["robot"])
    with pytest.raises(InvalidInputError, match="no 'armar' hand"):
        run_evaluation(db, tmp_path / "out", EvalConfig.make(quick=True, workers=1, hands=["armar"]))
    with pytest.raises(InvalidInputError, match="trials"):
        EvalConfig.make(trials=0)
    assert main(["evaluate", "--db", str(tmp_path / "missing"), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    assert "no grasp database" in capsys.readouterr().err
    assert main(["evaluate", "--db", str(db), "--out", str(tmp_path / "o"), "--hand", "robot", "--quiet"]) == 2
    assert "unknown hand 'robot'" in capsys.readouterr().err
