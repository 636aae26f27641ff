"""Soft discretisation of a 1-D feature that sees a label: interval states cut where the label changes.

The paper's discretisers are blind to the task: their states follow the feature's own density, so a
rule's threshold can fall inside a state (the contact centre's height at the tutor's one sixth, for
dish washing and pouring). Here the cut points are a decision tree's on (x, y) (scikit-learn,
information gain), with the number of states chosen by BIC of y given the state. Each state is an
interval [a, b] blurred at its edges: p(x | k) is the uniform density on [a, b] convolved with
N(0, s^2), so a continuous observation still enters the network as soft evidence, and the likelihoods
of two neighbouring states cross at their shared cut. No library offers such states (a tree gives hard
bins, a mixture fitted to the bins moves its boundaries off the cuts), hence the short density below.
"""

from __future__ import annotations

import numbers

import numpy as np
from scipy.special import log_ndtr, logsumexp
from sklearn.tree import DecisionTreeClassifier

from taskgrasp_skill.discretize.base import SoftDiscretizer
from taskgrasp_skill.discretize.som import _check_k_range
from taskgrasp_skill.exceptions import DimensionError, InvalidInputError
from taskgrasp_skill.validation import as_2d_finite

__all__ = ["LabelBinsDiscretizer", "label_cuts"]


def label_cuts(x: np.ndarray, y: np.ndarray, n_states: int, min_leaf: int) -> np.ndarray:
    """Sorted cut points of a decision tree with at most `n_states` leaves fitted to predict y from x."""
    tree = DecisionTreeClassifier(criterion="entropy", max_leaf_nodes=max(n_states, 2), min_samples_leaf=min_leaf,
                                  random_state=0).fit(x[:, None], y)
    t = tree.tree_
    return np.sort(t.threshold[t.children_left >= 0])  # internal nodes only (leaves have no threshold)


def _label_bic(states: np.ndarray, y: np.ndarray, n_classes: int) -> float:
    """BIC of y under a categorical distribution per state (lower is better)."""
    ll = 0.0
    for k in np.unique(states):
        counts = np.bincount(y[states == k], minlength=n_classes)
        nz = counts[counts > 0]
        ll += float((nz * np.log(nz / counts.sum())).sum())
    return -2.0 * ll + len(np.unique(states)) * (n_classes - 1) * np.log(len(y))


def _log_interval_mass(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """log(Phi(u) - Phi(v)) for u > v, without cancellation in either tail."""
    upper = (u + v) > 0  # both far right: use the mirrored tails Phi(-v) - Phi(-u)
    hi = np.where(upper, log_ndtr(-v), log_ndtr(u))
    lo = np.where(upper, log_ndtr(-u), log_ndtr(v))
    with np.errstate(divide="ignore"):
        return hi + np.log1p(-np.exp(np.minimum(lo - hi, 0.0)))


class LabelBinsDiscretizer(SoftDiscretizer):
    """Soft discretiser for a 1-D feature and a discrete label: a tree's cuts, K by BIC, blurred intervals.

    Parameters
    ----------
    k_range : (k_min, k_max) numbers of states tried; (K, K) fixes K (the tree may find fewer cuts).
    min_leaf_fraction : smallest state, as a fraction of the training rows (keeps CPT cells populated).
    edge_width : the blur s of every state's edges, as a fraction of the feature's standard deviation.
    """

    def __init__(self, k_range: tuple[int, int] = (2, 10), min_leaf_fraction: float = 0.02,
                 edge_width: float = 0.05):
        self.k_range = k_range
        self.min_leaf_fraction = min_leaf_fraction
        self.edge_width = edge_width

    def __sklearn_tags__(self):
        tags = super().__sklearn_tags__()
        tags.target_tags.required = True  # fit(X, y): the label decides the cuts
        return tags

    def fit(self, X: np.ndarray, y: np.ndarray | None = None) -> "LabelBinsDiscretizer":
        """Learn the states of a single feature X (N,) or (N, 1) from its labels y (N,)."""
        X = as_2d_finite(X, "X")
        if X.shape[1] != 1:
            raise DimensionError(f"LabelBinsDiscretizer takes one feature; X has {X.shape[1]} columns")
        if y is None:
            raise InvalidInputError("LabelBinsDiscretizer needs the labels y: its cuts are where y changes")
        y = np.asarray(y)
        if y.shape != (len(X),):
            raise DimensionError(f"y must have shape ({len(X)},); got {y.shape}")
        lo, hi = _check_k_range(self.k_range, lowest=1)
        for name in ("min_leaf_fraction", "edge_width"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, numbers.Real) or not 0.0 < value < 0.5:
                raise InvalidInputError(f"{name} must be a number in (0, 0.5); got {value!r}")
        _, codes = np.unique(y, return_inverse=True)
        x = X[:, 0]
        min_leaf = max(1, int(np.ceil(self.min_leaf_fraction * len(x))))
        best, self.bic_scores_ = None, {}
        for k in range(lo, hi + 1):
            cuts = label_cuts(x, codes, k, min_leaf) if k > 1 else np.zeros(0)
            states = np.searchsorted(cuts, x, side="right")
            self.bic_scores_[k] = _label_bic(states, codes, int(codes.max()) + 1)
            if best is None or self.bic_scores_[k] < best[0] - 1e-9:
                best = (self.bic_scores_[k], cuts)
        cuts = best[1]
        spread = float(x.std()) if x.std() > 0 else 1.0  # a constant feature: one state of unit blur scale
        self.scale_ = float(self.edge_width * spread)
        # a tree's cuts lie between distinct values, so only a constant feature has a zero-width state
        lo_edge, hi_edge = (x.min(), x.max()) if x.max() > x.min() else (x.min() - self.scale_, x.max() + self.scale_)
        self.edges_ = np.concatenate([[lo_edge], cuts, [hi_edge]])
        states = np.searchsorted(cuts, x, side="right")
        self.n_states_ = len(self.edges_) - 1
        self.n_features_in_ = 1
        self.weights_ = np.bincount(states, minlength=self.n_states_) / len(x)
        self.means_ = np.array([[x[states == k].mean()] for k in range(self.n_states_)])
        return self

    def log_density(self, X: np.ndarray) -> np.ndarray:
        """log p(x | k): the uniform density on state k's interval blurred by N(0, s^2), shape (N, K)."""
        x = self._validate_rows(X)[:, :1]
        a, b = self.edges_[None, :-1], self.edges_[None, 1:]
        return _log_interval_mass((x - a) / self.scale_, (x - b) / self.scale_) - np.log(b - a)

    def transform(self, X: np.ndarray) -> np.ndarray:
        """Memberships p(k | x) = w_k p(x | k) / sum_l w_l p(x | l), shape (N, K)."""
        self._check_fitted()
        with np.errstate(divide="ignore"):
            log_joint = np.log(self.weights_)[None, :] + self.log_density(X)
        return np.exp(log_joint - logsumexp(log_joint, axis=1, keepdims=True))
