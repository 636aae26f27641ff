"""The soft-discretiser interface shared by the SOM, 1-D and GP-LVM discretisers and the networks."""

from __future__ import annotations

import abc
import importlib
from collections.abc import Mapping

import numpy as np
from sklearn.base import BaseEstimator, TransformerMixin

from taskgrasp_skill.exceptions import (
    CorruptFileError,
    DimensionError,
    InvalidInputError,
    NotFittedError,
    UnknownNameError,
)
from taskgrasp_skill.validation import as_2d_finite, check_probabilities


_REGISTRY: dict[str, type] = {}


class SoftDiscretizer(BaseEstimator, TransformerMixin, metaclass=abc.ABCMeta):
    """Maps continuous rows y in R^D to soft memberships p(k | y) over `n_states_` discrete states.

    A fitted discretiser has `n_states_` (K), `n_features_in_` (D), `means_` (K, D): the state
    centres in the original space, used by the reconstructions of the paper's Section V-B.

    Persistence (`get_state` / `from_state`) is plain data: constructor parameters and fitted
    scalars as JSON values, fitted numeric arrays for an .npz file; no pickled code.
    """

    def __init_subclass__(cls, **kwargs: object) -> None:
        super().__init_subclass__(**kwargs)
        # Loading resolves a saved class name through this registry, never by importing
        # arbitrary modules named in a file.
        _REGISTRY[f"{cls.__module__}:{cls.__qualname__}"] = cls

    @abc.abstractmethod
    def fit(self, X: np.ndarray, y: None = None) -> "SoftDiscretizer":
        """Learn the states from data X of shape (N, D)."""

    @abc.abstractmethod
    def transform(self, X: np.ndarray) -> np.ndarray:
        """Soft memberships p(k | x), shape (N, K), each row summing to one."""

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Hard state: the most likely k for every row, shape (N,)."""
        return np.argmax(self.transform(X), axis=1)

    @abc.abstractmethod
    def log_density(self, X: np.ndarray) -> np.ndarray:
        """log p(x | k) for every row and state, shape (N, K): the state-conditional densities."""

    def inverse_transform(self, P: np.ndarray, method: str = "weighted") -> np.ndarray:
        """Continuous values from state distributions P (N, K): eq. 9 weighted sum, or 'most_likely'."""
        P = self._validate_memberships(P)
        if method == "most_likely":
            return self.means_[np.argmax(P, axis=1)]
        if method == "weighted":
            return P @ self.means_  # eq. 9: E(Z) = sum_k p_k u_k
        raise UnknownNameError("reconstruction method", method, ("weighted", "most_likely"))

    def _check_fitted(self) -> None:
        """Raise NotFittedError unless `fit` has run."""
        if not hasattr(self, "n_states_"):
            raise NotFittedError(f"{type(self).__name__} is not fitted yet; call fit(X) first")

    def _validate_rows(self, X: object, name: str = "X") -> np.ndarray:
        """X as a finite (N, n_features_in_) float array of a fitted discretiser, or a typed error."""
        self._check_fitted()
        return as_2d_finite(X, name, self.n_features_in_)

    def _validate_memberships(self, P: object, name: str = "P") -> np.ndarray:
        """P as (N, n_states_) rows of probabilities, or a typed error."""
        self._check_fitted()
        P = np.asarray(P, dtype=np.float64)
        if P.ndim == 1:
            P = P[None, :]
        if P.ndim != 2 or P.shape[1] != self.n_states_:
            raise DimensionError(f"{name} must have shape (n, {self.n_states_}); got {P.shape}")
        return check_probabilities(P, name)

    # ------------------------------------------------------------------------------ persistence
    def get_state(self) -> dict:
        """The fitted discretiser as plain data: {'class', 'params', 'attributes', 'arrays'}.

        `params` are the constructor parameters and `attributes` the fitted non-array values,
        both JSON-encodable (tuples and non-string-keyed dicts are tagged); `arrays` are the
        fitted numeric arrays. The default takes every public attribute ending in '_'; a class
        with other fitted state (objects, private caches) overrides this pair or recomputes
        derived caches in `_restore_state`.
        """
        self._check_fitted()
        cls = type(self)
        private = [k for k in vars(self) if k.startswith("_") and not k.startswith("_sklearn")]
        if private and cls._restore_state is SoftDiscretizer._restore_state:
            # Private fitted state would silently be lost: the class must rebuild it on load.
            raise InvalidInputError(
                f"{cls.__name__} holds private state {private}; override get_state/from_state or _restore_state"
            )
        state: dict = {"class": f"{cls.__module__}:{cls.__qualname__}", "params": {}, "attributes": {}}
        state["arrays"] = {}
        for key, value in self.get_params(deep=False).items():
            state["params"][key] = _to_json(value, f"{cls.__name__} parameter {key!r}")
        for key, value in vars(self).items():
            if not key.endswith("_") or key.startswith("_"):
                continue
            if isinstance(value, np.ndarray):
                if value.dtype.kind not in "biufc":
                    raise InvalidInputError(
                        f"{cls.__name__}.{key} is a {value.dtype} array; only numeric arrays are saved"
                    )
                state["arrays"][key] = value
            else:
                state["attributes"][key] = _to_json(value, f"{cls.__name__}.{key}")
        return state

    @classmethod
    def from_state(cls, state: Mapping) -> "SoftDiscretizer":
        """Rebuild a fitted discretiser from `get_state()` output; CorruptFileError if inconsistent."""
        try:
            target = discretizer_class(state["class"])
            params = {k: _from_json(v) for k, v in dict(state["params"]).items()}
            attributes = {k: _from_json(v) for k, v in dict(state["attributes"]).items()}
            arrays = dict(state["arrays"])
        except (KeyError, TypeError, ValueError) as exc:
            raise CorruptFileError(f"discretiser state is malformed: {exc}") from exc
        if not issubclass(target, cls):
            raise CorruptFileError(f"saved class {state['class']} is not a {cls.__name__}")
        try:
            obj = target(**params)
        except (TypeError, ValueError) as exc:
            raise CorruptFileError(f"cannot rebuild {state['class']} from its parameters: {exc}") from exc
        for key, value in {**attributes, **arrays}.items():
            if not (isinstance(key, str) and key.endswith("_") and not key.startswith("_")):
                raise CorruptFileError(f"discretiser state has an illegal attribute name {key!r}")
            setattr(obj, key, np.asarray(value) if key in arrays else value)
        means = getattr(obj, "means_", None)
        k, d = getattr(obj, "n_states_", None), getattr(obj, "n_features_in_", None)
        if not (isinstance(k, int) and isinstance(d, int) and k >= 1 and d >= 1):
            raise CorruptFileError(f"discretiser state lacks valid n_states_/n_features_in_ ({k!r}, {d!r})")
        if not isinstance(means, np.ndarray) or means.shape != (k, d) or not np.all(np.isfinite(means)):
            raise CorruptFileError(f"discretiser means_ must be finite with shape ({k}, {d})")
        obj._restore_state()
        return obj

    def _restore_state(self) -> None:
        """Hook for subclasses: recompute derived caches after `from_state` (default: nothing)."""


def discretizer_class(path: str) -> type:
    """The SoftDiscretizer subclass saved as 'module:QualName' (taskgrasp_skill modules load on demand)."""
    if path not in _REGISTRY and isinstance(path, str) and path.startswith("taskgrasp_skill."):
        try:
            importlib.import_module(path.split(":", 1)[0])
        except ImportError:
            pass
    if path not in _REGISTRY:
        raise UnknownNameError("discretiser class", path, sorted(_REGISTRY))
    return _REGISTRY[path]


def _to_json(value: object, where: str) -> object:
    """A JSON-encodable copy of `value`; tuples and non-str-keyed dicts are tagged to round-trip."""
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, list):
        return [_to_json(v, where) for v in value]
    if isinstance(value, tuple):
        return {"__tuple__": [_to_json(v, where) for v in value]}
    if isinstance(value, dict):
        if all(isinstance(k, str) for k in value) and "__tuple__" not in value and "__items__" not in value:
            return {k: _to_json(v, where) for k, v in value.items()}
        return {"__items__": [[_to_json(k, where), _to_json(v, where)] for k, v in value.items()]}
    raise InvalidInputError(f"{where} is a {type(value).__name__}, which cannot be saved as plain data")


def _from_json(value: object) -> object:
    """Inverse of `_to_json`."""
    if isinstance(value, list):
        return [_from_json(v) for v in value]
    if isinstance(value, dict):
        if set(value) == {"__tuple__"}:
            return tuple(_from_json(v) for v in value["__tuple__"])
        if set(value) == {"__items__"}:
            return {_from_json(k): _from_json(v) for k, v in value["__items__"]}
        return {k: _from_json(v) for k, v in value.items()}
    return value

