"""A task's KLR classifier over named grasp features, as `taskgrasp train` saves it and the `klr` policy loads it.

The file is an `.npz` of plain arrays (no pickle): the feature names, the input standardisation, the kernel
centres and weights, the intercept and the kernel's parameters, so a saved classifier loads under any
library version and scores exactly as the fitted one.
"""

from __future__ import annotations

import io
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from sklearn.preprocessing import StandardScaler

from taskgrasp_skill.baselines.klr import KLRCV, KernelLogisticRegression
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError
from taskgrasp_skill.envs.objects import OBJECT_CLASSES
from taskgrasp_skill.io import atomic_write_bytes


def klr_matrix(features: Mapping[str, np.ndarray], names: Sequence[str], rows: np.ndarray | None = None) -> np.ndarray:
    """KLR's continuous inputs: the named features side by side, obcl one-hot, vectors flattened."""
    cols = []
    for name in names:
        col = features[name] if rows is None else features[name][rows]
        if name == "obcl":
            cols.append((np.asarray(col)[:, None] == np.asarray(OBJECT_CLASSES)[None, :]).astype(float))
        else:
            col = np.asarray(col, dtype=float)
            cols.append(col.reshape(len(col), -1))
    if not cols:
        raise InvalidInputError("KLR needs at least one feature")
    return np.column_stack(cols)


class TaskKLR:
    """p(T = 1 | features) of one task by kernel logistic regression over the named features."""

    def __init__(self, names: Sequence[str], model: KernelLogisticRegression):
        self.names, self.model = tuple(names), model

    def affords(self, features: Mapping[str, object]) -> float:
        """p(T = 1) of one grasp's features (a mapping of each name to its value)."""
        missing = [n for n in self.names if n not in features]
        if missing:
            raise InvalidInputError(f"the grasp lacks the KLR's features {missing}")
        one = {n: np.asarray([features[n]]) for n in self.names}
        return float(self.model.predict_proba(klr_matrix(one, self.names))[0, list(self.model.classes_).index(1)])

    def save(self, path: str | Path) -> None:
        """Write the classifier as an .npz of plain arrays (atomically)."""
        m = self.model
        buf = io.BytesIO()
        np.savez(buf, names=np.asarray(self.names), classes=np.asarray(m.classes_), mean=m.scaler_.mean_,
                 scale=m.scaler_.scale_, centers=m.centers_, dual_coef=m.dual_coef_,
                 intercept=np.asarray([m.intercept_]), kernel=np.asarray([m.kernel]),
                 bandwidth=np.asarray([m.bandwidth]), eta=np.asarray([m.eta]))
        atomic_write_bytes(path, buf.getvalue())

    @classmethod
    def load(cls, path: str | Path) -> "TaskKLR":
        """A classifier written by `save` (CorruptFileError if the file is missing or malformed)."""
        try:
            with np.load(path, allow_pickle=False) as z:
                m = KernelLogisticRegression(eta=float(z["eta"][0]), bandwidth=float(z["bandwidth"][0]),
                                             kernel=str(z["kernel"][0]))
                scaler = StandardScaler()
                scaler.mean_, scaler.scale_ = z["mean"], z["scale"]
                scaler.var_, scaler.n_features_in_ = z["scale"] ** 2, len(z["mean"])
                m.scaler_, m.classes_, m.n_features_in_ = scaler, z["classes"], len(z["mean"])
                m.centers_, m.dual_coef_, m.intercept_ = z["centers"], z["dual_coef"], float(z["intercept"][0])
                names = [str(n) for n in z["names"]]
        except (OSError, KeyError, ValueError, IndexError) as exc:
            raise CorruptFileError(f"cannot read the KLR classifier {path}: {exc}") from exc
        return cls(names, m)


def fitted_model(est: KLRCV | KernelLogisticRegression) -> KernelLogisticRegression:
    """The fitted KLR of an estimator (a KLRCV's refitted best one)."""
    return est.best_estimator_ if isinstance(est, KLRCV) else est
