"""Dirichlet counts of a network's CPTs: counted from state codes, and the CPTs they give under a prior.

A CPT estimated with a Dirichlet prior is p(x | u) = (N(x, u) + a) / (N(u) + r a), where N are the (weighted)
counts of the data and a the prior's pseudo-count per cell (BDeu: ess / (r q); smoothing: ess). Keeping N lets
a network learn from new rows later by adding their counts: the same CPTs as estimating from all rows at once.
pyAgrum's BNLearner estimates CPTs from a data file but does not expose its counts or take them back, hence
these few lines. Arrays are in pyAgrum's `toarray()` axis order (the CPT's variable names reversed: the child
is the last axis).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np
import pyagrum as gum

from taskgrasp_skill.exceptions import DimensionError, InvalidInputError, UnknownNameError

__all__ = ["PRIORS", "count_families", "cpts_from_counts", "pseudo_count", "set_cpts"]

PRIORS = ("bdeu", "smoothing")


def _axes(bn: gum.BayesNet, name: str) -> tuple[str, ...]:
    """The variables of `name`'s CPT in its array's axis order (parents first, the child last)."""
    return tuple(reversed(bn.cpt(name).names))


def count_families(bn: gum.BayesNet, codes: np.ndarray, names: Sequence[str],
                   weights: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """Per variable, the (weighted) counts of each (parents, child) state combination in `codes` (N, V).

    Raises:
        DimensionError: `codes` is not (N, len(names)), or `weights` not (N,).
        InvalidInputError: a code outside its variable's states, or a negative or non-finite weight.
        UnknownNameError: a network variable missing from `names`.
    """
    codes = np.asarray(codes)
    if codes.ndim != 2 or codes.shape[1] != len(names):
        raise DimensionError(f"codes must be (N, {len(names)}); got shape {codes.shape}")
    w = np.ones(len(codes)) if weights is None else np.asarray(weights, dtype=float)
    if w.shape != (len(codes),):
        raise DimensionError(f"weights must be ({len(codes)},); got shape {w.shape}")
    if not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InvalidInputError("weights must be finite and non-negative")
    column = {n: j for j, n in enumerate(names)}
    out: dict[str, np.ndarray] = {}
    for node in bn.nodes():
        name = bn.variable(node).name()
        axes = _axes(bn, name)
        for a in axes:
            if a not in column:
                raise UnknownNameError("variable", a, list(names))
        shape = tuple(bn.variable(a).domainSize() for a in axes)
        cols = codes[:, [column[a] for a in axes]].astype(np.int64)
        if np.any(cols < 0) or np.any(cols >= np.array(shape)):
            raise InvalidInputError(f"codes of {name!r}'s family fall outside their variables' states")
        flat = np.ravel_multi_index(tuple(cols.T), shape)
        out[name] = np.bincount(flat, weights=w, minlength=int(np.prod(shape))).reshape(shape)
    return out


def pseudo_count(bn: gum.BayesNet, name: str, prior: str, ess: float) -> float:
    """The prior's pseudo-count per cell of `name`'s CPT: ess / (r q) for BDeu, ess for smoothing."""
    if prior not in PRIORS:
        raise UnknownNameError("prior", prior, PRIORS)
    if prior == "smoothing":
        return float(ess)
    cells = int(np.prod([bn.variable(a).domainSize() for a in bn.cpt(name).names]))
    return float(ess) / cells


def cpts_from_counts(bn: gum.BayesNet, counts: Mapping[str, np.ndarray], prior: str,
                     ess: float) -> dict[str, np.ndarray]:
    """The posterior-mean CPTs of the counts under the Dirichlet prior, normalised over the child (last) axis."""
    out = {}
    for name, n in counts.items():
        cell = n + pseudo_count(bn, name, prior, ess)
        total = cell.sum(axis=-1, keepdims=True)
        # a parent state never seen under a zero prior: uniform, as pyAgrum leaves it
        out[name] = np.where(total > 0, cell / np.where(total > 0, total, 1.0), 1.0 / cell.shape[-1])
    return out


def set_cpts(bn: gum.BayesNet, cpts: Mapping[str, np.ndarray]) -> None:
    """Write the CPTs into `bn` (arrays in `toarray()` order, as `cpts_from_counts` gives them)."""
    for name, table in cpts.items():
        cpt = bn.cpt(name)
        if table.shape != cpt.toarray().shape:
            raise DimensionError(f"the CPT of {name!r} must have shape {cpt.toarray().shape}; got {table.shape}")
        cpt.fillWith(np.asarray(table, dtype=float).ravel().tolist())
