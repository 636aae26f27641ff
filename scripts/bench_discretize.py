"""Benchmark the soft discretisers on synthetic hand-configuration-like data (1,594 x 20-D, as the paper's fcon).

Prints wall times against the paper's MATLAB figures (SOM 12.31 s, GP-LVM 97.43 s), our batch SOM against
MiniSom in the same run, and held-out weighted (eq. 9) reconstruction errors. BLAS threads are capped to 1.

    python scripts/bench_discretize.py [--repeats 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("XLA_FLAGS", "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1")

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

from taskgrasp_skill.discretize import BinsDiscretizer, LatentDiscretizer, SOMDiscretizer  # noqa: E402
from taskgrasp_skill.discretize.som import (  # noqa: E402
    _covariance_floor,
    _GaussianMixtureStates,
    best_matching_units,
    cluster_prototypes,
    gmm_from_labels,
    som_grid_shape,
)

PAPER_SOM_S = 12.31
PAPER_GPLVM_S = 97.43


def hand_like_data(n: int, d: int = 20, seed: int = 0) -> np.ndarray:
    """Joint angles (rad) of a few grasp types on a 2-D manifold: clusters in latent space, smooth map, noise."""
    rng = np.random.default_rng(seed)
    centres = rng.uniform(-2, 2, size=(6, 2))
    z = centres[rng.integers(6, size=n)] + 0.25 * rng.normal(size=(n, 2))
    W = rng.normal(size=(2, d))
    phase = rng.uniform(0, 2 * np.pi, d)
    return 0.8 + 0.6 * np.sin(z @ W + phase) + 0.03 * rng.normal(size=(n, d))


class MiniSomDiscretizer(_GaussianMixtureStates):
    """The same SOM -> K-means -> Davies-Bouldin -> GMM path with MiniSom's map (for the comparison only)."""

    def __init__(self, batch: bool = False, iterations: int | None = None, random_state: int = 0):
        self.batch = batch
        self.iterations = iterations
        self.random_state = random_state

    def fit(self, X, y=None):
        from minisom import MiniSom

        rows, cols = som_grid_shape(X, int(round(5 * np.sqrt(len(X)))))
        som = MiniSom(rows, cols, X.shape[1], sigma=max(rows, cols) / 4, learning_rate=0.5, random_seed=self.random_state)
        som.pca_weights_init(X)
        iters = self.iterations or (30 * len(X) if self.batch else 10 * len(X))
        (som.train_batch if self.batch else som.train_random)(X, iters)
        W = som.get_weights().reshape(-1, X.shape[1])
        bmu = best_matching_units(X, W)
        hit = np.bincount(bmu, minlength=len(W)) > 0
        labels, _ = cluster_prototypes(W[hit], (2, 15), self.random_state)
        unit = np.zeros(len(W), dtype=np.intp)
        unit[hit] = labels
        unit[~hit] = labels[best_matching_units(W[~hit], W[hit])] if (~hit).any() else 0
        gmm = gmm_from_labels(X, unit[bmu], _covariance_floor(X, 1e-4), 100, self.random_state)
        self._set_mixture(gmm, X.shape[1])
        return self


def timed(fn, repeats: int) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def recon_error(model, Y: np.ndarray) -> float:
    """Mean Euclidean distance of the eq. 9 weighted reconstruction from the truth (the paper's Fig. 12 metric)."""
    return float(np.linalg.norm(model.inverse_transform(model.transform(Y)) - Y, axis=1).mean())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    Y = hand_like_data(1594 + 398, seed=args.seed)
    train, test = Y[:1594], Y[1594:]
    with threadpool_limits(1):
        t_som, som = timed(lambda: SOMDiscretizer(random_state=args.seed).fit(train), args.repeats)
        t_mini, mini = timed(lambda: MiniSomDiscretizer(random_state=args.seed).fit(train), args.repeats)
        t_minib, minib = timed(lambda: MiniSomDiscretizer(batch=True, random_state=args.seed).fit(train), args.repeats)
        t_bins = [timed(lambda j=j: BinsDiscretizer(random_state=args.seed).fit(train[:, j]), args.repeats)[0] for j in range(5)]
        # The first GP-LVM fit includes jax compilation: report it separately from a warm fit.
        t_gp_cold, _ = timed(lambda: LatentDiscretizer(random_state=args.seed).fit(train), 1)
        t_gp, gp = timed(lambda: LatentDiscretizer(random_state=args.seed).fit(train), max(1, args.repeats - 1))
        t_gp_tr, _ = timed(lambda: gp.transform(test), args.repeats)
        som20 = SOMDiscretizer(k_range=(20, 20), random_state=args.seed).fit(train)
        gp30 = LatentDiscretizer(n_inducing=30, random_state=args.seed).fit(train)

    print("threads: BLAS 1 (threadpoolctl), XLA 1; data: 1,594 x 20-D train, 398 held out; best of", args.repeats)
    print(f"{'method':34s} {'time (s)':>9s} {'paper (s)':>9s} {'speed-up':>9s}")
    print(f"{'SOMDiscretizer (numpy batch SOM)':34s} {t_som:9.3f} {PAPER_SOM_S:9.2f} {PAPER_SOM_S / t_som:8.1f}x  K={som.n_states_}")
    print(f"{'MiniSom online SOM, same path':34s} {t_mini:9.3f} {PAPER_SOM_S:9.2f} {PAPER_SOM_S / t_mini:8.1f}x  K={mini.n_states_}")
    print(f"{'MiniSom batch SOM, same path':34s} {t_minib:9.3f} {PAPER_SOM_S:9.2f} {PAPER_SOM_S / t_minib:8.1f}x  K={minib.n_states_}")
    print(f"  ours vs MiniSom: {t_mini / t_som:.2f}x faster than online, {t_minib / t_som:.2f}x than batch")
    print(f"{'BinsDiscretizer, per 1-D feature':34s} {np.mean(t_bins):9.3f}  (K=1..10, mean of 5 features)")
    print(f"{'LatentDiscretizer M=20 (warm)':34s} {t_gp:9.3f} {PAPER_GPLVM_S:9.2f} {PAPER_GPLVM_S / t_gp:8.1f}x  ({gp.n_iter_} L-BFGS-B iterations)")
    print(f"{'LatentDiscretizer M=20 (cold, +jit)':34s} {t_gp_cold:9.3f} {PAPER_GPLVM_S:9.2f} {PAPER_GPLVM_S / t_gp_cold:8.1f}x")
    print(f"{'LatentDiscretizer.transform (398)':34s} {t_gp_tr:9.3f}")
    print()
    print("held-out reconstruction, mean ||y_hat - y|| (eq. 9 weighted sum of the states' centres):")
    mean_err = float(np.linalg.norm(test - train.mean(0), axis=1).mean())
    for name, model in [
        (f"SOM-GMM, Davies-Bouldin K={som.n_states_}", som),
        ("SOM-GMM, K=20", som20),
        ("GP-LVM, M=20", gp),
        ("GP-LVM, M=30", gp30),
    ]:
        print(f"  {name:34s} {recon_error(model, test):.3f}")
    cont = float(np.linalg.norm(gp.latent_to_observed(gp.observed_to_latent(test)) - test, axis=1).mean())
    print(f"  {'GP-LVM M=20, continuous f(x(y))':34s} {cont:.3f}")
    print(f"  {'mean predictor':34s} {mean_err:.3f}")


if __name__ == "__main__":
    main()
