"""Exact inference against brute-force enumeration of the joint and against pgmpy."""

from __future__ import annotations

import logging
import warnings

import numpy as np
import pyagrum as gum
import pytest

from taskgrasp_skill.bn.infer import (
    BatchPosterior,
    Inference,
    evidence_probabilities,
    likelihood_from_log_density,
    likelihood_from_memberships,
    posterior,
    validate_evidence,
)
from taskgrasp_skill.exceptions import (
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    UnknownNameError,
)

with warnings.catch_warnings():
    warnings.simplefilter("ignore", FutureWarning)
    from pgmpy.factors.discrete import TabularCPD
    from pgmpy.inference import VariableElimination
    from pgmpy.models import DiscreteBayesianNetwork

logging.getLogger("pgmpy").setLevel(logging.ERROR)


def random_bn(seed: int, n_vars: int, max_parents: int = 3) -> gum.BayesNet:
    """A random DAG (random order, parents among earlier nodes), cardinalities 2-4, Dirichlet CPTs."""
    rng = np.random.default_rng(seed)
    names = [f"V{i}" for i in rng.permutation(n_vars)]
    bn = gum.BayesNet("random")
    for n in names:
        bn.add(gum.RangeVariable(n, n, 0, int(rng.integers(2, 5)) - 1))
    for i, child in enumerate(names):
        earlier = names[:i]
        n_par = min(len(earlier), int(rng.integers(0, max_parents + 1)))
        for parent in rng.choice(earlier, size=n_par, replace=False) if n_par else []:
            bn.addArc(str(parent), child)
    for n in names:
        cpt = bn.cpt(n)
        shape = cpt.toarray().shape
        cpt.fillWith(rng.dirichlet(np.ones(shape[-1]), size=int(np.prod(shape[:-1]))).ravel().tolist())
    return bn


def cpt_axes(bn: gum.BayesNet, name: str) -> tuple[list[str], np.ndarray]:
    """(axis names, array) of a CPT; pyAgrum's toarray() axes are its names reversed."""
    cpt = bn.cpt(name)
    return list(reversed(cpt.names)), cpt.toarray()


def brute_force(bn: gum.BayesNet, target: str, evidence: dict) -> np.ndarray:
    """p(target | evidence) by building the full joint (eq. 3 product of CPTs) with einsum."""
    names = sorted(bn.names())
    ids = {n: i for i, n in enumerate(names)}
    ops = []
    for n in names:
        axes, arr = cpt_axes(bn, n)
        ops += [arr, [ids[a] for a in axes]]
    joint = np.einsum(*ops, list(range(len(names))))
    for n, v in evidence.items():
        k = bn.variable(n).domainSize()
        lik = np.eye(k)[v] if np.ndim(v) == 0 else np.asarray(v, dtype=float)
        shape = [1] * len(names)
        shape[ids[n]] = k
        joint = joint * lik.reshape(shape)
    marg = joint.sum(axis=tuple(i for i in range(len(names)) if i != ids[target]))
    return marg / marg.sum()


def to_pgmpy(bn: gum.BayesNet) -> DiscreteBayesianNetwork:
    """The same network in pgmpy, built from the CPT arrays (not from a file)."""
    model = DiscreteBayesianNetwork()
    model.add_nodes_from(bn.names())
    model.add_edges_from((bn.variable(a).name(), bn.variable(b).name()) for a, b in bn.arcs())
    for n in bn.names():
        axes, arr = cpt_axes(bn, n)
        parents = axes[:-1]
        k = arr.shape[-1]
        model.add_cpds(
            TabularCPD(
                n,
                k,
                arr.reshape(-1, k).T,
                evidence=parents or None,
                evidence_card=[bn.variable(p).domainSize() for p in parents] or None,
            )
        )
    return model


def pgmpy_posterior(model, target: str, evidence: dict) -> np.ndarray:
    """p(target | evidence) with pgmpy VariableElimination; soft evidence as virtual evidence."""
    hard = {n: int(v) for n, v in evidence.items() if np.ndim(v) == 0}
    virtual = [
        TabularCPD(n, len(v), np.asarray(v, dtype=float).reshape(-1, 1))
        for n, v in evidence.items()
        if np.ndim(v) == 1
    ]
    q = VariableElimination(model).query(
        [target], evidence=hard or None, virtual_evidence=virtual or None, show_progress=False
    )
    return q.values


def random_evidence(rng: np.random.Generator, bn: gum.BayesNet, target: str, kind: str) -> dict:
    """A random subset of the non-target variables observed hard, soft, or mixed."""
    others = [n for n in sorted(bn.names()) if n != target]
    chosen = rng.choice(others, size=int(rng.integers(1, len(others) + 1)), replace=False)
    ev = {}
    for n in chosen:
        k = bn.variable(str(n)).domainSize()
        soft = kind == "soft" or (kind == "mixed" and rng.random() < 0.5)
        ev[str(n)] = rng.uniform(0.05, 1.0, size=k) if soft else int(rng.integers(k))
    return ev


@pytest.mark.parametrize("seed", range(6))
@pytest.mark.parametrize("kind", ["hard", "soft", "mixed"])
def test_posterior_matches_brute_force_and_pgmpy(seed: int, kind: str) -> None:
    rng = np.random.default_rng(100 + seed)
    bn = random_bn(seed, n_vars=5 + seed % 3)
    model = to_pgmpy(bn)
    engine = Inference(bn)
    for _ in range(4):
        target = str(rng.choice(sorted(bn.names())))
        ev = random_evidence(rng, bn, target, kind)
        expected = brute_force(bn, target, ev)
        np.testing.assert_allclose(engine.posterior(target, ev), expected, atol=1e-9, rtol=0)
        np.testing.assert_allclose(posterior(bn, target, ev), expected, atol=1e-9, rtol=0)
        np.testing.assert_allclose(pgmpy_posterior(model, target, ev), expected, atol=1e-9, rtol=0)


def test_repeated_queries_with_one_pattern_reuse_the_engine_correctly() -> None:
    # Same evidence variables and kinds query after query: Inference changes values in place
    # (chgEvidence), falling back to setEvidence when pyAgrum pruned a soft evidence.
    rng = np.random.default_rng(7)
    bn = gum.fastBN("A[3]->B[2]->C[3];A->D[2];D->C")
    gum.initRandom(7)
    bn.generateCPTs()
    engine = Inference(bn)
    for target in ("C", "A"):  # C: the soft evidence on A is cut off by B and D
        for _ in range(15):
            ev = {"A": rng.uniform(0.05, 1, 3), "B": int(rng.integers(2)), "D": int(rng.integers(2))}
            np.testing.assert_allclose(engine.posterior(target, ev), brute_force(bn, target, ev), atol=1e-12)
    for _ in range(15):
        ev = {"A": int(rng.integers(3)), "C": rng.uniform(0.05, 1, 3)}
        np.testing.assert_allclose(engine.posterior("B", ev), brute_force(bn, "B", ev), atol=1e-12)


def test_no_evidence_gives_the_marginal() -> None:
    bn = random_bn(3, 6)
    for n in bn.names():
        np.testing.assert_allclose(posterior(bn, n), brute_force(bn, n, {}), atol=1e-12)
        np.testing.assert_allclose(posterior(bn, n, {m: None for m in bn.names()}), brute_force(bn, n, {}), atol=1e-12)


def test_state_labels_and_numpy_ints_are_accepted() -> None:
    bn = random_bn(1, 5)
    a, b = sorted(bn.names())[:2]
    p1 = posterior(bn, a, {b: np.int64(1)})
    p2 = posterior(bn, a, {b: "1"})
    np.testing.assert_allclose(p1, brute_force(bn, a, {b: 1}), atol=1e-12)
    np.testing.assert_allclose(p1, p2, atol=1e-15)


def test_joint_matches_brute_force() -> None:
    bn = random_bn(4, 6)
    names = sorted(bn.names())
    a, b, c = names[0], names[3], names[5]
    ev = {c: 1, names[1]: [0.2, 0.7] + [0.1] * (bn.variable(names[1]).domainSize() - 2)}
    joint = Inference(bn).joint([b, a], ev)
    # Independent: p(b, a | e) = p(b | e) p(a | b, e), each by brute force.
    pb = brute_force(bn, b, ev)
    expected = np.stack([pb[i] * brute_force(bn, a, {**ev, b: i}) for i in range(len(pb))])
    np.testing.assert_allclose(joint, expected, atol=1e-9)


def test_mpe_is_the_argmax_of_the_joint() -> None:
    bn = random_bn(2, 5)
    names = sorted(bn.names())
    ev = {names[0]: 0}
    got = Inference(bn).mpe(ev)
    ids = {n: i for i, n in enumerate(names)}
    ops = []
    for n in names:
        axes, arr = cpt_axes(bn, n)
        ops += [arr, [ids[x] for x in axes]]
    joint = np.einsum(*ops, list(range(len(names))))[0]
    best = np.unravel_index(np.argmax(joint), joint.shape)
    assert got == {names[0]: 0, **{n: int(s) for n, s in zip(names[1:], best)}}


def test_evidence_probability_matches_brute_force() -> None:
    bn = random_bn(5, 5)
    names = sorted(bn.names())
    ev = {names[1]: 1, names[3]: 0}
    ids = {n: i for i, n in enumerate(names)}
    ops = []
    for n in names:
        axes, arr = cpt_axes(bn, n)
        ops += [arr, [ids[x] for x in axes]]
    joint = np.einsum(*ops, list(range(len(names))))
    expected = joint.take(1, axis=ids[names[1]]).take(0, axis=ids[names[3]] - 1).sum()
    assert Inference(bn).evidence_probability(ev) == pytest.approx(expected, abs=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_batch_matches_pyagrum_row_by_row(seed: int) -> None:
    rng = np.random.default_rng(seed)
    bn = random_bn(10 + seed, n_vars=7)
    names = sorted(bn.names())
    target = names[seed % len(names)]
    others = [n for n in names if n != target]
    observed = list(rng.choice(others, size=4, replace=False))
    soft_vars = set(observed[:2]) if seed % 2 else set()
    n_rows = 40
    evidence, rows = {}, [dict() for _ in range(n_rows)]
    for n in observed:
        k = bn.variable(n).domainSize()
        if n in soft_vars:
            lik = rng.uniform(0.01, 1.0, size=(n_rows, k))
            lik[::7] = 1.0  # every 7th row: unobserved (uniform likelihood)
            evidence[n] = lik
            for r in range(n_rows):
                rows[r][n] = lik[r]
        else:
            states = rng.integers(k, size=n_rows)
            evidence[n] = states
            for r in range(n_rows):
                rows[r][n] = int(states[r])
    got = BatchPosterior(bn, target, observed)(evidence)
    engine = Inference(bn)
    expected = np.stack([engine.posterior(target, row) for row in rows])
    np.testing.assert_allclose(got, expected, atol=1e-9, rtol=0)


@pytest.mark.parametrize("seed", range(3))
def test_batched_evidence_probabilities_match_brute_force_and_pyagrum(seed: int) -> None:
    """p(e) of many rows of hard (one-hot) and soft evidence at once: the full joint enumerated by hand, and
    pyAgrum's evidenceProbability row by row."""
    rng = np.random.default_rng(seed)
    bn = random_bn(20 + seed, n_vars=7)
    names = sorted(bn.names())
    ids = {n: i for i, n in enumerate(names)}
    observed = list(rng.choice(names, size=4, replace=False))
    n_rows = 25
    liks, rows = {}, [dict() for _ in range(n_rows)]
    for j, n in enumerate(observed):
        k = bn.variable(n).domainSize()
        if j % 2:
            lik = rng.uniform(0.01, 1.0, size=(n_rows, k))
            lik /= lik.max(axis=1, keepdims=True)  # pyAgrum rescales soft evidence to a maximum of one
            for r in range(n_rows):
                rows[r][n] = lik[r].tolist()
        else:
            states = rng.integers(k, size=n_rows)
            lik = np.eye(k)[states]
            for r in range(n_rows):
                rows[r][n] = int(states[r])
        liks[n] = lik
    got = evidence_probabilities(bn, liks)
    ops = []
    for n in names:
        axes, arr = cpt_axes(bn, n)
        ops += [arr, [ids[x] for x in axes]]
    joint = np.einsum(*ops, list(range(len(names))))
    brute = []
    for r in range(n_rows):
        ops_r = [joint, list(range(len(names)))]
        for n in observed:
            ops_r += [liks[n][r], [ids[n]]]
        brute.append(np.einsum(*ops_r, []))
    np.testing.assert_allclose(got, brute, rtol=1e-10, atol=0)
    engine = Inference(bn)
    np.testing.assert_allclose(got, [engine.evidence_probability(row) for row in rows], rtol=1e-9, atol=0)
    with pytest.raises(DimensionError, match="disagree"):
        evidence_probabilities(bn, {observed[0]: liks[observed[0]], observed[1]: liks[observed[1]][:3]})
    with pytest.raises(DimensionError, match="must have shape"):
        evidence_probabilities(bn, {observed[0]: liks[observed[0]][:, :1]})
    with pytest.raises(InvalidInputError, match="at least one"):
        evidence_probabilities(bn, {})


def test_batch_hard_array_form_and_markov_blanket() -> None:
    bn = random_bn(21, 7)
    names = sorted(bn.names())
    target = names[2]
    others = [n for n in names if n != target]
    rng = np.random.default_rng(0)
    states = np.stack([rng.integers(bn.variable(n).domainSize(), size=25) for n in others], axis=1)
    got = BatchPosterior(bn, target, others)(states)
    for r in range(25):
        expected = brute_force(bn, target, dict(zip(others, states[r].tolist())))
        np.testing.assert_allclose(got[r], expected, atol=1e-9)


def test_batch_with_an_unobserved_variable_and_no_evidence() -> None:
    bn = random_bn(8, 6)
    names = sorted(bn.names())
    target, a, b = names[0], names[1], names[2]
    bp = BatchPosterior(bn, target, [a, b])
    states = np.array([0, 1, 1])
    got = bp({a: states, b: None})
    for r in range(3):
        np.testing.assert_allclose(got[r], brute_force(bn, target, {a: int(states[r])}), atol=1e-9)
    prior = BatchPosterior(bn, target, [])({}, n_rows=2)
    np.testing.assert_allclose(prior, np.tile(brute_force(bn, target, {}), (2, 1)), atol=1e-12)


def test_likelihood_helpers() -> None:
    rng = np.random.default_rng(0)
    log_density = rng.normal(size=(4, 3)) - 800.0  # would underflow without rescaling
    lik = likelihood_from_log_density(log_density)
    np.testing.assert_allclose(lik, np.exp(log_density - log_density.max(axis=1, keepdims=True)))
    prior = np.array([0.2, 0.3, 0.5])
    dens = np.exp(rng.normal(size=(4, 3)))
    memberships = prior * dens / (prior * dens).sum(axis=1, keepdims=True)
    got = likelihood_from_memberships(memberships, prior)
    np.testing.assert_allclose(got, dens / dens.max(axis=1, keepdims=True), rtol=1e-12)


def test_membership_evidence_double_counts_the_prior() -> None:
    # T -> K, observation y with likelihood p(y|k). The correct posterior uses p(y|k); memberships
    # p(k|y) as virtual evidence apply the prior twice and move the answer.
    bn = gum.fastBN("T[2]->K[3]")
    bn.cpt("T").fillWith([0.5, 0.5])
    bn.cpt("K").fillWith([0.7, 0.2, 0.1, 0.1, 0.2, 0.7])
    prior_k = np.array([0.4, 0.2, 0.4])  # p(K) implied by the CPTs above
    lik = np.array([0.5, 1.0, 0.2])
    memb = prior_k * lik / (prior_k * lik).sum()
    right = posterior(bn, "T", {"K": lik})
    expected = np.array([0.5 * (0.7 * 0.5 + 0.2 + 0.1 * 0.2), 0.5 * (0.1 * 0.5 + 0.2 + 0.7 * 0.2)])
    np.testing.assert_allclose(right, expected / expected.sum(), atol=1e-12)
    np.testing.assert_allclose(
        posterior(bn, "T", {"K": likelihood_from_memberships(memb, prior_k)}), right, atol=1e-12
    )
    assert not np.allclose(posterior(bn, "T", {"K": memb}), right)


def test_bad_evidence_raises_typed_errors() -> None:
    bn = random_bn(0, 5)
    names = sorted(bn.names())
    a = names[0]
    k = bn.variable(a).domainSize()
    with pytest.raises(UnknownNameError, match="nope"):
        posterior(bn, "nope")
    with pytest.raises(UnknownNameError, match="nope"):
        posterior(bn, a, {"nope": 0})
    with pytest.raises(UnknownNameError, match="state of"):
        posterior(bn, names[1], {a: k})
    with pytest.raises(UnknownNameError, match="state of"):
        posterior(bn, names[1], {a: "x"})
    with pytest.raises(InvalidInputError, match="int state"):
        posterior(bn, names[1], {a: 1.0})
    with pytest.raises(DimensionError):
        posterior(bn, names[1], {a: [1.0] * (k + 1)})
    with pytest.raises(NonFiniteError):
        posterior(bn, names[1], {a: [np.nan] * k})
    with pytest.raises(InvalidInputError, match="not all zero"):
        posterior(bn, names[1], {a: [0.0] * k})
    with pytest.raises(InvalidInputError):
        validate_evidence(bn, [(a, 0)])
    with pytest.raises(UnknownNameError):
        BatchPosterior(bn, names[0], ["nope"])
    with pytest.raises(InvalidInputError, match="also be observed"):
        BatchPosterior(bn, a, [a])
    with pytest.raises(InvalidInputError, match="row by row"):
        BatchPosterior(bn, names[0], [names[-1]], max_factor_size=1)  # some variable must be summed out
    bp = BatchPosterior(bn, names[1], [a])
    with pytest.raises(UnknownNameError, match="state of"):
        bp({a: np.array([0, k])})
    with pytest.raises(NonFiniteError):
        bp({a: np.full((2, k), np.nan)})
    with pytest.raises(DimensionError):
        bp({a: np.ones((2, k + 1))})
    with pytest.raises(InvalidInputError, match="all zero in row 1"):
        bp({a: np.array([[1.0] * k, [0.0] * k])})
    with pytest.raises(InvalidInputError, match="lacks"):
        bp({})
    with pytest.raises(DimensionError):
        bp(np.zeros((3, 2), dtype=int))


def test_zero_probability_evidence_is_an_error_not_nan() -> None:
    bn = gum.fastBN("A[2]->B[2]")
    bn.cpt("A").fillWith([1.0, 0.0])
    bn.cpt("B").fillWith([1.0, 0.0, 0.5, 0.5])
    bp = BatchPosterior(bn, "A", ["B"])
    with pytest.raises(InvalidInputError, match="zero probability"):
        bp({"B": np.array([0, 1])})
    with pytest.raises(InvalidInputError):
        posterior(bn, "A", {"B": 1})


def test_pairwise_contraction_matches_plain_einsum():
    """The contraction path evidence_probabilities and BatchPosterior use (pairwise steps only) gives the
    sum numpy computes without any path, on random factor sets of the networks' kind: tables over a few of
    ten variables plus row-wise likelihoods sharing only the row axis."""
    from taskgrasp_skill.bn.infer import _einsum, _pairwise_path

    rng = np.random.default_rng(5)
    cards = rng.integers(2, 6, size=10)
    row = 10  # the row axis' index
    for _ in range(20):
        operands: list[object] = []
        for _ in range(int(rng.integers(3, 7))):
            idx = sorted(rng.choice(10, size=int(rng.integers(1, 4)), replace=False).tolist())
            operands += [rng.random([cards[i] for i in idx]), idx]
        for v in rng.choice(10, size=int(rng.integers(1, 5)), replace=False).tolist():
            operands += [rng.random((7, cards[v])), [row, v]]
        path = _pairwise_path(tuple(tuple(s) for s in operands[1::2]), (row,),
                              tuple(sorted({i: d for a, s in zip(operands[0::2], operands[1::2])
                                            for i, d in zip(s, np.shape(a))}.items())))
        assert all(len(step) == 2 for step in path[1:])
        np.testing.assert_allclose(_einsum(*operands, [row]), np.einsum(*operands, [row], optimize=False),
                                   rtol=1e-12)
    # a lone factor summed to a subset of its variables (a network of one node), and a scalar total
    table, weights = rng.random((3, 4, 5)), rng.random(5)
    np.testing.assert_allclose(_einsum(table, [0, 1, 2], [1]), table.sum(axis=(0, 2)), rtol=1e-12)
    np.testing.assert_allclose(_einsum(table, [0, 1, 2], weights, [2], []), (table * weights).sum(), rtol=1e-12)
