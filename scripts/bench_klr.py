"""Benchmark the baselines: exact vs Nystroem KLR, one full KLRCV grid, GP ML-II vs scikit-learn.

Run: python scripts/bench_klr.py [--quick] [--threads 1] [--n-jobs 2]
Every ratio is against a baseline measured in the same run, with BLAS threads capped by threadpoolctl.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from joblib import Parallel, delayed
from sklearn.datasets import make_classification
from sklearn.gaussian_process import GaussianProcessRegressor
from sklearn.gaussian_process.kernels import RBF, WhiteKernel
from sklearn.gaussian_process.kernels import ConstantKernel as Const
from sklearn.metrics import roc_auc_score
from sklearn.model_selection import StratifiedKFold
from sklearn.preprocessing import StandardScaler
from threadpoolctl import threadpool_info, threadpool_limits

from taskgrasp_skill.baselines import KLRCV, GPRegression, KernelLogisticRegression
from taskgrasp_skill.baselines.klr import _fold_grid


def task_data(n: int, n_test: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """(X, y, Xt, yt): ~15-D task labels, 3 clusters a class in 8 informative dims, 3 redundant, 5% flips."""
    X, y = make_classification(
        n + n_test, 15, n_informative=8, n_redundant=3, n_clusters_per_class=3, flip_y=0.05, class_sep=1.0,
        random_state=seed,
    )
    return X[:n], y[:n], X[n:], y[n:]


def fcon_data(n: int, n_test: int, seed: int = 0) -> tuple[np.ndarray, ...]:
    """(X, Y, Xt, Yt): 10-D inputs (like size, npos, radius, dir) -> 20-D smooth outputs (like fcon) + noise."""
    rng = np.random.default_rng(seed)
    X = rng.uniform(-1, 1, size=(n + n_test, 10))
    W, A = rng.normal(size=(10, 20)), rng.normal(size=(10, 20))
    Y = np.tanh(1.5 * X[:, :4] @ W[:4]) + 0.3 * np.sin(3 * X @ A / np.sqrt(10))
    Y = Y + 0.05 * rng.normal(size=Y.shape)
    return X[:n], Y[:n], X[n:], Y[n:]


def timed(fn):
    """(result, seconds) of fn()."""
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def bench_klr(sizes: tuple[int, ...], n_test: int, eta: float, bw: float) -> None:
    """Exact vs Nystroem (m=300) KLR: fit time and held-out AUC at fixed hyperparameters."""
    print(f"\n== KLR fit, eta={eta}, bandwidth={bw} (15-D, test N={n_test})")
    print(f"{'N':>6} {'exact s':>8} {'AUC':>7} {'nystroem s':>11} {'AUC':>7} {'speed-up':>9} {'dAUC':>8}")
    for n in sizes:
        X, y, Xt, yt = task_data(n, n_test)
        exact, te = timed(lambda: KernelLogisticRegression(eta=eta, bandwidth=bw).fit(X, y))
        ny, tn = timed(
            lambda: KernelLogisticRegression(eta=eta, bandwidth=bw, method="nystroem", n_components=300,
                                             random_state=0).fit(X, y)
        )
        a_e = roc_auc_score(yt, exact.decision_function(Xt))
        a_n = roc_auc_score(yt, ny.decision_function(Xt))
        print(f"{n:>6} {te:>8.2f} {a_e:>7.4f} {tn:>11.3f} {a_n:>7.4f} {te / tn:>8.1f}x {a_n - a_e:>+8.4f}")


def bench_grid(n: int, n_jobs: int, n_test: int, exact_fold: bool) -> None:
    """One paper-style grid (5 etas x 5 bandwidths x 10 folds) + refit; exact grid time from one measured fold."""
    X, y, Xt, yt = task_data(n, n_test)
    print(f"\n== KLRCV 5 etas x 5 bandwidths x 10 folds + refit, N={n}")
    serial, t1 = timed(lambda: KLRCV(random_state=0, n_jobs=1).fit(X, y))
    print(f"nystroem m=300, n_jobs=1: {t1:7.2f} s  best {serial.best_params_}  CV AUC {serial.best_score_:.4f}"
          f"  test AUC {roc_auc_score(yt, serial.decision_function(Xt)):.4f}")
    if n_jobs != 1:
        # loky starts its worker processes once per session (~3 s of imports); time the steady state.
        _, t0 = timed(lambda: Parallel(n_jobs=n_jobs)(delayed(abs)(i) for i in range(n_jobs)))
        print(f"(joblib worker start-up, paid once per session: {t0:.1f} s)")
        par, tp = timed(lambda: KLRCV(random_state=0, n_jobs=n_jobs).fit(X, y))
        same = np.allclose(par.cv_results_["mean_test_score"], serial.cv_results_["mean_test_score"])
        print(f"nystroem m=300, n_jobs={n_jobs}: {tp:7.2f} s  ({t1 / tp:.2f}x vs n_jobs=1, same scores: {same})")
    best = serial.best_params_
    exact, tr = timed(lambda: KernelLogisticRegression(**best).fit(X, y))
    print(f"exact refit at the chosen point: {tr:.2f} s, test AUC {roc_auc_score(yt, exact.decision_function(Xt)):.4f}")
    if exact_fold:
        etas = np.array(serial.etas, dtype=float)
        bws = serial.cv_results_["param_bandwidth"][:: etas.size]
        tr_idx, te_idx = next(StratifiedKFold(10, shuffle=True, random_state=0).split(X, y))
        _, tf = timed(lambda: _fold_grid(KernelLogisticRegression(), X, y, tr_idx, te_idx, etas, bws, "roc_auc", None))
        est = 10 * tf + tr
        print(f"exact (warm-started dense Newton), one fold of 25 fits: {tf:.1f} s -> full grid ~{est:.0f} s "
              f"(extrapolated x10): nystroem grid is {est / t1:.1f}x faster")
    print(f"paper protocol, 30 trials x one grid: ~{30 * t1 / 60:.1f} min serial")


def bench_gp(n: int, n_test: int, sklearn_too: bool) -> None:
    """Our ML-II (analytic gradient, one Cholesky for all outputs) vs sklearn GaussianProcessRegressor."""
    X, Y, Xt, Yt = fcon_data(n, n_test)
    print(f"\n== GP regression ML-II, {n} x 10-D -> 20-D, ARD RBF + noise")
    ours, t_o = timed(lambda: GPRegression().fit(X, Y))
    rmse = lambda P: float(np.sqrt(np.mean((P - Yt) ** 2)))  # noqa: E731
    print(f"taskgrasp GPRegression: {t_o:7.2f} s  log ML {ours.log_marginal_likelihood_value_:.2f}"
          f"  test RMSE {rmse(ours.predict(Xt)):.4f}")
    sub, t_s = timed(lambda: GPRegression(max_points=n // 3, random_state=0).fit(X, Y))
    print(f"  with max_points={n // 3}: {t_s:7.2f} s  test RMSE {rmse(sub.predict(Xt)):.4f}  ({t_o / t_s:.1f}x faster)")
    if not sklearn_too:
        return
    sx = StandardScaler().fit(X)
    kernel = Const(1.0, (1e-3, 1e3)) * RBF(np.ones(10), (1e-2, 1e3)) + WhiteKernel(0.1, (1e-6, 10.0))
    ref, t_r = timed(lambda: GaussianProcessRegressor(kernel, alpha=0.0, normalize_y=True).fit(sx.transform(X), Y))
    print(f"sklearn GaussianProcessRegressor: {t_r:7.2f} s  log ML {ref.log_marginal_likelihood_value_:.2f}"
          f"  test RMSE {rmse(ref.predict(sx.transform(Xt))):.4f}")
    print(f"speed-up {t_r / t_o:.1f}x; log ML ours - sklearn = "
          f"{ours.log_marginal_likelihood_value_ - ref.log_marginal_likelihood_value_:+.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="small sizes, no sklearn GP (a smoke run)")
    ap.add_argument("--threads", type=int, default=1, help="BLAS threads (threadpoolctl)")
    ap.add_argument("--n-jobs", type=int, default=2, help="joblib processes for the CV folds")
    ap.add_argument("--no-exact-fold", action="store_true", help="skip timing one fold of the exact grid")
    args = ap.parse_args()
    with threadpool_limits(limits=args.threads):
        libs = ", ".join(f"{i['internal_api']}={i['num_threads']}" for i in threadpool_info())
        print(f"BLAS/OpenMP threads: {libs}; joblib n_jobs={args.n_jobs} (1 BLAS thread each)")
        if args.quick:
            bench_klr((400, 800), 500, eta=1e-2, bw=4.0)
            bench_grid(400, args.n_jobs, 500, exact_fold=not args.no_exact_fold)
            bench_gp(300, 200, sklearn_too=False)
            return
        bench_klr((1600, 3600), 2000, eta=1e-2, bw=4.0)
        bench_grid(1600, args.n_jobs, 2000, exact_fold=not args.no_exact_fold)
        bench_grid(3600, 1, 2000, exact_fold=False)
        bench_gp(1594, 398, sklearn_too=True)


if __name__ == "__main__":
    main()
