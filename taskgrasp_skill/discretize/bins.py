"""Soft discretisation of a 1-D feature (Algorithm VI.1): equal-width bins start a GMM, K chosen by BIC."""

from __future__ import annotations

import numbers

import numpy as np

from taskgrasp_skill.discretize.som import (
    _check_k_range,
    _covariance_floor,
    _GaussianMixtureStates,
    gmm_from_labels,
)
from taskgrasp_skill.exceptions import DimensionError, InvalidInputError
from taskgrasp_skill.validation import as_2d_finite

__all__ = ["BinsDiscretizer", "equal_width_labels"]


def equal_width_labels(x: np.ndarray, n_bins: int) -> np.ndarray:
    """Bin index in 0..n_bins-1 of every value of x (N,) over n_bins equal-width bins on [min, max]."""
    edges = np.linspace(x.min(), x.max(), n_bins + 1)
    return np.clip(np.searchsorted(edges, x, side="right") - 1, 0, n_bins - 1)


class BinsDiscretizer(_GaussianMixtureStates):
    """Soft discretiser for a 1-D continuous feature: for each K, equal-width bins initialise a GMM; min BIC wins.

    Parameters
    ----------
    k_range : (k_min, k_max) numbers of bins tried; (K, K) fixes K (empty bins are still dropped).
    reg_covar : variance floor relative to the feature's variance (keeps one-point bins finite).
    max_iter : EM iterations of each mixture.
    random_state : seed of EM.
    """

    def __init__(
        self,
        k_range: tuple[int, int] = (1, 10),
        reg_covar: float = 1e-3,
        max_iter: int = 100,
        random_state: int | np.random.RandomState | None = None,
    ):
        self.k_range = k_range
        self.reg_covar = reg_covar
        self.max_iter = max_iter
        self.random_state = random_state

    def fit(self, X: np.ndarray, y: None = None) -> "BinsDiscretizer":
        """Learn the states of a single feature from X of shape (N,) or (N, 1)."""
        X = as_2d_finite(X, "X")
        if X.shape[1] != 1:
            raise DimensionError(f"BinsDiscretizer takes one feature; X has {X.shape[1]} columns")
        lo, hi = _check_k_range(self.k_range, lowest=1)
        if not (isinstance(self.reg_covar, numbers.Real) and self.reg_covar > 0):
            raise InvalidInputError(f"reg_covar must be a positive number; got {self.reg_covar!r}")
        x = X[:, 0]
        floor = _covariance_floor(X, self.reg_covar)
        best, self.bic_scores_ = None, {}
        for k in range(lo, min(hi, len(x)) + 1):
            labels = equal_width_labels(x, k)  # empty bins are dropped inside gmm_from_labels
            gmm = gmm_from_labels(X, labels, floor, self.max_iter, self.random_state)
            self.bic_scores_[k] = float(gmm.bic(X))
            if best is None or self.bic_scores_[k] < best[0]:
                best = (self.bic_scores_[k], gmm)
        self._set_mixture(best[1], 1)
        return self
