"""TaskNetwork against brute-force enumeration, scipy densities, sklearn AUC and pgmpy's BIF reader."""

from __future__ import annotations

import json
import logging
import os
import pickle
import warnings

import numpy as np
import pandas as pd
import pytest
from scipy.special import logsumexp
from scipy.stats import multivariate_normal
from sklearn.metrics import roc_auc_score
from sklearn.mixture import GaussianMixture

from taskgrasp_skill.bn.network import TaskNetwork, Variable
from taskgrasp_skill.discretize.base import SoftDiscretizer
from taskgrasp_skill.exceptions import (
    CorruptFileError,
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    NotFittedError,
    UnknownNameError,
)
from taskgrasp_skill.validation import as_2d_finite

logging.getLogger("pgmpy").setLevel(logging.ERROR)
CENTRES = np.array([[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0]])


class GMMDiscretizer(SoftDiscretizer):
    """Test-only soft discretiser: a fixed-K full-covariance sklearn GaussianMixture."""

    def __init__(self, n_states: int = 3, random_state: int | None = None):
        self.n_states = n_states
        self.random_state = random_state

    def fit(self, X: np.ndarray, y: None = None) -> "GMMDiscretizer":
        X = as_2d_finite(X)
        gm = GaussianMixture(self.n_states, reg_covar=1e-4, n_init=2, random_state=self.random_state).fit(X)
        self.weights_, self.means_, self.covariances_ = gm.weights_, gm.means_, gm.covariances_
        self.n_states_, self.n_features_in_ = int(self.n_states), X.shape[1]
        return self

    def log_density(self, X: np.ndarray) -> np.ndarray:
        X = self._validate_rows(X)
        cols = [np.atleast_1d(multivariate_normal(m, c).logpdf(X)) for m, c in zip(self.means_, self.covariances_)]
        return np.stack(cols, axis=1)

    def transform(self, X: np.ndarray) -> np.ndarray:
        lj = np.log(self.weights_) + self.log_density(X)
        return np.exp(lj - logsumexp(lj, axis=1, keepdims=True))


def make_table(n: int, seed: int) -> dict[str, object]:
    """T is 1 exactly in the third 'grip' cluster; obj depends on T; size (1-D) depends on obj."""
    rng = np.random.default_rng(seed)
    cluster = rng.integers(0, 3, n)
    t = (cluster == 2).astype(int)
    grip = CENTRES[cluster] + 0.6 * rng.normal(size=(n, 2))
    obj = np.where(rng.random(n) < 0.7, np.where(t == 1, "mug", "car"), rng.choice(["mug", "bottle", "car"], n))
    size = np.select([obj == "mug", obj == "bottle"], [1.0, 3.0], 5.0) + 0.3 * rng.normal(size=n)
    return {"T": t, "grip": grip, "obj": obj, "size": size}


def gmm_network(**kwargs: object) -> TaskNetwork:
    return TaskNetwork(
        [
            Variable.discrete("T", (0, 1)),
            Variable.continuous("grip", 2, GMMDiscretizer(3)),
            Variable.discrete("obj", ("mug", "bottle", "car")),
            Variable.continuous("size", 1, GMMDiscretizer(3)),
        ],
        "T",
        random_state=0,
        **kwargs,
    )


@pytest.fixture(scope="module")
def fitted() -> TaskNetwork:
    return gmm_network().fit(make_table(1200, 0))


def brute_force(net: TaskNetwork, query: str, hard: dict[str, int], soft: dict[str, np.ndarray]) -> np.ndarray:
    """p(query | e) from the full joint of the BN's CPTs times likelihood vectors."""
    bn = net.bn_
    names = sorted(bn.names())
    ids = {n: i for i, n in enumerate(names)}
    ops = []
    for n in names:
        cpt = bn.cpt(n)
        ops += [cpt.toarray(), [ids[a] for a in reversed(cpt.names)]]
    for n, s in hard.items():
        ops += [np.eye(bn.variable(n).domainSize())[s], [ids[n]]]
    for n, lik in soft.items():
        ops += [lik, [ids[n]]]
    out = np.einsum(*ops, [ids[query]])
    return out / out.sum()


def density_likelihood(net: TaskNetwork, name: str, y: np.ndarray) -> np.ndarray:
    """p(y | k) of a GMMDiscretizer variable computed with scipy, independent of the network."""
    d = net.discretizers_[name]
    return np.array([multivariate_normal(m, c).pdf(np.ravel(y)) for m, c in zip(d.means_, d.covariances_)])


def test_predict_proba_is_a_distribution_and_classifies_well(fitted: TaskNetwork) -> None:
    test = make_table(600, 1)
    evidence = {k: v for k, v in test.items() if k != "T"}
    proba = fitted.predict_proba(evidence)
    assert proba.shape == (600, 2)
    np.testing.assert_allclose(proba.sum(axis=1), 1.0, atol=1e-12)
    assert roc_auc_score(test["T"], proba[:, 1]) > 0.9
    assert list(fitted.predict(evidence)[:5]) == [fitted.classes_[i] for i in np.argmax(proba[:5], axis=1)]
    # The target's own column is ignored, so the whole test table can be passed.
    np.testing.assert_array_equal(fitted.predict_proba(test), proba)


def test_single_posterior_matches_brute_force_with_soft_and_partial_evidence(fitted: TaskNetwork) -> None:
    y = np.array([1.5, 1.0])
    got = fitted.posterior("T", {"grip": y, "obj": "bottle", "size": None})
    expected = brute_force(fitted, "T", {"obj": 1}, {"grip": density_likelihood(fitted, "grip", y)})
    np.testing.assert_allclose(got, expected, atol=1e-9)
    # Any variable can be queried: p(obj | T = 1, size = 2.9).
    got = fitted.posterior("obj", {"T": 1, "size": 2.9})
    expected = brute_force(fitted, "obj", {"T": 1}, {"size": density_likelihood(fitted, "size", 2.9)})
    np.testing.assert_allclose(got, expected, atol=1e-9)
    np.testing.assert_allclose(fitted.posterior("T"), brute_force(fitted, "T", {}, {}), atol=1e-12)


def test_batch_path_equals_row_by_row_with_missing_values(fitted: TaskNetwork) -> None:
    test = make_table(30, 2)
    grip = [None if i % 4 == 0 else g for i, g in enumerate(test["grip"])]
    obj = [None if i % 5 == 1 else o for i, o in enumerate(test["obj"])]
    batch = fitted.predict_proba({"grip": grip, "obj": obj, "size": test["size"]})
    for i in range(30):
        row = fitted.posterior("T", {"grip": grip[i], "obj": obj[i], "size": test["size"][i]})
        np.testing.assert_allclose(batch[i], row, atol=1e-9)


def test_soft_evidence_modes() -> None:
    table = make_table(800, 3)
    y = np.array([0.3, 0.1])
    nets = {m: gmm_network(soft_evidence=m).fit(table) for m in ("likelihood", "membership", "hard")}
    lik = density_likelihood(nets["likelihood"], "grip", y)
    weights = nets["likelihood"].discretizers_["grip"].weights_
    p_lik = nets["likelihood"].posterior("T", {"grip": y})
    p_mem = nets["membership"].posterior("T", {"grip": y})
    p_hard = nets["hard"].posterior("T", {"grip": y})
    np.testing.assert_allclose(p_lik, brute_force(nets["likelihood"], "T", {}, {"grip": lik}), atol=1e-9)
    np.testing.assert_allclose(p_mem, brute_force(nets["membership"], "T", {}, {"grip": lik * weights}), atol=1e-9)
    hard_state = int(np.argmax(lik * weights))
    np.testing.assert_allclose(p_hard, brute_force(nets["hard"], "T", {"grip": hard_state}, {}), atol=1e-9)
    batch = nets["hard"].predict_proba({"grip": y[None, :]})
    np.testing.assert_allclose(batch[0], p_hard, atol=1e-9)


def test_reconstruct_and_density(fitted: TaskNetwork) -> None:
    ev = {"T": 1, "obj": "mug"}
    p = fitted.posterior("grip", ev)
    means = fitted.discretizers_["grip"].means_
    np.testing.assert_allclose(fitted.reconstruct("grip", ev), p @ means, atol=1e-12)  # eq. 9
    np.testing.assert_allclose(fitted.reconstruct("grip", ev, "most_likely"), means[np.argmax(p)])
    assert np.linalg.norm(fitted.reconstruct("grip", {"T": 1}) - CENTRES[2]) < 0.5
    g = np.linspace(-7, 7, 141)
    pts = np.stack(np.meshgrid(g, g), axis=-1).reshape(-1, 2)
    dens = fitted.density("grip", pts, ev)
    d = fitted.discretizers_["grip"]
    ref = sum(pk * multivariate_normal(m, c).pdf(pts) for pk, m, c in zip(p, d.means_, d.covariances_))
    np.testing.assert_allclose(dens, ref, rtol=1e-9, atol=1e-300)
    assert dens.sum() * (g[1] - g[0]) ** 2 == pytest.approx(1.0, abs=1e-3)
    with pytest.raises(InvalidInputError, match="discrete"):
        fitted.reconstruct("obj", ev)
    with pytest.raises(DimensionError):
        fitted.density("grip", np.zeros((3, 3)))
    with pytest.raises(UnknownNameError):
        fitted.reconstruct("grip", ev, method="median")


def test_save_load_round_trip_and_pgmpy_reads_the_bif(fitted: TaskNetwork, tmp_path) -> None:
    fitted.save(tmp_path / "net")
    assert sorted(os.listdir(tmp_path / "net")) == ["counts.npz", "cpts.npz", "discretizers.npz", "network.bif",
                                                    "network.json"]
    loaded = TaskNetwork.load(tmp_path / "net")
    test = make_table(50, 4)
    np.testing.assert_array_equal(loaded.predict_proba(test), fitted.predict_proba(test))
    ev = {"grip": [1.0, 1.0], "obj": "car"}
    np.testing.assert_array_equal(loaded.posterior("T", ev), fitted.posterior("T", ev))
    np.testing.assert_array_equal(loaded.density("size", [[1.0], [2.0]]), fitted.density("size", [[1.0], [2.0]]))
    assert loaded.arcs == fitted.arcs and loaded.classes_ == fitted.classes_

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        from pgmpy.factors.discrete import TabularCPD
        from pgmpy.inference import VariableElimination
        from pgmpy.readwrite import BIFReader

        model = BIFReader(str(tmp_path / "net" / "network.bif")).get_model()
        lik = density_likelihood(fitted, "grip", np.array([1.0, 1.0]))
        q = VariableElimination(model).query(
            ["T"],
            evidence={"obj": "2"},
            virtual_evidence=[
                TabularCPD("grip", len(lik), lik.reshape(-1, 1), state_names={"grip": [str(k) for k in range(3)]})
            ],
            show_progress=False,
        )
    np.testing.assert_allclose(q.values, fitted.posterior("T", ev), atol=1e-9)


def test_corrupt_or_mismatched_files_raise(fitted: TaskNetwork, tmp_path) -> None:
    def fresh(name: str) -> str:
        d = tmp_path / name
        fitted.save(d)
        return str(d)

    d = fresh("truncated")
    with open(os.path.join(d, "network.bif"), "r+b") as fh:
        fh.truncate(100)
    with pytest.raises(CorruptFileError, match="network.bif"):
        TaskNetwork.load(d)

    d = fresh("npz")
    with open(os.path.join(d, "discretizers.npz"), "ab") as fh:
        fh.write(b"junk")
    with pytest.raises(CorruptFileError, match="discretizers.npz"):
        TaskNetwork.load(d)

    d = fresh("json")
    with open(os.path.join(d, "network.json"), "w") as fh:
        fh.write("{not json")
    with pytest.raises(CorruptFileError):
        TaskNetwork.load(d)

    d = fresh("missing")
    os.remove(os.path.join(d, "discretizers.npz"))
    with pytest.raises(CorruptFileError, match="missing"):
        TaskNetwork.load(d)

    # A readable BIF from another network, with the checksum updated: the variables disagree.
    d = fresh("mismatch")
    other = TaskNetwork([Variable.discrete("T", (0, 1)), Variable.discrete("obj", ("a", "b"))], "T")
    other.fit({"T": [0, 1, 1, 0], "obj": ["a", "b", "a", "b"]}).save(tmp_path / "other")
    os.replace(tmp_path / "other" / "network.bif", os.path.join(d, "network.bif"))
    meta = json.load(open(os.path.join(d, "network.json")))
    from taskgrasp_skill.bn.network import _sha256

    meta["sha256"]["network.bif"] = _sha256(os.path.join(d, "network.bif"))
    json.dump(meta, open(os.path.join(d, "network.json"), "w"))
    with pytest.raises(CorruptFileError, match="do not match"):
        TaskNetwork.load(d)

    d = fresh("state")
    meta = json.load(open(os.path.join(d, "network.json")))
    meta["variables"][1]["discretizer"]["attributes"]["n_states_"] = 7
    json.dump(meta, open(os.path.join(d, "network.json"), "w"))
    with pytest.raises(CorruptFileError):
        TaskNetwork.load(d)


def test_bad_input_raises_typed_errors(fitted: TaskNetwork) -> None:
    with pytest.raises(NotFittedError):
        gmm_network().predict_proba({"obj": ["mug"]})
    with pytest.raises(UnknownNameError, match="nope"):
        fitted.posterior("T", {"nope": 1})
    with pytest.raises(UnknownNameError, match="nope"):
        fitted.posterior("nope")
    with pytest.raises(UnknownNameError, match="state of obj"):
        fitted.posterior("T", {"obj": "hammer"})
    with pytest.raises(UnknownNameError, match="state of obj"):
        fitted.predict_proba({"obj": ["mug", "hammer"]})
    with pytest.raises(NonFiniteError):
        fitted.posterior("T", {"grip": [np.nan, 0.0]})
    with pytest.raises(NonFiniteError):
        fitted.predict_proba({"grip": np.array([[0.0, np.inf]])})
    with pytest.raises(DimensionError):
        fitted.posterior("T", {"grip": [0.0, 0.0, 0.0]})
    with pytest.raises(DimensionError):
        fitted.predict_proba({"grip": np.zeros((4, 3))})
    with pytest.raises(DimensionError):
        fitted.predict_proba({"grip": np.zeros((4, 2)), "obj": ["mug"] * 3})
    with pytest.raises(UnknownNameError, match="extra"):
        fitted.predict_proba(pd.DataFrame({"obj": ["mug"], "extra": [1]}))
    with pytest.raises(InvalidInputError, match="lacks"):
        gmm_network().fit({"T": [0, 1], "obj": ["mug", "car"]})
    with pytest.raises(UnknownNameError):
        TaskNetwork([Variable.discrete("T", (0, 1))], "X").fit({"T": [0, 1]})
    with pytest.raises(UnknownNameError):
        TaskNetwork([Variable.discrete("T", (0, 1))], "T", soft_evidence="fuzzy").fit({"T": [0, 1]})
    with pytest.raises(InvalidInputError):
        Variable("bad name", states=(0, 1))
    with pytest.raises(InvalidInputError):
        Variable("x", states=(0, 1), dim=2)
    with pytest.raises(InvalidInputError):
        Variable.continuous("x", 0)
    with pytest.raises(InvalidInputError):
        Variable.discrete("x", (0, 0))


def test_seeded_fits_are_reproducible_and_pickle(fitted: TaskNetwork) -> None:
    table = make_table(1200, 0)
    again = gmm_network().fit(table)
    test = make_table(40, 5)
    np.testing.assert_array_equal(again.predict_proba(test), fitted.predict_proba(test))
    clone = pickle.loads(pickle.dumps(fitted))
    np.testing.assert_array_equal(clone.predict_proba(test), fitted.predict_proba(test))


def test_dataframe_with_component_columns(fitted: TaskNetwork) -> None:
    test = make_table(20, 6)
    df = pd.DataFrame(
        {"grip_0": test["grip"][:, 0], "grip_1": test["grip"][:, 1], "obj": test["obj"], "size": test["size"]}
    )
    np.testing.assert_allclose(fitted.predict_proba(df), fitted.predict_proba(test), atol=1e-15)


def test_default_som_and_bins_discretizers(tmp_path) -> None:
    pytest.importorskip("taskgrasp_skill.discretize.som")
    from taskgrasp_skill.discretize.bins import BinsDiscretizer
    from taskgrasp_skill.discretize.som import SOMDiscretizer

    net = TaskNetwork(
        [
            Variable.discrete("T", (0, 1)),
            Variable.continuous("grip", 2),
            Variable.discrete("obj", ("mug", "bottle", "car")),
            Variable.continuous("size", 1),
        ],
        "T",
        random_state=0,
    ).fit(make_table(1000, 7))
    assert isinstance(net.discretizers_["grip"], SOMDiscretizer)
    assert isinstance(net.discretizers_["size"], BinsDiscretizer)
    test = make_table(500, 8)
    proba = net.predict_proba(test)
    assert roc_auc_score(test["T"], proba[:, 1]) > 0.9
    net.save(tmp_path)
    loaded = TaskNetwork.load(tmp_path)
    assert isinstance(loaded.discretizers_["grip"], SOMDiscretizer)
    for name in ("grip", "size"):  # tuples and int-keyed dicts survive the JSON round trip
        a, b = net.discretizers_[name].get_state(), loaded.discretizers_[name].get_state()
        assert a["params"] == b["params"] and a["attributes"] == b["attributes"]
    assert loaded.discretizers_["grip"].som_shape_ == net.discretizers_["grip"].som_shape_
    np.testing.assert_array_equal(loaded.predict_proba(test), proba)
    ev = {"T": 1}
    np.testing.assert_array_equal(loaded.reconstruct("grip", ev), net.reconstruct("grip", ev))


def test_discretizer_state_protocol_refuses_what_it_cannot_restore() -> None:
    x = np.random.default_rng(0).normal(size=(200, 2))
    d = GMMDiscretizer(2, random_state=0).fit(x)
    state = d.get_state()
    assert state["class"].endswith(":GMMDiscretizer") and set(state["arrays"]) >= {"means_", "weights_"}
    again = SoftDiscretizer.from_state(json.loads(json.dumps({k: v for k, v in state.items() if k != "arrays"}))
                                       | {"arrays": state["arrays"]})  # fmt: skip
    np.testing.assert_array_equal(again.transform(x), d.transform(x))
    d.model_ = GaussianMixture(2)  # an object attribute is not plain data
    with pytest.raises(InvalidInputError, match="model_"):
        d.get_state()
    del d.model_
    d._cache = np.zeros(3)  # private state without a _restore_state hook would be lost silently
    with pytest.raises(InvalidInputError, match="private"):
        d.get_state()
    with pytest.raises(CorruptFileError):
        SoftDiscretizer.from_state({**state, "class": "elsewhere:Evil"})
    with pytest.raises(CorruptFileError):
        SoftDiscretizer.from_state({**state, "arrays": {**state["arrays"], "means_": np.zeros((5, 2))}})
    with pytest.raises(NotFittedError):
        GMMDiscretizer().get_state()


def test_default_discretiser_keeps_positions_within_a_lump() -> None:
    """A task that depends on where inside one of two lumps a feature lies (dish washing holds a mug low,
    pouring high) is learnt with the default SOM states; Davies-Bouldin searched from K = 2 picks the two
    lumps and loses it."""
    from taskgrasp_skill.discretize.som import SOMDiscretizer

    rng = np.random.default_rng(3)

    def table(n: int) -> dict[str, np.ndarray]:
        lump = rng.random(n) < 0.5
        coc = rng.normal(size=(n, 3)) + np.where(lump[:, None], 0.0, 8.0) * np.array([1.0, 0.0, 0.0])
        return {"T": (lump & (coc[:, 2] < -0.43)).astype(int), "coc": coc}  # the lower third of lump one

    train, test = table(1500), table(600)

    def auc(coc: Variable) -> float:
        net = TaskNetwork([Variable.discrete("T", (0, 1)), coc], "T", random_state=0).fit(train)
        return roc_auc_score(test["T"], net.predict_proba(test)[:, 1])

    default = auc(Variable.continuous("coc", 3))
    halves = auc(Variable.continuous("coc", 3, SOMDiscretizer(k_range=(2, 15), random_state=0)))
    assert default > 0.95
    assert halves < default - 0.1


def test_batched_log_joints_equal_the_row_by_row_scores(fitted: TaskNetwork) -> None:
    """log p(evidence, T) of many rows at once, with shared and per-row values and a variable left out,
    equals `log_joint` (pyAgrum, one row at a time)."""
    table = make_table(30, 9)
    got = fitted.log_joints({"obj": "mug", "grip": table["grip"], "size": None, "T": 1}, target_state=1)
    expected = [fitted.log_joint({"obj": "mug", "grip": g}, target_state=1) for g in table["grip"]]
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)
    got = fitted.log_joints({"obj": list(table["obj"]), "grip": table["grip"], "size": table["size"][:, None]})
    expected = [fitted.log_joint({"obj": o, "grip": g, "size": np.array([s])})
                for o, g, s in zip(table["obj"], table["grip"], table["size"])]
    np.testing.assert_allclose(got, expected, rtol=1e-10, atol=1e-10)
    with pytest.raises(DimensionError, match="disagree"):
        fitted.log_joints({"grip": table["grip"], "size": table["size"][:5, None]})
    with pytest.raises(UnknownNameError):
        fitted.log_joints({"obj": "plate", "grip": table["grip"]})


def test_evidence_on_the_queried_variable_is_refused(fitted: TaskNetwork) -> None:
    """p(T | T = ...) is no query: a value on the queried variable is an error naming it, whatever the value
    (a state, one out of the domain, NaN); None leaves it unobserved. Out-of-domain values elsewhere are
    refused as before."""
    for value in (1, 5, np.nan, "mug"):
        with pytest.raises(InvalidInputError, match="queried variable 'T'"):
            fitted.posterior("T", {"T": value, "obj": "mug"})
    with pytest.raises(InvalidInputError, match="queried variable 'obj'"):
        fitted.posterior("obj", {"T": 1, "obj": "hammer"})
    with pytest.raises(InvalidInputError, match="queried variable 'grip'"):
        fitted.reconstruct("grip", {"T": 1, "grip": [1.0, 1.0]})
    with pytest.raises(InvalidInputError, match="queried variable 'grip'"):
        fitted.density("grip", np.zeros((2, 2)), {"grip": [1.0, 1.0]})
    unobserved = fitted.posterior("T", {"T": None, "obj": "mug"})
    np.testing.assert_array_equal(unobserved, fitted.posterior("T", {"obj": "mug"}))
    for value in (5, np.nan, "1"):
        with pytest.raises(UnknownNameError, match="state of T"):
            fitted.posterior("obj", {"T": value})


def test_single_posteriors_are_the_same_bits_on_every_load() -> None:
    """Two loads of a shipped network answer p(T | e) bit for bit alike (pyAgrum's junction tree differed
    between loads in the last digit), and agree with pyAgrum's and pgmpy's answers to 1e-12."""
    from test_bn_infer import pgmpy_posterior, to_pgmpy

    from taskgrasp_skill.model_files import default_models_dir

    path = default_models_dir() / "human" / "full" / "handover"
    first, second = TaskNetwork.load(path), TaskNetwork.load(path)
    model = to_pgmpy(first.bn_)
    rng = np.random.default_rng(11)
    for i in range(40):
        ev = {n: v.states[rng.integers(len(v.states))] if v.kind == "discrete" else rng.normal(size=v.dim)
              for n, v in first.variables_.items() if n != "T"}
        if i % 5 == 4:  # partial evidence: a pattern of its own
            ev = {n: x for j, (n, x) in enumerate(ev.items()) if j % 2}
        got = first.posterior("T", ev)
        assert got.tobytes() == second.posterior("T", ev).tobytes(), ev
        row = first._row_evidence(ev, "T")  # what pyAgrum and pgmpy are given: states and likelihoods p(y | k)
        np.testing.assert_allclose(got, first._inference().posterior("T", row), atol=1e-12, rtol=0)
        if i % 8 == 0:
            np.testing.assert_allclose(got, pgmpy_posterior(model, "T", row), atol=1e-12, rtol=0)


def test_a_pattern_too_large_for_the_batch_path_falls_back_to_pyagrum(fitted: TaskNetwork, monkeypatch) -> None:
    """When eliminating a pattern would need too large a factor, `posterior` answers with pyAgrum instead."""
    import taskgrasp_skill.bn.network as network

    fresh = pickle.loads(pickle.dumps(fitted))  # no cached batch engines

    def too_large(*args: object, **kwargs: object) -> None:
        raise InvalidInputError("eliminating 'grip' needs a factor of 1e9 entries; use Inference row by row")

    monkeypatch.setattr(network, "BatchPosterior", too_large)
    ev = {"grip": [1.0, 1.0], "obj": "car"}
    expected = fresh._inference().posterior("T", fresh._row_evidence(ev, "T"))
    np.testing.assert_array_equal(fresh.posterior("T", ev), expected)
