"""Input checks shared by every estimator and public function (validate once, at the boundary)."""

from __future__ import annotations

import numpy as np

from taskgrasp_skill.exceptions import DimensionError, InvalidInputError, NonFiniteError


def as_2d_finite(x: object, name: str = "X", n_features: int | None = None) -> np.ndarray:
    """Return `x` as a float64 (N, D) array, or raise a typed error naming `name`."""
    try:
        arr = np.asarray(x, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be numeric: {exc}") from exc
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise DimensionError(f"{name} must be 2-D (n_samples, n_features); got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise DimensionError(f"{name} has no rows")
    if n_features is not None and arr.shape[1] != n_features:
        raise DimensionError(f"{name} has {arr.shape[1]} columns; expected {n_features}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise NonFiniteError(f"{name} holds a non-finite value at row {bad[0]}, column {bad[1]}")
    return arr


def check_probabilities(p: np.ndarray, name: str = "probabilities") -> np.ndarray:
    """Raise unless every row of `p` is a finite, non-negative distribution summing to one."""
    p = np.asarray(p, dtype=np.float64)
    if not np.all(np.isfinite(p)):
        raise NonFiniteError(f"{name} holds NaN or infinite values")
    if np.any(p < 0):
        raise InvalidInputError(f"{name} holds negative values")
    sums = p.sum(axis=-1)
    if not np.allclose(sums, 1.0, atol=1e-6):
        raise InvalidInputError(f"{name} rows must sum to 1; got sums in [{sums.min():.6g}, {sums.max():.6g}]")
    return p


def check_share(value: object, name: str) -> float:
    """`value` as a float share in [0, 1], or an InvalidInputError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not 0.0 <= float(value) <= 1.0:
        raise InvalidInputError(f"{name} must be a share in [0, 1]; got {value!r}")
    return float(value)


def check_positive(value: object, name: str) -> float:
    """`value` as a finite positive float, or an InvalidInputError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)) \
            or not np.isfinite(value) or float(value) <= 0.0:
        raise InvalidInputError(f"{name} must be a positive number; got {value!r}")
    return float(value)
