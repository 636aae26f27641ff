"""HITON-MB and the SVM wrapper against scipy, sklearn and known networks."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pyagrum as gum
import pytest
from scipy.stats import chi2, chi2_contingency
from sklearn.metrics import mutual_info_score
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.svm import LinearSVC

from taskgrasp_skill.exceptions import InvalidInputError, UnknownNameError
from taskgrasp_skill.selection import CITest, g2_test, hiton_mb, hiton_pc, select_features, svm_backward


def random_bn(seed: int, n_vars: int, max_parents: int = 2) -> gum.BayesNet:
    """A random DAG, cardinalities 2-3, Dirichlet(0.3) CPTs in which every parent matters.

    A CPT is redrawn until changing any single parent moves some row by total variation >= 0.3,
    so the network is faithful enough for a finite-sample test to see every arc.
    """
    rng = np.random.default_rng(seed)
    names = [f"V{i}" for i in range(n_vars)]
    bn = gum.BayesNet("random")
    for n in names:
        bn.add(gum.RangeVariable(n, n, 0, int(rng.integers(2, 4)) - 1))
    for i, child in enumerate(names[1:], start=1):
        n_par = min(i, int(rng.integers(0, max_parents + 1)))
        for parent in rng.choice(names[:i], size=n_par, replace=False):
            bn.addArc(str(parent), child)
    for n in names:
        cpt = bn.cpt(n)
        shape = cpt.toarray().shape
        while True:
            rows = rng.dirichlet(np.full(shape[-1], 0.3), size=int(np.prod(shape[:-1])))
            table = ((rows + 0.03) / (1 + 0.03 * shape[-1])).reshape(shape)
            effects = [
                0.5 * np.abs(np.diff(table, axis=ax)).sum(axis=-1).max() for ax in range(len(shape) - 1)
            ]
            if min(effects, default=1.0) >= 0.3:
                break
        cpt.fillWith(table.ravel().tolist())
    return bn


def sample(bn: gum.BayesNet, n: int, seed: int) -> pd.DataFrame:
    """n rows drawn from bn by pyAgrum, as integer codes in the order V0, V1, ..."""
    gum.initRandom(seed)
    gen = gum.BNDatabaseGenerator(bn)
    gen.drawSamples(n)
    names = sorted(bn.names(), key=lambda s: int(s[1:]))
    return gen.to_pandas()[names].astype(int)


def true_blanket(bn: gum.BayesNet, target: str) -> set[str]:
    """Parents, children and the children's other parents, read off the graph."""
    name = lambda i: bn.variable(i).name()  # noqa: E731
    parents = {name(p) for p in bn.parents(target)}
    children = {name(c) for c in bn.children(target)}
    spouses = {name(p) for c in bn.children(target) for p in bn.parents(c)} - {target}
    return parents | children | spouses


def g2_reference(codes: np.ndarray, x: int, y: int, z: list[int]) -> tuple[float, int]:
    """G^2 summed over strata with scipy's log-likelihood chi2_contingency; df by explicit loops."""
    stat, dof = 0.0, 0
    keys = [()] if not z else sorted({tuple(r) for r in codes[:, z]})
    for key in keys:
        rows = codes if not z else codes[np.all(codes[:, z] == key, axis=1)]
        xs, ys = np.unique(rows[:, x]), np.unique(rows[:, y])
        if len(xs) < 2 or len(ys) < 2:
            continue  # a constant row or column carries no statistic and no degree of freedom
        table = np.array([[np.sum((rows[:, x] == a) & (rows[:, y] == b)) for b in ys] for a in xs])
        stat += chi2_contingency(table, correction=False, lambda_="log-likelihood")[0]
        dof += (len(xs) - 1) * (len(ys) - 1)
    return stat, dof


@pytest.mark.parametrize("z", [[], [2], [2, 3]])
def test_g2_matches_scipy_per_stratum(z: list[int]) -> None:
    rng = np.random.default_rng(1)
    n = 600
    a = rng.integers(0, 3, n)
    c = rng.integers(0, 2, n)
    d = rng.integers(0, 3, n)
    b = (a + c + rng.integers(0, 2, n)) % 4
    b[(c == 1) & (b == 3)] = 0  # a structurally empty cell: exercises the zero-cell correction
    codes = np.c_[a, b, c, d]
    stat, dof, p = g2_test(codes, 0, 1, z, [3, 4, 2, 3])
    ref_stat, ref_dof = g2_reference(codes, 0, 1, z)
    assert stat == pytest.approx(ref_stat, rel=1e-10)
    assert dof == ref_dof
    assert p == pytest.approx(chi2.sf(ref_stat, ref_dof), rel=1e-9)


def test_unconditional_g2_is_2n_mutual_information() -> None:
    rng = np.random.default_rng(2)
    x = rng.integers(0, 4, 1000)
    y = (x // 2 + rng.integers(0, 2, 1000)) % 3
    stat, _, _ = g2_test(np.c_[x, y], 0, 1)
    assert stat == pytest.approx(2 * 1000 * mutual_info_score(x, y), rel=1e-10)


def test_unreliable_tests_count_as_dependent() -> None:
    rng = np.random.default_rng(3)
    codes = rng.integers(0, 8, size=(60, 3))  # independent, but 60 rows for ~49 * 8 dof
    test = CITest(codes, [8, 8, 8], alpha=0.05, min_samples_per_dof=5.0)
    assert test.pvalue(0, 1, [2]) == 0.0
    assert CITest(codes, [8, 8, 8], min_samples_per_dof=0.0).pvalue(0, 1, [2]) > 0.0


def test_hiton_mb_recovers_the_markov_blanket() -> None:
    precision, recall = [], []
    for seed in range(3):
        bn = random_bn(seed, 10)
        df = sample(bn, 20000, seed)
        for target in ("V3", "V6", "V9"):
            truth = true_blanket(bn, target)
            found = set(hiton_mb(df, target, alpha=0.01, max_k=3))
            if found:
                precision.append(len(found & truth) / len(found))
            if truth:
                recall.append(len(found & truth) / len(truth))
    assert np.mean(precision) >= 0.9, (precision, recall)
    assert np.mean(recall) >= 0.9, (precision, recall)


def test_hiton_pc_finds_parents_and_children() -> None:
    bn = gum.fastBN("A[3]->T[2]<-B[3];T->C[3]->D[2];E[2]")
    gum.initRandom(4)
    bn.generateCPTs()
    for n, rows in {"T": 9, "C": 2}.items():  # make the arcs into T and C strong
        shape = bn.cpt(n).toarray().shape
        rng = np.random.default_rng(0)
        table = rng.dirichlet(np.full(shape[-1], 0.2), size=rows)
        bn.cpt(n).fillWith(((table + 0.02) / (1 + 0.02 * shape[-1])).ravel().tolist())
    gum.initRandom(5)
    gen = gum.BNDatabaseGenerator(bn)
    gen.drawSamples(20000)
    df = gen.to_pandas()[["T", "A", "B", "C", "D", "E"]].astype(int)
    assert hiton_pc(df, "T") == ["A", "B", "C"]
    assert set(hiton_mb(df, "C")) == {"T", "D"}


def informative_table(seed: int = 0, n: int = 600) -> pd.DataFrame:
    """T is a function of X (4 states); N1, N2 are pure noise; Y is a noisy copy of T."""
    rng = np.random.default_rng(seed)
    x = rng.integers(0, 4, n)
    t = (x % 2).astype(int)
    y = np.where(rng.random(n) < 0.7, t, 1 - t)
    return pd.DataFrame({"T": t, "N1": rng.integers(0, 3, n), "X": x, "N2": rng.integers(0, 5, n), "Y": y})


def test_svm_backward_drops_noise_and_never_loses_accuracy() -> None:
    df = informative_table()
    kept = svm_backward(df, "T", ["N1", "X", "N2", "Y"])
    assert kept == ["X"]

    def accuracy(cols: list[str]) -> float:
        x = np.hstack([np.eye(df[c].max() + 1)[df[c]] for c in cols])
        folds = StratifiedKFold(5, shuffle=True, random_state=0)
        return cross_val_score(LinearSVC(max_iter=10_000, random_state=0), x, df["T"], cv=folds).mean()

    assert accuracy(kept) >= accuracy(["N1", "X", "N2", "Y"])
    assert svm_backward(df, "T", ["X"]) == ["X"]
    assert svm_backward(df, "T", []) == []


def test_select_features_is_hiton_then_svm_and_reproducible() -> None:
    df = informative_table(1, 1500)
    mb = hiton_mb(df, "T")
    assert "X" in mb and "N1" not in mb and "N2" not in mb
    assert select_features(df, "T", svm=False) == mb
    chosen = select_features(df, "T", random_state=3)
    assert chosen == select_features(df, "T", random_state=3)
    assert set(chosen) <= set(mb) and "X" in chosen


def test_bad_input_raises_typed_errors() -> None:
    df = informative_table()
    with pytest.raises(UnknownNameError, match="nope"):
        hiton_mb(df, "nope")
    with pytest.raises(UnknownNameError, match="nope"):
        svm_backward(df, "T", ["X", "nope"])
    with pytest.raises(InvalidInputError, match="cannot be a candidate"):
        svm_backward(df, "T", ["X", "T"])
    with pytest.raises(InvalidInputError, match="alpha"):
        hiton_mb(df, "T", alpha=1.5)
    with pytest.raises(InvalidInputError, match="max_k"):
        hiton_mb(df, "T", max_k=-1)
    with pytest.raises(InvalidInputError, match="two classes"):
        svm_backward(df.assign(T=0), "T", ["X", "Y"])
    with pytest.raises(InvalidInputError):
        hiton_mb(df.assign(X=df["X"] - 0.5), "T")
    with pytest.raises(InvalidInputError, match="repeat"):
        svm_backward(df, "T", ["X", "X"])
