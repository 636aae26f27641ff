"""Tests of the baselines against independent computations (scikit-learn, finite differences, direct formulas)."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import minimize
from scipy.spatial.distance import cdist
from sklearn.base import clone
from sklearn.datasets import make_circles, make_classification
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as Const
from sklearn.kernel_approximation import Nystroem
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import roc_auc_score
from sklearn.model_selection import GridSearchCV, StratifiedKFold
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_limits

from taskgrasp_skill.baselines import KLRCV, GPRegression, KernelLogisticRegression
from taskgrasp_skill.exceptions import (
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    NotFittedError,
    UnknownNameError,
)


@pytest.fixture(autouse=True)
def _one_blas_thread():
    with threadpool_limits(limits=1):
        yield


def _circles(n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    return make_circles(n, noise=0.1, factor=0.5, random_state=seed)


def _task_data(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A nonlinear 10-D problem: the label depends on a radius in 3 informative dimensions."""
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 10)) * np.array([1, 2, 0.5, 1, 1, 3, 1, 1, 1, 1])
    r = np.sqrt(X[:, 0] ** 2 + (X[:, 1] / 2) ** 2 + (2 * X[:, 2]) ** 2)
    y = (r + 0.3 * rng.normal(size=n) > 1.5).astype(int)
    return X, y


# ---------------------------------------------------------------- kernel logistic regression


def test_klr_separates_concentric_circles_where_linear_lr_cannot():
    X, y = _circles(400, 0)
    Xt, yt = _circles(400, 1)
    klr = KernelLogisticRegression(eta=1e-2, bandwidth=0.5).fit(X, y)
    lin = LogisticRegression().fit(X, y)
    assert roc_auc_score(yt, klr.predict_proba(Xt)[:, 1]) > 0.95
    assert abs(roc_auc_score(yt, lin.decision_function(Xt)) - 0.5) < 0.15
    assert np.mean(klr.predict(Xt) == yt) > 0.9


@pytest.mark.parametrize("method", ["exact", "nystroem"])
def test_linear_kernel_equals_sklearn_logistic_regression(method):
    # Linear kernel on standardised X: f = X X^T w + b = X beta + b with beta = X^T w and
    # eta w^T K w = eta ||beta||^2, so eq. 2 is sum loss + eta ||beta||^2. sklearn minimises
    # C sum loss + ||beta||^2 / 2, the same objective times C when C = 1 / (2 eta).
    X, y = make_classification(300, 6, n_informative=4, random_state=0)
    eta = 0.05
    klr = KernelLogisticRegression(eta=eta, kernel="linear", method=method, n_components=1000, tol=1e-12)
    klr.fit(X, y)
    Xs = StandardScaler().fit_transform(X)
    ref = LogisticRegression(C=1.0 / (2 * eta), tol=1e-12, max_iter=10_000).fit(Xs, y)
    np.testing.assert_allclose(klr.predict_proba(X), ref.predict_proba(Xs), atol=1e-4)


def test_exact_klr_gradient_of_eq2_vanishes_at_the_solution():
    X, y = _task_data(150)
    eta, bw = 0.02, 2.0
    klr = KernelLogisticRegression(eta=eta, bandwidth=bw, tol=1e-12).fit(X, y)
    Xs = (X - X.mean(0)) / X.std(0)
    K = np.exp(-cdist(Xs, Xs, "sqeuclidean") / (2 * bw**2))  # built here, independently of the estimator

    def objective(theta: np.ndarray) -> float:  # eq. 2 with the intercept
        f = K @ theta[:-1] + theta[-1]
        return float(np.sum(np.logaddexp(0, f) - y * f) + eta * theta[:-1] @ K @ theta[:-1])

    theta = np.append(klr.dual_coef_, klr.intercept_)
    h = 1e-5
    fd = np.array([(objective(theta + h * e) - objective(theta - h * e)) / (2 * h) for e in np.eye(theta.size)])
    assert np.max(np.abs(fd)) < 1e-5
    # and no other optimiser finds a lower objective
    ref = minimize(objective, np.zeros(theta.size), method="L-BFGS-B", options={"maxiter": 5000, "gtol": 1e-9})
    assert objective(theta) <= ref.fun + 1e-6
    # the fitted decision function is eq. 1 evaluated with that kernel
    np.testing.assert_allclose(klr.decision_function(X), K @ theta[:-1] + theta[-1], atol=1e-9)


def test_nystroem_with_all_points_as_landmarks_equals_exact():
    X, y = _task_data(250)
    kw = dict(eta=0.01, bandwidth=2.5, tol=1e-12)
    exact = KernelLogisticRegression(**kw).fit(X, y)
    ny = KernelLogisticRegression(method="nystroem", n_components=250, **kw).fit(X, y)
    Xt, _ = _task_data(300, seed=1)
    np.testing.assert_allclose(ny.predict_proba(Xt), exact.predict_proba(Xt), atol=1e-4)


def test_nystroem_solution_equals_sklearn_logistic_regression_on_its_features():
    X, y = _task_data(400)
    eta, bw = 0.01, 3.0
    ny = KernelLogisticRegression(eta=eta, bandwidth=bw, method="nystroem", n_components=60, random_state=0, tol=1e-12)
    ny.fit(X, y)
    Xs = StandardScaler().fit_transform(X)
    feats = Nystroem(gamma=0.5 / bw**2, n_components=60).fit(ny.centers_)  # same landmarks
    ref = LogisticRegression(C=1 / (2 * eta), tol=1e-12, max_iter=10_000).fit(feats.transform(Xs), y)
    np.testing.assert_allclose(ny.decision_function(X), ref.decision_function(feats.transform(Xs)), atol=1e-4)


def test_nystroem_300_landmarks_matches_exact_auc_on_2000_points():
    X, y = _task_data(2000)
    Xt, yt = _task_data(2000, seed=1)
    exact = KernelLogisticRegression(eta=0.01, bandwidth=2.5).fit(X, y)
    ny = KernelLogisticRegression(eta=0.01, bandwidth=2.5, method="nystroem", n_components=300, random_state=0)
    ny.fit(X, y)
    auc_exact = roc_auc_score(yt, exact.decision_function(Xt))
    auc_ny = roc_auc_score(yt, ny.decision_function(Xt))
    assert auc_exact > 0.9
    assert abs(auc_ny - auc_exact) < 0.01


def test_klr_seeded_runs_are_reproducible_and_clone_keeps_params():
    X, y = _task_data(300)
    est = KernelLogisticRegression(method="nystroem", n_components=40, random_state=3, landmarks="random")
    a, b = clone(est).fit(X, y), clone(est).fit(X, y)
    np.testing.assert_array_equal(a.centers_, b.centers_)
    np.testing.assert_array_equal(a.decision_function(X), b.decision_function(X))
    assert clone(est).get_params() == est.get_params()


def test_probabilities_are_finite_far_from_the_data():
    X, y = _task_data(200)
    klr = KernelLogisticRegression(eta=1e-4, bandwidth=1.0).fit(X, y)
    P = klr.predict_proba(np.vstack([X[:5] * 1e6, np.full((1, 10), 1e300)]))
    assert np.all(np.isfinite(P)) and np.allclose(P.sum(axis=1), 1.0)


def test_klrcv_skips_an_overfitting_bandwidth_and_refits():
    X, y = _task_data(500)
    Xt, yt = _task_data(1000, seed=1)
    cv = KLRCV(etas=(1e-3, 1e-1), bandwidths=(0.01, 1.0, 3.0), cv=5, n_components=100, random_state=0).fit(X, y)
    scores = cv.cv_results_["mean_test_score"].reshape(3, 2)
    assert cv.best_params_["bandwidth"] != 0.01
    assert scores[0].max() < 0.7  # tiny bandwidth: every validation point is far from all kernels
    assert cv.best_score_ == pytest.approx(scores.max())
    assert cv.best_estimator_.get_params()["bandwidth"] == cv.best_params_["bandwidth"]
    # the choice is close to the best grid point judged on fresh data
    held_out = [
        roc_auc_score(yt, clone(cv.best_estimator_).set_params(**p).fit(X, y).decision_function(Xt))
        for p in cv.cv_results_["params"]
    ]
    chosen = roc_auc_score(yt, cv.predict_proba(Xt)[:, 1])
    assert chosen > 0.85 and chosen >= max(held_out) - 0.02


@pytest.mark.parametrize("method", ["nystroem", "exact"])
def test_klrcv_scores_equal_sklearn_gridsearchcv(method):
    X, y = _task_data(240)
    folds = StratifiedKFold(3, shuffle=True, random_state=0)
    grid = {"eta": [1e-3, 1e-2, 1e-1], "bandwidth": [1.0, 3.0]}
    kw = dict(method=method, n_components=50, tol=1e-10, random_state=0)
    ours = KLRCV(etas=grid["eta"], bandwidths=grid["bandwidth"], cv=folds, **kw).fit(X, y)
    ref = GridSearchCV(KernelLogisticRegression(**kw), grid, cv=folds, scoring="roc_auc").fit(X, y)
    ref_scores = {
        (p["bandwidth"], p["eta"]): s for p, s in zip(ref.cv_results_["params"], ref.cv_results_["mean_test_score"])
    }
    for p, s in zip(ours.cv_results_["params"], ours.cv_results_["mean_test_score"]):
        assert s == pytest.approx(ref_scores[(p["bandwidth"], p["eta"])], abs=1e-6)
    assert ours.best_score_ == pytest.approx(ref.best_score_, abs=1e-6)


def test_klrcv_parallel_folds_equal_serial():
    X, y = _task_data(200)
    kw = dict(etas=(1e-2, 1e-1), bandwidths=(2.0,), cv=4, n_components=30, random_state=0)
    serial = KLRCV(n_jobs=1, **kw).fit(X, y)
    parallel = KLRCV(n_jobs=2, **kw).fit(X, y)
    np.testing.assert_allclose(parallel.cv_results_["mean_test_score"], serial.cv_results_["mean_test_score"])
    np.testing.assert_array_equal(parallel.predict_proba(X), serial.predict_proba(X))


# ---------------------------------------------------------------- GP regression


def _gp_data(n: int = 120, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 3)) * np.array([1.0, 5.0, 0.2])
    Y = np.column_stack([np.sin(X[:, 0]) + 0.1 * X[:, 1], np.cos(5 * X[:, 2]), X[:, 0] * X[:, 1] / 5])
    return X, Y + 0.1 * rng.normal(size=Y.shape)


@pytest.mark.parametrize("ard", [True, False])
def test_gp_analytic_gradient_matches_finite_differences(ard):
    X, Y = _gp_data()
    gp = GPRegression(ard=ard, optimize=False).fit(X, Y)
    theta = np.log([0.7, 1.3, 2.0, 1.5, 0.05]) if ard else np.log([1.1, 1.5, 0.05])
    value, grad = gp.log_marginal_likelihood(theta, eval_gradient=True)
    h = 1e-6
    fd = np.array(
        [(gp.log_marginal_likelihood(theta + h * e) - gp.log_marginal_likelihood(theta - h * e)) / (2 * h)
         for e in np.eye(theta.size)]
    )
    np.testing.assert_allclose(grad, fd, rtol=1e-5, atol=1e-5)


def test_gp_fixed_hyperparameters_equal_sklearn():
    X, Y = _gp_data()
    Xt, _ = _gp_data(40, seed=1)
    ell, s2, n2 = np.array([0.7, 1.3, 2.0]), 1.5, 0.05
    gp = GPRegression(length_scale=ell, signal_variance=s2, noise_variance=n2, optimize=False).fit(X, Y)
    sx = StandardScaler().fit(X)
    kernel = Const(s2, "fixed") * RBF(ell, "fixed") + WhiteKernel(n2, "fixed")
    ref = GaussianProcessRegressor(kernel, alpha=0.0, optimizer=None, normalize_y=True).fit(sx.transform(X), Y)
    mean, std = gp.predict(Xt, return_std=True)
    ref_mean, ref_std = ref.predict(sx.transform(Xt), return_std=True)
    np.testing.assert_allclose(mean, ref_mean, atol=1e-6)
    np.testing.assert_allclose(std, ref_std, atol=1e-6)
    assert gp.log_marginal_likelihood_value_ == pytest.approx(ref.log_marginal_likelihood_value_, abs=1e-6)


def test_gp_ml2_reaches_at_least_sklearns_optimum():
    X, Y = _gp_data()
    gp = GPRegression(random_state=0).fit(X, Y)
    kernel = Const(1.0, (1e-3, 1e3)) * RBF(np.ones(3), (1e-2, 1e3)) + WhiteKernel(0.1, (1e-6, 10.0))
    ref = GaussianProcessRegressor(kernel, alpha=0.0, normalize_y=True, n_restarts_optimizer=2, random_state=0)
    ref.fit(StandardScaler().fit_transform(X), Y)
    assert gp.log_marginal_likelihood_value_ >= ref.log_marginal_likelihood_value_ - 1e-3
    # it fits: held-out error well below the outputs' spread
    Xt, Yt = _gp_data(200, seed=2)
    assert np.mean((gp.predict(Xt) - Yt) ** 2) < 0.3 * np.mean(Yt.var(axis=0))


def test_gp_max_points_and_single_output():
    X, Y = _gp_data(200)
    gp = GPRegression(max_points=80, random_state=0).fit(X, Y[:, 0])
    mean, std = gp.predict(X[:7], return_std=True)
    assert mean.shape == (7,) and std.shape == (7,) and np.all(std > 0)
    again = GPRegression(max_points=80, random_state=0).fit(X, Y[:, 0])
    np.testing.assert_array_equal(again.length_scale_, gp.length_scale_)
    assert gp.alpha_.shape == (200, 1)  # the posterior is conditioned on every row


# ---------------------------------------------------------------- bad input


def test_klr_bad_input_raises_typed_errors():
    X, y = _task_data(60)
    with pytest.raises(NotFittedError):
        KernelLogisticRegression().predict_proba(X)
    with pytest.raises(NotFittedError):
        KLRCV().predict(X)
    Xn = X.copy()
    Xn[3, 2] = np.nan
    with pytest.raises(NonFiniteError, match="row 3, column 2"):
        KernelLogisticRegression().fit(Xn, y)
    with pytest.raises(InvalidInputError, match="2 classes"):
        KernelLogisticRegression().fit(X, np.zeros(60))
    with pytest.raises(InvalidInputError, match="2 classes"):
        KLRCV().fit(X, np.arange(60) % 3)
    with pytest.raises(InvalidInputError, match="60 rows"):
        KernelLogisticRegression().fit(X, y[:-1])
    with pytest.raises(DimensionError):
        KernelLogisticRegression().fit(X[None], y)
    with pytest.raises(UnknownNameError):
        KernelLogisticRegression(kernel="poly").fit(X, y)
    with pytest.raises(InvalidInputError, match="eta"):
        KernelLogisticRegression(eta=0.0).fit(X, y)
    klr = KernelLogisticRegression().fit(X, y)
    with pytest.raises(DimensionError, match="expected 10"):
        klr.predict(X[:, :4])
    with pytest.raises(NonFiniteError):
        klr.predict_proba(Xn)


def test_gp_bad_input_raises_typed_errors():
    X, Y = _gp_data(30)
    with pytest.raises(NotFittedError):
        GPRegression().predict(X)
    Yn = Y.copy()
    Yn[0, 0] = np.inf
    with pytest.raises(NonFiniteError):
        GPRegression().fit(X, Yn)
    with pytest.raises(DimensionError):
        GPRegression().fit(X, Y[:-1])
    with pytest.raises(DimensionError):
        GPRegression(length_scale=[1.0, 2.0]).fit(X, Y)
    with pytest.raises(InvalidInputError):
        GPRegression(noise_variance_bounds=(1.0, 0.1)).fit(X, Y)
    gp = GPRegression(optimize=False).fit(X, Y)
    with pytest.raises(DimensionError):
        gp.predict(X[:, :2])
    with pytest.raises(DimensionError):
        gp.log_marginal_likelihood(np.zeros(2))
