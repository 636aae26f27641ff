"""The sparse GP-LVM discretiser, checked against dense numpy/scipy formulas and finite differences."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from scipy.special import logsumexp, softmax
from scipy.stats import multivariate_normal

from taskgrasp_skill.discretize import LatentDiscretizer, SoftDiscretizer
from taskgrasp_skill.discretize.latent import _JITTER, collapsed_bound, fixed_mean_em, inducing_log_prior
from taskgrasp_skill.exceptions import DimensionError, InvalidInputError, NonFiniteError, NotFittedError


def curve_data(n: int, d: int = 6, seed: int = 0) -> np.ndarray:
    """Clusters along a 2-D latent curve mapped smoothly into d dimensions."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-2, 2, size=(4, 2))
    z = centres[rng.integers(4, size=n)] + 0.25 * rng.normal(size=(n, 2))
    W = rng.normal(size=(2, d))
    return 0.5 + np.sin(z @ W) + 0.03 * rng.normal(size=(n, d))


@pytest.fixture(scope="module")
def fitted() -> tuple[LatentDiscretizer, np.ndarray]:
    Y = curve_data(150)
    return LatentDiscretizer(n_inducing=8, max_iter=300, random_state=0).fit(Y), Y


def _rbf_np(A, B, variance, ls):
    d2 = (((A[:, None, :] - B[None, :, :]) / ls) ** 2).sum(-1)
    return variance * np.exp(-0.5 * d2)


def _unpack_np(model, params):
    n, q, m = len(model.latent_), model.n_latent, model.n_inducing
    X = params[: n * q].reshape(n, q)
    Xu = params[n * q : (n + m) * q].reshape(m, q)
    h = params[(n + m) * q :]  # log variance, log lengthscale(s), log noise
    return X, Xu, np.exp(h[0]), np.broadcast_to(np.exp(h[1:-1]), (q,)), np.exp(h[-1])


def _dense_bound(X, Xu, Y, variance, ls, noise):
    """log N(Y | 0, Q_ff + s2 I) - D tr(K_ff - Q_ff) / (2 s2) with dense N x N matrices."""
    Kuu = _rbf_np(Xu, Xu, variance, ls) + _JITTER * variance * np.eye(len(Xu))
    Kuf = _rbf_np(Xu, X, variance, ls)
    Qff = Kuf.T @ np.linalg.solve(Kuu, Kuf)
    cov = Qff + noise * np.eye(len(X))
    fit = sum(multivariate_normal(np.zeros(len(X)), cov).logpdf(Y[:, j]) for j in range(Y.shape[1]))
    return fit - Y.shape[1] * (len(X) * variance - np.trace(Qff)) / (2 * noise)


def _dense_gp_mean(model, Y, Z):
    """Sparse-GP posterior mean K_zu (s2 K_uu + K_uf K_fu)^-1 K_uf (Y - mean) + mean, by a direct solve."""
    Xu, v, ls, s2 = model.inducing_inputs_, model.kernel_variance_, model.lengthscales_, model.noise_variance_
    Kuu = _rbf_np(Xu, Xu, v, ls) + _JITTER * v * np.eye(len(Xu))
    Kuf = _rbf_np(Xu, model.latent_, v, ls)
    alpha = np.linalg.solve(s2 * Kuu + Kuf @ Kuf.T, Kuf @ (Y - Y.mean(0)))
    return _rbf_np(Z, Xu, v, ls) @ alpha + Y.mean(0)


# ------------------------------------------------------------------ objective and gradient
@pytest.mark.parametrize("ard", [False, True])
def test_objective_gradient_matches_central_differences(ard):
    Y = curve_data(30, d=4, seed=1)
    model = LatentDiscretizer(n_inducing=5, ard=ard, max_iter=20, random_state=0).fit(Y)
    rng = np.random.default_rng(0)
    p = model.params_ + 0.05 * rng.normal(size=model.params_.size)  # away from the optimum: gradient not ~0
    g = model.objective_grad(p)
    fd = np.empty_like(p)
    for i in range(p.size):
        h = 1e-5 * max(1.0, abs(p[i]))
        e = np.zeros_like(p)
        e[i] = h
        fd[i] = (model.objective(p + e) - model.objective(p - e)) / (2 * h)
    assert np.linalg.norm(g - fd) / np.linalg.norm(fd) < 1e-5


def test_objective_is_the_dense_posterior(fitted):
    model, Y = fitted
    p = model.params_
    X, Xu, v, ls, s2 = _unpack_np(model, p)
    Yc = Y - Y.mean(0)
    beta = model.prior_weight * Y.shape[0] * Y.shape[1]
    D = _rbf_np(Xu, Xu, 1.0, model.prior_lengthscale).sum() - len(Xu)
    log_pu = 0.5 * np.log(beta / (2 * np.pi)) - 0.5 * beta * D
    log_px = multivariate_normal(np.zeros(2), np.eye(2)).logpdf(X).sum()
    expected = -(_dense_bound(X, Xu, Yc, v, ls, s2) + log_px + log_pu)
    assert model.objective(p) == pytest.approx(expected, rel=1e-9)
    assert model.objective_ == pytest.approx(expected, rel=1e-9)


def test_collapsed_bound_equals_dense_formula():
    rng = np.random.default_rng(2)
    X, Xu, Y = rng.normal(size=(40, 2)), rng.normal(size=(6, 2)), rng.normal(size=(40, 3))
    ls = np.array([0.7, 1.3])
    got = float(collapsed_bound(X, Xu, Y, 1.5, ls, 0.2))
    assert got == pytest.approx(_dense_bound(X, Xu, Y, 1.5, ls, 0.2), rel=1e-10)
    # Inducing inputs at the data make Q_ff = K_ff (up to jitter): the bound is the exact GP marginal likelihood.
    exact = _rbf_np(X[:6], X[:6], 1.5, ls) + 0.2 * np.eye(6)
    direct = sum(multivariate_normal(np.zeros(6), exact).logpdf(Y[:6, j]) for j in range(3))
    assert float(collapsed_bound(X[:6], X[:6], Y[:6], 1.5, ls, 0.2)) == pytest.approx(direct, rel=1e-5)


def test_inducing_prior_is_eq7():
    rng = np.random.default_rng(3)
    Xu = rng.normal(size=(7, 2))
    theta, beta = 0.8, 12.0
    D = 0.0
    for i in range(7):
        for j in range(7):
            if i != j:
                D += np.exp(-np.sum((Xu[i] - Xu[j]) ** 2) / (2 * theta**2))
    expected = np.log(np.sqrt(beta / (2 * np.pi)) * np.exp(-0.5 * beta * np.sqrt(D) ** 2))
    assert float(inducing_log_prior(Xu, theta, beta)) == pytest.approx(expected, rel=1e-12)


def test_prior_spreads_the_inducing_points():
    Y = curve_data(150, seed=4)

    def spread(weight: float) -> float:
        m = LatentDiscretizer(n_inducing=8, prior_weight=weight, max_iter=400, random_state=0).fit(Y)
        U = m.inducing_inputs_
        dist = np.linalg.norm(U[:, None] - U[None], axis=-1)
        np.fill_diagonal(dist, np.inf)
        # Nearest-neighbour distance between inducing points relative to the spread of the latent cloud
        # (whose scale the unit Gaussian prior on X pins down).
        return dist.min(axis=1).mean() / m.latent_.std()

    assert spread(3e-2) > 1.2 * spread(0.0)


# ------------------------------------------------------------------------ latent mixture
def test_fixed_mean_em_is_monotone_and_a_fixed_point():
    rng = np.random.default_rng(5)
    means = rng.uniform(-2, 2, size=(5, 2))
    X = np.concatenate([m + s * rng.normal(size=(60, 2)) for m, s in zip(means, [0.1, 0.2, 0.3, 0.4, 0.5])])
    means_in = means.copy()
    weights, variances, history = fixed_mean_em(X, means, max_iter=500, tol=1e-13)
    np.testing.assert_array_equal(means, means_in)
    assert np.all(np.diff(history) >= -1e-9)
    # One more EM step computed with scipy densities leaves the parameters unchanged.
    dens = np.column_stack([w * multivariate_normal(m, v * np.eye(2)).pdf(X) for w, m, v in zip(weights, means, variances)])
    resp = dens / dens.sum(1, keepdims=True)
    d2 = ((X[:, None] - means[None]) ** 2).sum(-1)
    np.testing.assert_allclose(resp.mean(0), weights, atol=1e-6)
    np.testing.assert_allclose((resp * d2).sum(0) / (2 * resp.sum(0)), variances, rtol=1e-5)
    assert history[-1] == pytest.approx(np.log(dens.sum(1)).sum(), rel=1e-10)


def test_model_em_keeps_means_at_inducing_points(fitted):
    model, _ = fitted
    assert np.all(np.diff(model.em_log_likelihood_) >= -1e-9)
    Z = model.latent_[::7]
    expected = np.column_stack(
        [
            np.log(w) + multivariate_normal(u, v * np.eye(2)).logpdf(Z)
            for w, u, v in zip(model.weights_, model.inducing_inputs_, model.latent_variances_)
        ]
    )
    np.testing.assert_allclose(model.latent_memberships(Z), softmax(expected, axis=1), atol=1e-10)
    assert model.em_log_likelihood_[-1] == pytest.approx(logsumexp(
        np.column_stack([np.log(w) + multivariate_normal(u, v * np.eye(2)).logpdf(model.latent_)
                         for w, u, v in zip(model.weights_, model.inducing_inputs_, model.latent_variances_)]),
        axis=1).sum(), rel=1e-8)


# --------------------------------------------------------------------- mapping and states
def test_one_hot_inverse_is_the_gp_mean_at_the_inducing_point(fitted):
    model, Y = fitted
    expected = _dense_gp_mean(model, Y, model.inducing_inputs_)
    # the two sides solve differently conditioned systems (inducing-point vs dense kernel matrices): they agree
    # to ~1e-8 on values of order 1, depending on the BLAS build and its threads, so 1e-6 is the tolerance
    tol = 1e-6
    np.testing.assert_allclose(model.inverse_transform(np.eye(model.n_states_)), expected, atol=tol)
    np.testing.assert_allclose(model.means_, expected, atol=tol)
    P = model.transform(Y[:10])
    np.testing.assert_allclose(
        model.inverse_transform(P), _dense_gp_mean(model, Y, P @ model.inducing_inputs_), atol=tol
    )
    np.testing.assert_allclose(model.inverse_transform(P, "most_likely"), expected[P.argmax(1)], atol=tol)


def test_memberships_and_log_density(fitted):
    model, Y = fitted
    P = model.transform(Y)
    assert P.shape == (len(Y), model.n_states_)
    assert np.all(np.isfinite(P)) and np.all(P >= 0)
    np.testing.assert_allclose(P.sum(1), 1.0, atol=1e-12)
    far = model.transform(Y[:3] + 100.0)
    assert np.all(np.isfinite(far))
    np.testing.assert_allclose(far.sum(1), 1.0, atol=1e-12)
    with np.errstate(divide="ignore"):
        np.testing.assert_allclose(
            P, softmax(np.log(model.weights_) + model.log_density(Y), axis=1), atol=1e-10
        )


def test_projection_improves_the_predictive_likelihood(fitted):
    model, Y = fitted
    Ynew = curve_data(40, seed=9)
    Z = model.observed_to_latent(Ynew)
    start = model.latent_[np.argmin(((Ynew[:, None] - Y[None]) ** 2).sum(-1), axis=1)]

    def nll(Zs):
        # Dense predictive of the collapsed sparse GP, evaluated row by row.
        Xu, v, ls, s2 = model.inducing_inputs_, model.kernel_variance_, model.lengthscales_, model.noise_variance_
        Kuu = _rbf_np(Xu, Xu, v, ls) + _JITTER * v * np.eye(len(Xu))
        Kuf = _rbf_np(Xu, model.latent_, v, ls)
        Sigma = np.linalg.inv(Kuu + Kuf @ Kuf.T / s2)
        Ksu = _rbf_np(Zs, Xu, v, ls)
        var = v - np.einsum("ij,jk,ik->i", Ksu, np.linalg.inv(Kuu) - Sigma, Ksu) + s2
        mean = _dense_gp_mean(model, Y, Zs)
        return -np.array(
            [multivariate_normal(mean[i], var[i] * np.eye(Y.shape[1])).logpdf(Ynew[i]) for i in range(len(Zs))]
        ) + 0.5 * (Zs**2).sum(1)

    assert nll(Z).sum() < nll(start).sum()
    assert np.mean(nll(Z) <= nll(start) + 1e-6) > 0.9


def test_reconstruction_error_falls_with_more_states():
    Y = curve_data(150, seed=6)  # shapes shared with the other tests: jit compiles once

    def err(m: int) -> float:
        model = LatentDiscretizer(n_inducing=m, max_iter=200, random_state=0).fit(Y)
        return np.linalg.norm(model.inverse_transform(model.transform(Y)) - Y, axis=1).mean()

    assert err(8) < err(3)


# --------------------------------------------------------------------------- bad input
def test_bad_input_raises_typed_errors(fitted):
    model, Y = fitted
    with pytest.raises(NotFittedError):
        LatentDiscretizer().transform(Y)
    with pytest.raises(NotFittedError):
        LatentDiscretizer().latent_to_observed(np.zeros((1, 2)))
    with pytest.raises(NotFittedError):
        LatentDiscretizer().inverse_transform(np.ones((1, 20)) / 20)
    bad = Y.copy()
    bad[5, 2] = np.nan
    with pytest.raises(NonFiniteError):
        LatentDiscretizer().fit(bad)
    with pytest.raises(DimensionError):
        LatentDiscretizer().fit(Y[None])
    with pytest.raises(DimensionError, match="columns"):
        model.transform(Y[:, :-1])
    with pytest.raises(DimensionError):
        model.latent_to_observed(np.zeros((2, 3)))
    with pytest.raises(DimensionError):
        model.objective(model.params_[:-1])
    with pytest.raises(InvalidInputError):
        LatentDiscretizer(n_inducing=500).fit(Y)
    with pytest.raises(InvalidInputError):
        LatentDiscretizer(n_latent=7).fit(Y)
    with pytest.raises(InvalidInputError):
        LatentDiscretizer(prior_weight=-1.0).fit(Y)
    with pytest.raises(InvalidInputError, match="sum to 1"):
        model.inverse_transform(np.ones((1, model.n_states_)))


def test_seeded_fits_are_identical():
    Y = curve_data(150, seed=7)
    a = LatentDiscretizer(n_inducing=8, max_iter=100, random_state=3).fit(Y)
    b = LatentDiscretizer(n_inducing=8, max_iter=100, random_state=3).fit(Y)
    np.testing.assert_array_equal(a.params_, b.params_)
    np.testing.assert_array_equal(a.transform(Y), b.transform(Y))


def test_state_round_trip(fitted, tmp_path):
    model, Y = fitted
    state = model.get_state()  # plain files, the way a network saves discretisers: JSON + .npz
    (tmp_path / "state.json").write_text(json.dumps({k: state[k] for k in ("class", "params", "attributes")}))
    np.savez(tmp_path / "arrays.npz", **state["arrays"])
    meta = json.loads((tmp_path / "state.json").read_text())
    with np.load(tmp_path / "arrays.npz", allow_pickle=False) as npz:
        meta["arrays"] = {k: npz[k] for k in npz.files}
    again = SoftDiscretizer.from_state(meta)
    assert isinstance(again, LatentDiscretizer)
    np.testing.assert_array_equal(again.transform(Y[:15]), model.transform(Y[:15]))
    P = model.transform(Y[:15])
    np.testing.assert_allclose(again.inverse_transform(P), model.inverse_transform(P), rtol=0, atol=1e-12)
    assert again.objective(model.params_) == model.objective(model.params_)


def test_package_import_does_not_import_jax():
    code = "import sys, taskgrasp_skill.discretize; print('jax' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
