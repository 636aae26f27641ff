"""SOM and 1-D discretisers, checked against independent computations (scipy, MiniSom, direct formulas)."""

from __future__ import annotations

import json
import pickle

import numpy as np
import pytest
from scipy.special import softmax
from scipy.stats import multivariate_normal, norm
from sklearn.base import clone

from taskgrasp_skill.discretize import BinsDiscretizer, SOMDiscretizer, SoftDiscretizer
from taskgrasp_skill.discretize.bins import equal_width_labels
from taskgrasp_skill.discretize.som import best_matching_units, som_grid_shape, train_batch_som
from taskgrasp_skill.exceptions import (
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    NotFittedError,
    UnknownNameError,
)


def manifold_data(n: int = 800, d: int = 12, seed: int = 0) -> np.ndarray:
    """A few clusters on a curved 2-D manifold in d dimensions (like hand configurations)."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-2, 2, size=(5, 2))
    z = centres[rng.integers(5, size=n)] + 0.3 * rng.normal(size=(n, 2))
    W = rng.normal(size=(2, d))
    return np.sin(z @ W) + 0.03 * rng.normal(size=(n, d))


def separated_clusters(k: int, d: int, n_per: int, seed: int) -> np.ndarray:
    """k unit-variance Gaussian clusters whose centres are 12 apart (scaled, shifted unit vectors)."""
    rng = np.random.default_rng(seed)
    centres = 12.0 / np.sqrt(2.0) * np.eye(d)[:k] + rng.normal(size=d)
    return np.concatenate([c + rng.normal(size=(n_per, d)) for c in centres])


def modes_1d(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.concatenate([rng.normal(0, 1, 300), rng.normal(7, 1, 250), rng.normal(13, 0.7, 200)])


@pytest.fixture(scope="module")
def som_fit() -> tuple[SOMDiscretizer, np.ndarray]:
    X = manifold_data()
    return SOMDiscretizer(random_state=0).fit(X), X


@pytest.fixture(scope="module")
def bins_fit() -> tuple[BinsDiscretizer, np.ndarray]:
    x = modes_1d(0)
    return BinsDiscretizer(random_state=0).fit(x), x


def _check_memberships(P: np.ndarray, n: int, k: int) -> None:
    assert P.shape == (n, k)
    assert np.all(np.isfinite(P))
    assert np.all(P >= 0)
    np.testing.assert_allclose(P.sum(axis=1), 1.0, atol=1e-12)


# --------------------------------------------------------------------------------- memberships
def test_som_memberships_are_distributions(som_fit):
    model, X = som_fit
    _check_memberships(model.transform(X), len(X), model.n_states_)
    far = X[:5] + 1e3  # far from every state: still a distribution, never NaN
    _check_memberships(model.transform(far), 5, model.n_states_)


def test_bins_memberships_are_distributions(bins_fit):
    model, x = bins_fit
    _check_memberships(model.transform(x), len(x), model.n_states_)
    _check_memberships(model.transform(np.array([[-1e6], [1e6]])), 2, model.n_states_)
    assert model.means_.shape == (model.n_states_, 1)
    assert model.covariances_.shape == (model.n_states_, 1, 1)


# ------------------------------------------------------------------------ densities vs scipy
def test_som_log_density_matches_scipy(som_fit):
    model, X = som_fit
    rows = X[::40]
    expected = np.column_stack(
        [multivariate_normal(model.means_[k], model.covariances_[k]).logpdf(rows) for k in range(model.n_states_)]
    )
    np.testing.assert_allclose(model.log_density(rows), expected, rtol=1e-9, atol=1e-8)
    np.testing.assert_allclose(model.transform(rows), softmax(np.log(model.weights_) + expected, axis=1), atol=1e-10)


def test_bins_log_density_matches_scipy(bins_fit):
    model, x = bins_fit
    rows = x[::25, None]
    sd = np.sqrt(model.covariances_[:, 0, 0])
    expected = norm(model.means_[:, 0], sd).logpdf(rows)
    np.testing.assert_allclose(model.log_density(rows), expected, rtol=1e-10, atol=1e-10)
    np.testing.assert_allclose(model.transform(rows), softmax(np.log(model.weights_) + expected, axis=1), atol=1e-10)


def test_weighted_and_most_likely_reconstruction(som_fit):
    model, X = som_fit
    P = model.transform(X[:30])
    expected = sum(P[:, [k]] * model.means_[k] for k in range(model.n_states_))  # eq. 9 term by term
    np.testing.assert_allclose(model.inverse_transform(P), expected, atol=1e-12)
    np.testing.assert_array_equal(model.inverse_transform(P, "most_likely"), model.means_[P.argmax(axis=1)])


# -------------------------------------------------------------------------- choosing K
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_davies_bouldin_finds_the_number_of_clusters(seed):
    X = separated_clusters(5, 6, 120, seed)
    model = SOMDiscretizer(random_state=seed).fit(X)
    assert model.n_states_ == 5
    assert min(model.db_scores_, key=model.db_scores_.get) == 5


def test_davies_bouldin_score_is_eq4():
    X = separated_clusters(4, 5, 100, 3)
    model = SOMDiscretizer(random_state=0).fit(X)
    hit = np.bincount(best_matching_units(X, model.som_prototypes_), minlength=len(model.som_prototypes_)) > 0
    W, labels = model.som_prototypes_[hit], model.unit_labels_[hit]
    ks = np.unique(labels)
    cent = np.array([W[labels == k].mean(0) for k in ks])
    s = np.array([np.linalg.norm(W[labels == k] - cent[i], axis=1).mean() for i, k in enumerate(ks)])
    ratios = [max((s[i] + s[j]) / np.linalg.norm(cent[i] - cent[j]) for j in range(len(ks)) if j != i) for i in range(len(ks))]
    paper_index = 0.5 * np.mean(ratios)  # eq. 4 with its 1/2; db_scores_ holds the standard (x2) index
    assert model.db_scores_[len(ks)] == pytest.approx(2.0 * paper_index, rel=1e-10)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bic_finds_the_number_of_modes(seed):
    model = BinsDiscretizer(random_state=seed).fit(modes_1d(seed))
    assert model.n_states_ == 3
    np.testing.assert_allclose(np.sort(model.means_[:, 0]), [0, 7, 13], atol=0.3)


def test_bins_bic_is_the_textbook_formula(bins_fit):
    model, x = bins_fit
    k = model.n_states_
    loglik = model.score_samples(x[:, None]).sum()
    # Recompute log p(x) with scipy, then BIC = -2 log L + (3K - 1) log N.
    mix = np.log(np.sum(model.weights_ * norm(model.means_[:, 0], np.sqrt(model.covariances_[:, 0, 0])).pdf(x[:, None]), axis=1))
    assert loglik == pytest.approx(mix.sum(), rel=1e-10)
    assert model.bic_scores_[k] == pytest.approx(-2 * mix.sum() + (3 * k - 1) * np.log(len(x)), rel=1e-6)


# ----------------------------------------------------------------- reconstruction vs K
def _recon_error(model, X):
    return np.linalg.norm(model.inverse_transform(model.transform(X)) - X, axis=1).mean()


def test_som_reconstruction_error_falls_with_k():
    X = manifold_data(seed=1)
    errors = [_recon_error(SOMDiscretizer(k_range=(k, k), random_state=0).fit(X), X) for k in (2, 4, 8, 16)]
    assert all(a > b for a, b in zip(errors, errors[1:])), errors


def test_bins_reconstruction_error_falls_with_k():
    x = np.random.default_rng(4).gamma(2.0, 1.0, size=600)[:, None]
    errors = [_recon_error(BinsDiscretizer(k_range=(k, k), random_state=0).fit(x), x) for k in (1, 2, 4, 8)]
    assert all(a > b for a, b in zip(errors, errors[1:])), errors


# ------------------------------------------------------------------------------ the SOM
def test_batch_som_quantises_like_minisom():
    minisom = pytest.importorskip("minisom")
    X = manifold_data(n=600, d=8, seed=2)
    shape = som_grid_shape(X, 120)
    W = train_batch_som(X, shape, 30)
    ours = np.linalg.norm(X - W[best_matching_units(X, W)], axis=1).mean()
    ref = minisom.MiniSom(shape[0], shape[1], X.shape[1], sigma=max(shape) / 4, learning_rate=0.5, random_seed=0)
    ref.pca_weights_init(X)
    ref.train(X, 5000, random_order=True)
    assert ours == pytest.approx(ref.quantization_error(X), rel=0.35)
    assert ours < np.linalg.norm(X - X.mean(0), axis=1).mean() / 3


def test_som_grid_shape_follows_principal_axes():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(500, 3)) * [4.0, 1.0, 0.1]
    rows, cols = som_grid_shape(X, 100)
    assert 80 <= rows * cols <= 120
    assert rows / cols == pytest.approx(4.0, rel=0.3)  # sqrt(lambda_1 / lambda_2) = sqrt(16 / 1)


def test_equal_width_labels():
    x = np.array([0.0, 0.49, 0.5, 0.99, 1.0])
    np.testing.assert_array_equal(equal_width_labels(x, 2), [0, 0, 1, 1, 1])


# ------------------------------------------------------------------------ degenerate data
def test_empty_and_one_point_bins_are_handled():
    x = np.concatenate([np.zeros(50), [10.0]])  # bins between 0 and 10 are empty; one point at 10
    model = BinsDiscretizer(k_range=(5, 5), random_state=0).fit(x)
    assert model.n_states_ == 2
    assert np.all(model.covariances_ > 0)
    _check_memberships(model.transform(x), len(x), 2)


def test_constant_feature_gives_one_finite_state():
    model = BinsDiscretizer(random_state=0).fit(np.full(40, 3.0))
    assert model.n_states_ == 1
    _check_memberships(model.transform([[3.0], [4.0]]), 2, 1)


def test_som_small_clusters_stay_finite():
    rng = np.random.default_rng(5)
    X = np.concatenate([rng.normal(size=(200, 20)), rng.normal(size=(2, 20)) + 30.0])  # tiny 20-D cluster
    model = SOMDiscretizer(k_range=(2, 6), random_state=0).fit(X)
    assert np.all(np.isfinite(model.log_density(X)))
    _check_memberships(model.transform(X), len(X), model.n_states_)


# --------------------------------------------------------------------------- bad input
@pytest.mark.parametrize("factory", [lambda: SOMDiscretizer(random_state=0), lambda: BinsDiscretizer(random_state=0)])
def test_bad_input_raises_typed_errors(factory):
    model = factory()
    d = 3 if isinstance(model, SOMDiscretizer) else 1
    X = np.random.default_rng(0).normal(size=(120, d))
    with pytest.raises(NotFittedError):
        model.transform(X)
    with pytest.raises(NotFittedError):
        model.inverse_transform(np.ones((1, 2)) / 2)
    bad = X.copy()
    bad[3, 0] = np.nan
    with pytest.raises(NonFiniteError, match="row 3"):
        factory().fit(bad)
    with pytest.raises(DimensionError):
        factory().fit(X[None])  # 3-D
    model.fit(X)
    with pytest.raises(DimensionError, match="columns"):
        model.transform(np.ones((4, d + 1)))
    with pytest.raises(DimensionError):
        model.transform(np.ones((2, 2, d)))
    with pytest.raises(NonFiniteError):
        model.transform(np.full((1, d), np.inf))
    with pytest.raises(DimensionError):
        model.inverse_transform(np.ones((1, model.n_states_ + 1)) / (model.n_states_ + 1))
    with pytest.raises(InvalidInputError, match="sum to 1"):
        model.inverse_transform(np.full((1, model.n_states_), 0.9))
    with pytest.raises(UnknownNameError, match="weighted"):
        model.inverse_transform(np.eye(model.n_states_)[:1], method="mode")


def test_bad_parameters_raise():
    X = np.random.default_rng(0).normal(size=(50, 2))
    for k_range in [(0, 3), (5, 2), (1, 4), "ab", (2.5, 4)]:
        with pytest.raises(InvalidInputError):
            SOMDiscretizer(k_range=k_range).fit(X)
    with pytest.raises(InvalidInputError):
        SOMDiscretizer(reg_covar=0).fit(X)
    with pytest.raises(DimensionError, match="one feature"):
        BinsDiscretizer().fit(X)
    with pytest.raises(InvalidInputError):
        BinsDiscretizer(k_range=(0, 2)).fit(X[:, 0])


# ------------------------------------------------------------------------- reproducibility
def test_seeded_fits_are_identical():
    X = manifold_data(n=400, seed=6)
    a = SOMDiscretizer(random_state=7).fit(X).transform(X)
    b = SOMDiscretizer(random_state=7).fit(X).transform(X)
    np.testing.assert_array_equal(a, b)
    x = modes_1d(6)
    np.testing.assert_array_equal(
        BinsDiscretizer(random_state=7).fit(x).transform(x), BinsDiscretizer(random_state=7).fit(x).transform(x)
    )


def test_pickle_and_clone(som_fit):
    model, X = som_fit
    again = pickle.loads(pickle.dumps(model))
    np.testing.assert_array_equal(again.transform(X[:10]), model.transform(X[:10]))
    assert clone(model).get_params() == model.get_params()


def save_and_load(model: SoftDiscretizer, directory) -> SoftDiscretizer:
    """Round trip through plain files the way a network saves discretisers: JSON + .npz, no pickle."""
    state = model.get_state()
    (directory / "state.json").write_text(json.dumps({k: state[k] for k in ("class", "params", "attributes")}))
    np.savez(directory / "arrays.npz", **state["arrays"])
    meta = json.loads((directory / "state.json").read_text())
    with np.load(directory / "arrays.npz", allow_pickle=False) as npz:
        meta["arrays"] = {k: npz[k] for k in npz.files}
    return SoftDiscretizer.from_state(meta)


@pytest.mark.parametrize("kind", ["som", "bins", "label_bins"])
def test_state_round_trip(kind, som_fit, bins_fit, tmp_path):
    if kind == "label_bins":
        from taskgrasp_skill.discretize.label_bins import LabelBinsDiscretizer

        x, y = noisy_threshold()
        bins_fit = LabelBinsDiscretizer().fit(x, y), x
    model, X = som_fit if kind == "som" else bins_fit
    rows = X[:20] if kind == "som" else X[:20, None]
    again = save_and_load(model, tmp_path)
    assert type(again) is type(model)
    np.testing.assert_array_equal(again.transform(rows), model.transform(rows))
    P = model.transform(rows)
    np.testing.assert_array_equal(again.inverse_transform(P), model.inverse_transform(P))
    assert again.get_params() == model.get_params()


# ------------------------------------------------------------------------ label-aware 1-D states
def noisy_threshold(n: int = 1500, seed: int = 0, threshold: float = -1.0 / 6.0, flip: float = 0.1):
    """x uniform on [-0.5, 0.5], y = [x < threshold] with a share `flip` of the labels flipped."""
    rng = np.random.default_rng(seed)
    x = rng.uniform(-0.5, 0.5, n)
    y = (x < threshold).astype(int)
    flipped = rng.random(n) < flip
    y[flipped] = 1 - y[flipped]
    return x, y


def best_single_cut(x: np.ndarray, y: np.ndarray) -> float:
    """The midpoint between sorted values that minimises the weighted label entropy, by enumeration."""
    order = np.argsort(x)
    xs, ys = x[order], y[order]

    def entropy(v):
        p = v.mean()
        return 0.0 if p in (0.0, 1.0) else -(p * np.log(p) + (1 - p) * np.log(1 - p))

    scores = [(i * entropy(ys[:i]) + (len(ys) - i) * entropy(ys[i:]), 0.5 * (xs[i - 1] + xs[i]))
              for i in range(1, len(ys)) if xs[i] > xs[i - 1]]
    return min(scores)[1]


def test_label_bins_cut_where_the_label_changes():
    from taskgrasp_skill.discretize.label_bins import LabelBinsDiscretizer

    x, y = noisy_threshold()
    model = LabelBinsDiscretizer(k_range=(2, 2)).fit(x, y)
    assert model.n_states_ == 2
    assert model.edges_[1] == pytest.approx(best_single_cut(x, y), abs=1e-9)
    assert abs(model.edges_[1] + 1.0 / 6.0) < 0.02
    # BIC keeps the one cut the labels support: the noise gives no reason for more states
    assert LabelBinsDiscretizer().fit(x, y).n_states_ == 2
    # a label-blind discretiser's states follow the uniform density, not the rule
    blind = BinsDiscretizer(k_range=(2, 10), random_state=0).fit(x)
    assert blind.n_states_ == 1 or np.abs(blind.means_[:, 0] + 1.0 / 6.0).min() < 0.2


def test_label_bins_densities_integrate_to_one_and_cross_at_the_cut():
    from scipy.integrate import quad

    from taskgrasp_skill.discretize.label_bins import LabelBinsDiscretizer

    x, y = noisy_threshold(seed=1)
    model = LabelBinsDiscretizer(k_range=(2, 2)).fit(x, y)
    for k in range(model.n_states_):
        mass, _ = quad(lambda v: np.exp(model.log_density([[v]])[0, k]), -1.0, 1.0, points=list(model.edges_),
                       limit=200)
        assert mass == pytest.approx(1.0, abs=1e-6)
    # the blurred uniform density: (Phi((x-a)/s) - Phi((x-b)/s)) / (b - a), here far into the tails too
    a, b, s = model.edges_[0], model.edges_[1], model.scale_
    for v in (a - 0.05, a, 0.5 * (a + b), b + 0.01, b + 0.3):
        # scipy's upper tail (sf) beyond the interval: 1 - cdf there would cancel to zero
        mass = norm.sf((v - b) / s) - norm.sf((v - a) / s) if v > b else norm.cdf((v - a) / s) - norm.cdf((v - b) / s)
        expected = mass / (b - a)
        got = np.exp(model.log_density([[v]])[0, 0])
        assert got == pytest.approx(expected, rel=1e-6, abs=1e-300)
    assert np.isfinite(model.log_density([[50.0], [-50.0]])).all()
    # at the cut each state's density is half its inside value, so the lower state's likelihood over the
    # upper's is the inverse ratio of their widths
    cut = model.edges_[1]
    ratio = np.exp(np.diff(model.log_density([[cut]])[0]))[0]
    widths = np.diff(model.edges_)
    assert ratio == pytest.approx(widths[0] / widths[1], rel=1e-6)
    _check_memberships(model.transform(x[:, None]), len(x), 2)
    # memberships switch within a few blur widths of the cut
    near = model.transform([[cut - 4 * s], [cut + 4 * s]])
    assert near[0, 0] > 0.99 and near[1, 1] > 0.99


def test_label_bins_in_a_network_are_fitted_against_the_target(tmp_path):
    from taskgrasp_skill.bn import TaskNetwork, Variable
    from taskgrasp_skill.discretize.label_bins import LabelBinsDiscretizer

    x, y = noisy_threshold(seed=2)
    variables = [Variable.continuous("h", 1, discretizer=LabelBinsDiscretizer()), Variable.discrete("T", (0, 1))]
    net = TaskNetwork(variables, "T", random_state=0).fit({"h": x, "T": y})
    edges = net.discretizers_["h"].edges_
    assert np.abs(edges - (-1.0 / 6.0)).min() < 0.02
    # in the middle of a state the posterior is the label rate among the training rows of that state
    queries = np.array([0.5 * (a + b) for a, b in zip(edges[:-1], edges[1:])])
    p = net.predict_proba({"h": queries})[:, 1]
    states = net.discretizers_["h"].predict(x[:, None])
    rates = [y[states == k].mean() for k in range(len(queries))]
    np.testing.assert_allclose(p, rates, atol=0.01)
    net.save(tmp_path / "net")
    again = TaskNetwork.load(tmp_path / "net")
    np.testing.assert_array_equal(again.predict_proba({"h": np.array([-0.2, -0.13])}),
                                  net.predict_proba({"h": np.array([-0.2, -0.13])}))


def test_label_bins_bad_input():
    from taskgrasp_skill.discretize.label_bins import LabelBinsDiscretizer

    x, y = noisy_threshold(n=200)
    with pytest.raises(InvalidInputError, match="labels"):
        LabelBinsDiscretizer().fit(x)
    with pytest.raises(DimensionError, match="y must have shape"):
        LabelBinsDiscretizer().fit(x, y[:-1])
    with pytest.raises(DimensionError, match="one feature"):
        LabelBinsDiscretizer().fit(np.c_[x, x], y)
    with pytest.raises(NonFiniteError):
        LabelBinsDiscretizer().fit(np.r_[x[:-1], np.nan], y)
    for bad in (0.0, 0.5, True, "a"):
        with pytest.raises(InvalidInputError, match="edge_width"):
            LabelBinsDiscretizer(edge_width=bad).fit(x, y)
    with pytest.raises(InvalidInputError, match="k_range"):
        LabelBinsDiscretizer(k_range=(0, 3)).fit(x, y)
    with pytest.raises(NotFittedError):
        LabelBinsDiscretizer().transform(x)
    model = LabelBinsDiscretizer().fit(np.full(30, 2.0), y[:30])  # a constant feature: one finite state
    assert model.n_states_ == 1
    _check_memberships(model.transform([[2.0], [9.0]]), 2, 1)
    assert np.isfinite(model.log_density([[2.0]])).all()
