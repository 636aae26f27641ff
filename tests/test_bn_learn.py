"""Structure and parameter learning against brute force, sklearn, pgmpy and known networks."""

from __future__ import annotations

import itertools
import logging
import os
import tempfile
import warnings

import numpy as np
import pandas as pd
import pyagrum as gum
import pytest
from sklearn.metrics import mutual_info_score

from taskgrasp_skill.bn.learn import (
    as_codes,
    chow_liu_arcs,
    fit_parameters,
    learn_bn,
    max_spanning_tree,
    mutual_information,
)
from taskgrasp_skill.exceptions import DimensionError, InvalidInputError, UnknownNameError

logging.getLogger("pgmpy").setLevel(logging.ERROR)


def random_bn(seed: int, n_vars: int, max_parents: int = 2, concentration: float = 0.4) -> gum.BayesNet:
    """A random DAG, cardinalities 2-4, Dirichlet(concentration) CPTs (small = strong dependencies)."""
    rng = np.random.default_rng(seed)
    names = [f"V{i}" for i in range(n_vars)]
    bn = gum.BayesNet("random")
    for n in names:
        bn.add(gum.RangeVariable(n, n, 0, int(rng.integers(2, 5)) - 1))
    for i, child in enumerate(names[1:], start=1):
        n_par = min(i, int(rng.integers(1, max_parents + 1)))
        for parent in rng.choice(names[:i], size=n_par, replace=False):
            bn.addArc(str(parent), child)
    for n in names:
        cpt = bn.cpt(n)
        shape = cpt.toarray().shape
        rows = rng.dirichlet(np.full(shape[-1], concentration), size=int(np.prod(shape[:-1])))
        rows = (rows + 0.02) / (1 + 0.02 * shape[-1])  # keep every cell estimable
        cpt.fillWith(rows.ravel().tolist())
    return bn


def sample(bn: gum.BayesNet, n: int, seed: int) -> pd.DataFrame:
    """n rows drawn from bn with pyAgrum's generator, as integer codes."""
    gum.initRandom(seed)
    gen = gum.BNDatabaseGenerator(bn)
    gen.drawSamples(n)
    return gen.to_pandas()[list(bn.names())].astype(int)


def arcs_by_name(bn: gum.BayesNet) -> set[tuple[str, str]]:
    """The network's arcs as (parent, child) names."""
    return {(bn.variable(a).name(), bn.variable(b).name()) for a, b in bn.arcs()}


def cpdag_shd(a: gum.BayesNet, b: gum.BayesNet) -> int:
    """Structural Hamming distance between the CPDAGs (pyAgrum EssentialGraph) of two networks."""

    def marks(bn: gum.BayesNet) -> dict[frozenset[str], object]:
        eg = gum.EssentialGraph(bn)
        name = lambda i: bn.variable(i).name()  # noqa: E731
        out: dict[frozenset[str], object] = {}
        for u, v in eg.arcs():
            out[frozenset((name(u), name(v)))] = (name(u), name(v))
        for u, v in eg.edges():
            out[frozenset((name(u), name(v)))] = "-"
        return out

    ma, mb = marks(a), marks(b)
    return sum(ma.get(p) != mb.get(p) for p in set(ma) | set(mb))


def bic(data: np.ndarray, cards: list[int], parents: dict[int, list[int]]) -> float:
    """BIC of a DAG by direct counting: ML log-likelihood - 0.5 log N * free parameters."""
    n = data.shape[0]
    total = 0.0
    for child, pa in parents.items():
        q = int(np.prod([cards[p] for p in pa])) if pa else 1
        cfg = np.zeros(n, dtype=np.int64)
        for p in pa:
            cfg = cfg * cards[p] + data[:, p]
        counts = np.bincount(cfg * cards[child] + data[:, child], minlength=q * cards[child])
        counts = counts.reshape(q, cards[child]).astype(float)
        row = counts.sum(axis=1, keepdims=True)
        nz = counts > 0
        total += float(np.sum(counts[nz] * np.log((counts / np.where(row > 0, row, 1))[nz])))
        total -= 0.5 * np.log(n) * (cards[child] - 1) * q
    return total


def test_mutual_information_matches_sklearn() -> None:
    rng = np.random.default_rng(0)
    x = rng.integers(0, 3, 500)
    y = (x + rng.integers(0, 2, 500)) % 4
    z = rng.integers(0, 2, 500)
    codes = np.c_[x, y, z]
    mi = mutual_information(codes, [3, 4, 2])
    for i, j in itertools.combinations(range(3), 2):
        assert mi[i, j] == pytest.approx(mutual_info_score(codes[:, i], codes[:, j]), abs=1e-12)
        assert mi[j, i] == mi[i, j]


def brute_force_max_tree(w: np.ndarray) -> float:
    """Weight of the best spanning tree by enumerating every (n-1)-edge subset."""
    n = w.shape[0]
    edges = list(itertools.combinations(range(n), 2))
    best = -np.inf
    for subset in itertools.combinations(edges, n - 1):
        parent = list(range(n))

        def find(i: int) -> int:
            while parent[i] != i:
                i = parent[i]
            return i

        ok = True
        for i, j in subset:
            ri, rj = find(i), find(j)
            if ri == rj:
                ok = False
                break
            parent[ri] = rj
        if ok:
            best = max(best, sum(w[i, j] for i, j in subset))
    return best


@pytest.mark.parametrize("seed", range(4))
def test_max_spanning_tree_matches_brute_force(seed: int) -> None:
    bn = random_bn(seed, 6)
    data = sample(bn, 400, seed).to_numpy()
    cards = [bn.variable(n).domainSize() for n in bn.names()]
    mi = mutual_information(data, cards)
    tree = max_spanning_tree(mi)
    assert len(tree) == 5
    assert sum(mi[i, j] for i, j in tree) == pytest.approx(brute_force_max_tree(mi), abs=1e-12)


def test_max_spanning_tree_spans_zero_weights() -> None:
    w = np.zeros((4, 4))
    w[0, 1] = w[1, 0] = 0.5
    tree = max_spanning_tree(w)
    assert len(tree) == 3 and (0, 1) in tree


def test_chow_liu_arcs_point_away_from_root() -> None:
    bn = random_bn(3, 7)
    data = sample(bn, 1000, 3).to_numpy()
    cards = [bn.variable(n).domainSize() for n in bn.names()]
    for root in (0, 4):
        arcs = chow_liu_arcs(data, cards, root)
        heads = [v for _, v in arcs]
        assert sorted(heads) == sorted(set(range(7)) - {root})  # one parent each, root has none
        assert sorted(tuple(sorted(a)) for a in arcs) == max_spanning_tree(mutual_information(data, cards))


def test_structure_recovery_improves_with_data() -> None:
    # Greedy hill climbing can stop in a local BIC optimum on one network, so the claim is about
    # the average over networks: the CPDAG distance is small at large N and falls as N grows.
    sizes = (200, 2000, 20000)
    shd = {n: [] for n in sizes}
    for seed in range(8):
        truth = random_bn(seed, 7)
        for n in sizes:
            df = sample(truth, n, 10 * seed + 1)
            cards = [truth.variable(c).domainSize() for c in df.columns]
            learned = learn_bn(df, cardinalities=cards, root="V0")
            shd[n].append(cpdag_shd(truth, learned))
    mean = {n: float(np.mean(v)) for n, v in shd.items()}
    assert mean[20000] <= mean[2000] <= mean[200], shd
    assert mean[20000] < 0.5 * mean[200], shd
    assert np.median(shd[20000]) == 0, shd


def test_hill_climb_improves_bic_over_the_start_tree() -> None:
    truth = random_bn(5, 7)
    df = sample(truth, 3000, 5)
    data = df.to_numpy()
    cards = [truth.variable(c).domainSize() for c in df.columns]
    learned = learn_bn(df, cardinalities=cards, root="V0")
    idx = {n: i for i, n in enumerate(df.columns)}
    parents = {i: [] for i in range(7)}
    for u, v in arcs_by_name(learned):
        parents[idx[v]].append(idx[u])
    tree_parents = {i: [] for i in range(7)}
    for u, v in chow_liu_arcs(data, cards, 0):
        tree_parents[v].append(u)
    assert bic(data, cards, parents) >= bic(data, cards, tree_parents) - 1e-9
    assert bic(data, cards, parents) >= bic(data, cards, {i: [] for i in range(7)})


def test_same_cpdag_as_pgmpy_hill_climbing_from_the_same_start() -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)
        from pgmpy.estimators import HillClimbSearch
        from pgmpy.models import DiscreteBayesianNetwork

    truth = random_bn(7, 6)
    df = sample(truth, 2000, 7)
    cards = [truth.variable(c).domainSize() for c in df.columns]
    ours = learn_bn(df, cardinalities=cards, root="V0")
    names = list(df.columns)
    start = DiscreteBayesianNetwork()
    start.add_nodes_from(names)
    start.add_edges_from((names[u], names[v]) for u, v in chow_liu_arcs(df.to_numpy(), cards, 0))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", FutureWarning)  # pgmpy 1.1 deprecates this import path
        dag = HillClimbSearch(df.astype(str)).estimate(
            scoring_method="bic-d", start_dag=start, show_progress=False
        )
    theirs = gum.BayesNet(ours)
    for a, b in list(theirs.arcs()):
        theirs.eraseArc(a, b)
    for u, v in dag.edges():
        theirs.addArc(u, v)
    assert cpdag_shd(ours, theirs) == 0


def expected_cpt(data: np.ndarray, cards: list[int], child: int, pa: list[int], prior: str, ess: float) -> np.ndarray:
    """Dirichlet-posterior-mean CPT by direct counting, axes (parents..., child)."""
    q = int(np.prod([cards[p] for p in pa])) if pa else 1
    cfg = np.zeros(data.shape[0], dtype=np.int64)
    for p in pa:
        cfg = cfg * cards[p] + data[:, p]
    counts = np.bincount(cfg * cards[child] + data[:, child], minlength=q * cards[child])
    counts = counts.reshape(q, cards[child]).astype(float)
    alpha = ess / (q * cards[child]) if prior == "bdeu" else ess
    table = (counts + alpha) / (counts + alpha).sum(axis=1, keepdims=True)
    return table.reshape([cards[p] for p in pa] + [cards[child]])


@pytest.mark.parametrize("prior, ess", [("bdeu", 1.0), ("bdeu", 10.0), ("smoothing", 0.5)])
def test_parameters_are_the_dirichlet_posterior_mean(prior: str, ess: float) -> None:
    truth = random_bn(2, 6)
    df = sample(truth, 500, 2)
    data = df.to_numpy()
    cards = [truth.variable(c).domainSize() + 1 for c in df.columns]  # one never-seen state each
    learned = learn_bn(df, cardinalities=cards, root="V0", prior=prior, ess=ess)
    idx = {n: i for i, n in enumerate(df.columns)}
    for name in df.columns:
        cpt = learned.cpt(name)
        assert cpt.variable(0).domainSize() == cards[idx[name]]  # unseen state kept
        axes = list(reversed(cpt.names))
        pa = [idx[a] for a in axes[:-1]]
        np.testing.assert_allclose(
            cpt.toarray(), expected_cpt(data, cards, idx[name], pa, prior, ess), atol=1e-12
        )
    refit = fit_parameters(learned, df, prior="smoothing", ess=2.0)
    assert arcs_by_name(refit) == arcs_by_name(learned)
    for name in df.columns:
        axes = list(reversed(refit.cpt(name).names))
        pa = [idx[a] for a in axes[:-1]]
        np.testing.assert_allclose(
            refit.cpt(name).toarray(), expected_cpt(data, cards, idx[name], pa, "smoothing", 2.0), atol=1e-12
        )


def test_constraints_are_respected() -> None:
    truth = random_bn(4, 6, max_parents=3)
    df = sample(truth, 3000, 4)
    free = learn_bn(df, root="V0")
    arc = sorted(arcs_by_name(free))[0]
    constrained = learn_bn(
        df, root="V0", max_parents=1, forbidden=[arc, arc[::-1]], mandatory=[("V5", "V1")]
    )
    arcs = arcs_by_name(constrained)
    assert arc not in arcs and arc[::-1] not in arcs
    assert ("V5", "V1") in arcs
    assert max(len(constrained.parents(n)) for n in constrained.names()) <= 1
    assert learn_bn(df, max_parents=0).sizeArcs() == 0


def test_learning_is_deterministic_and_leaves_no_temp_files(tmp_path, monkeypatch) -> None:
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    truth = random_bn(6, 6)
    df = sample(truth, 800, 6)
    a = learn_bn(df.to_numpy(), names=list(df.columns), root="V2")
    b = learn_bn(df, root="V2", start="empty")
    assert os.listdir(tmp_path) == []
    again = learn_bn(df, root="V2")  # keep a reference: a CPT does not keep its BayesNet alive
    assert arcs_by_name(a) == arcs_by_name(again)
    for n in df.columns:
        np.testing.assert_array_equal(a.cpt(n).toarray(), again.cpt(n).toarray())
    assert b.size() == 6


def test_bad_input_raises_typed_errors() -> None:
    good = np.array([[0, 1], [1, 0], [1, 1]])
    with pytest.raises(InvalidInputError, match="NaN"):
        learn_bn(np.array([[0.0, np.nan], [1.0, 0.0]]))
    with pytest.raises(InvalidInputError, match="non-negative integer"):
        learn_bn(np.array([[0, -1], [1, 0]]))
    with pytest.raises(InvalidInputError, match="non-negative integer"):
        learn_bn(np.array([[0, 0.5], [1, 0]]))
    with pytest.raises(DimensionError):
        learn_bn(np.array([0, 1, 1]))
    with pytest.raises(DimensionError):
        learn_bn(good, names=["a"])
    with pytest.raises(InvalidInputError, match="cardinality"):
        learn_bn(good, cardinalities=[2, 1])
    with pytest.raises(UnknownNameError, match="zz"):
        learn_bn(good, names=["a", "b"], root="zz")
    with pytest.raises(UnknownNameError, match="zz"):
        learn_bn(good, names=["a", "b"], forbidden=[("a", "zz")])
    with pytest.raises(InvalidInputError, match="both"):
        learn_bn(good, names=["a", "b"], forbidden=[("a", "b")], mandatory=[("a", "b")])
    with pytest.raises(UnknownNameError):
        learn_bn(good, prior="k2")
    with pytest.raises(InvalidInputError):
        learn_bn(good, ess=-1.0)
    with pytest.raises(InvalidInputError, match="unique"):
        as_codes(good, names=["a", "a"])
