"""Dirichlet counts and learning from more rows (`TaskNetwork.partial_fit`), against pyAgrum's own estimator."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from taskgrasp_skill.bn.learn import fit_parameters, learn_bn
from taskgrasp_skill.bn.counts import count_families, cpts_from_counts
from taskgrasp_skill.bn.network import TaskNetwork
from taskgrasp_skill.exceptions import CorruptFileError, DimensionError, InvalidInputError, NotFittedError

from test_network import gmm_network, make_table


def _rows(table: dict, index: np.ndarray) -> dict:
    return {k: np.asarray(v)[index] for k, v in table.items()}


def _codes(net: TaskNetwork, table: dict) -> np.ndarray:
    """Training states by definition: class index for discrete variables, argmax membership for continuous ones."""
    cols = []
    for name, var in net.variables_.items():
        if var.kind == "discrete":
            cols.append([var.states.index(v) for v in np.asarray(table[name]).tolist()])
        else:
            x = np.asarray(table[name], dtype=float).reshape(len(table["T"]), -1)
            cols.append(np.argmax(net.discretizers_[name].transform(x), axis=1))
    return np.stack(cols, axis=1)


def _cpts(net: TaskNetwork) -> dict[str, np.ndarray]:
    return {n: net.bn_.cpt(n).toarray() for n in net.variables_}


@pytest.mark.parametrize("prior, ess", [("bdeu", 1.0), ("smoothing", 0.5), ("bdeu", 0.0)])
def test_counts_give_the_cpts_pyagrum_estimates(prior: str, ess: float) -> None:
    rng = np.random.default_rng(3)
    a = rng.integers(0, 3, 400)
    b = (a + rng.integers(0, 2, 400)) % 4
    c = (b * rng.integers(0, 2, 400)) % 3
    codes, names = np.stack([a, b, c], 1), ["a", "b", "c"]
    bn = learn_bn(codes, names, [3, 4, 3], prior=prior, ess=ess)
    assert bn.sizeArcs() > 0
    mine = cpts_from_counts(bn, count_families(bn, codes, names), prior, ess)
    for n in names:
        np.testing.assert_allclose(mine[n], bn.cpt(n).toarray(), rtol=0, atol=1e-14)


def test_learning_row_by_row_equals_estimating_from_all_rows_at_once() -> None:
    table = make_table(900, 1)
    first, later = np.arange(600), np.arange(600, 900)
    net = gmm_network().fit(_rows(table, first))
    for i in later:  # one episode's row at a time, as the skill learns
        net.partial_fit(_rows(table, np.array([i])))
    # pyAgrum's estimator on the same structure, from every row's training states in one go
    names = list(net.variables_)
    once = fit_parameters(net.bn_, np.concatenate([_codes(net, _rows(table, first)), _codes(net, _rows(table, later))]),
                          names, prior=net.prior, ess=net.ess)
    for n in names:
        np.testing.assert_allclose(_cpts(net)[n], once.cpt(n).toarray(), rtol=0, atol=1e-12)
    fresh = gmm_network().fit(_rows(table, first))
    assert any(not np.allclose(_cpts(fresh)[n], _cpts(net)[n]) for n in names)  # the update did change the CPTs


def test_a_weight_counts_as_that_many_copies_of_the_row() -> None:
    table = make_table(700, 2)
    base, extra = np.arange(500), np.arange(500, 560)
    weighted = gmm_network().fit(_rows(table, base)).partial_fit(_rows(table, extra), sample_weight=np.full(60, 3.0))
    copied = gmm_network().fit(_rows(table, base)).partial_fit(_rows(table, np.repeat(extra, 3)))
    for n in weighted.variables_:
        np.testing.assert_allclose(_cpts(weighted)[n], _cpts(copied)[n], rtol=0, atol=1e-12)
    rows = _rows(table, extra)
    p_before = gmm_network().fit(_rows(table, base)).predict_proba(rows)[:, 1]
    p_after = weighted.predict_proba(rows)[:, 1]
    t = np.asarray(rows["T"])
    # learning from labelled rows moves p(T = 1 | x) on them towards their labels
    assert np.mean(np.abs(p_after - t)) < np.mean(np.abs(p_before - t))


def test_counts_survive_save_and_load_and_go_on_learning(tmp_path) -> None:
    table = make_table(800, 4)
    net = gmm_network().fit(_rows(table, np.arange(500)))
    net.save(tmp_path / "net")
    loaded = TaskNetwork.load(tmp_path / "net")
    for n in net.variables_:
        np.testing.assert_array_equal(loaded.counts_[n], net.counts_[n])
    more = _rows(table, np.arange(500, 800))
    net.partial_fit(more)
    loaded.partial_fit(more)
    for n in net.variables_:
        np.testing.assert_allclose(_cpts(loaded)[n], _cpts(net)[n], rtol=0, atol=1e-15)


def test_a_network_saved_without_counts_loads_but_cannot_learn(tmp_path) -> None:
    net = gmm_network().fit(make_table(400, 5))
    net.save(tmp_path / "old")
    meta_path = tmp_path / "old" / "network.json"
    meta = json.loads(meta_path.read_text())
    del meta["sha256"]["counts.npz"]  # as a network saved before counts were kept
    meta_path.write_text(json.dumps(meta))
    os.remove(tmp_path / "old" / "counts.npz")
    old = TaskNetwork.load(tmp_path / "old")
    np.testing.assert_allclose(old.predict_proba(make_table(50, 6)), net.predict_proba(make_table(50, 6)), atol=1e-12)
    with pytest.raises(InvalidInputError, match="without its counts"):
        old.partial_fit(make_table(10, 7))


def test_tampered_or_missing_counts_are_refused(tmp_path) -> None:
    net = gmm_network().fit(make_table(400, 8))
    net.save(tmp_path / "a")
    with open(tmp_path / "a" / "counts.npz", "ab") as fh:
        fh.write(b"junk")
    with pytest.raises(CorruptFileError, match="counts.npz"):
        TaskNetwork.load(tmp_path / "a")
    net.save(tmp_path / "b")
    os.remove(tmp_path / "b" / "counts.npz")
    with pytest.raises(CorruptFileError, match="counts.npz"):
        TaskNetwork.load(tmp_path / "b")


def test_partial_fit_refuses_bad_rows() -> None:
    with pytest.raises(NotFittedError):
        gmm_network().partial_fit(make_table(10, 0))
    net = gmm_network().fit(make_table(400, 9))
    rows = make_table(10, 10)
    with pytest.raises(InvalidInputError, match="lack columns"):
        net.partial_fit({k: v for k, v in rows.items() if k != "T"})
    with pytest.raises(InvalidInputError, match="missing"):
        net.partial_fit(rows | {"obj": [None] + list(rows["obj"][1:])})
    with pytest.raises(DimensionError):
        net.partial_fit(rows, sample_weight=np.ones(3))
    with pytest.raises(InvalidInputError, match="non-negative"):
        net.partial_fit(rows, sample_weight=-np.ones(10))
