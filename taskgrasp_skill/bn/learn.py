"""Structure and parameter learning of a discrete Bayesian network from integer-coded data (Section IV-B).

The paper's recipe: a maximum-weight spanning tree (Chow-Liu) oriented away from a root gives
the initial DAG of a greedy hill climb on the BIC score; the CPTs are then estimated by
Bayesian (Dirichlet) updating. pyAgrum does the search and the counting; only the Chow-Liu start
is computed here, because pyAgrum has no MWST initialiser.
"""

from __future__ import annotations

import os
import tempfile
from collections import deque
from collections.abc import Iterable, Sequence

import numpy as np
import pyagrum as gum
from scipy.sparse.csgraph import minimum_spanning_tree

from taskgrasp_skill.bn.counts import PRIORS
from taskgrasp_skill.exceptions import DimensionError, InvalidInputError, UnknownNameError

__all__ = [
    "as_codes",
    "chow_liu_arcs",
    "fit_parameters",
    "learn_bn",
    "max_spanning_tree",
    "mutual_information",
    "template_bn",
]


def as_codes(
    data: object, names: Sequence[str] | None = None, cardinalities: Sequence[int] | None = None
) -> tuple[np.ndarray, list[str], list[int]]:
    """Validate integer-coded data: a DataFrame or (N, V) int array -> (codes, names, cardinalities)."""
    if hasattr(data, "columns") and hasattr(data, "to_numpy"):
        if names is None:
            names = [str(c) for c in data.columns]
        data = data.to_numpy()
    try:
        raw = np.asarray(data)
        arr = raw.astype(np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"data must hold integer state codes: {exc}") from exc
    if arr.ndim != 2:
        raise DimensionError(f"data must be 2-D (n_samples, n_variables); got shape {arr.shape}")
    if arr.shape[0] == 0:
        raise DimensionError("data has no rows")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError("data holds NaN or infinite values; state codes must be integers")
    if np.any(arr != np.round(arr)) or np.any(arr < 0):
        raise InvalidInputError("data must hold non-negative integer state codes")
    codes = arr.astype(np.int64)
    n_vars = codes.shape[1]
    names = [f"X{i}" for i in range(n_vars)] if names is None else [str(n) for n in names]
    if len(names) != n_vars:
        raise DimensionError(f"{len(names)} names for {n_vars} data columns")
    if len(set(names)) != n_vars:
        raise InvalidInputError(f"variable names must be unique; got {names}")
    if cardinalities is None:
        cards = [int(c) + 1 for c in codes.max(axis=0)]
    else:
        cards = [int(c) for c in cardinalities]
        if len(cards) != n_vars:
            raise DimensionError(f"{len(cards)} cardinalities for {n_vars} data columns")
        for name, card, top in zip(names, cards, codes.max(axis=0)):
            if card < 1:
                raise InvalidInputError(f"variable {name!r} needs at least one state; got {card}")
            if top >= card:
                raise InvalidInputError(f"variable {name!r} has state {top} >= its cardinality {card}")
    return codes, names, cards


def template_bn(names: Sequence[str], cardinalities: Sequence[int]) -> gum.BayesNet:
    """An arc-less BayesNet declaring every variable's full domain 0..k-1 (so unseen states survive)."""
    bn = gum.BayesNet("taskgrasp")
    for name, card in zip(names, cardinalities):
        # RangeVariable(0, 0) is legal in pyAgrum, so a constant column still gets its one state.
        bn.add(gum.RangeVariable(name, name, 0, int(card) - 1))
    return bn


def mutual_information(codes: np.ndarray, cardinalities: Sequence[int]) -> np.ndarray:
    """Pairwise plug-in mutual information (nats) between the columns of `codes`, shape (V, V)."""
    codes = np.asarray(codes, dtype=np.int64)
    n, n_vars = codes.shape
    cards = [int(c) for c in cardinalities]
    marg = [np.bincount(codes[:, i], minlength=cards[i]) / n for i in range(n_vars)]
    mi = np.zeros((n_vars, n_vars))
    for i in range(n_vars):
        for j in range(i + 1, n_vars):
            joint = np.bincount(codes[:, i] * cards[j] + codes[:, j], minlength=cards[i] * cards[j])
            pij = (joint / n).reshape(cards[i], cards[j])
            outer = np.outer(marg[i], marg[j])
            nz = pij > 0
            mi[i, j] = mi[j, i] = max(float(np.sum(pij[nz] * np.log(pij[nz] / outer[nz]))), 0.0)
    return mi


def max_spanning_tree(weights: np.ndarray) -> list[tuple[int, int]]:
    """Undirected edges (i < j) of a maximum-weight spanning tree of the symmetric `weights`."""
    w = np.asarray(weights, dtype=np.float64)
    if w.ndim != 2 or w.shape[0] != w.shape[1]:
        raise DimensionError(f"weights must be a square matrix; got shape {w.shape}")
    n = w.shape[0]
    if n < 2:
        return []
    # Negate for scipy's *minimum* spanning tree and shift every weight below zero: scipy drops
    # zero entries as missing edges, and a constant shift leaves the optimal tree unchanged
    # (every spanning tree has n - 1 edges), so the tree spans all nodes even when MI is 0.
    shifted = -(np.triu(w, 1) - w.max() - 1.0)
    tree = minimum_spanning_tree(np.triu(shifted, 1)).tocoo()
    return sorted((int(min(i, j)), int(max(i, j))) for i, j in zip(tree.row, tree.col))


def chow_liu_arcs(
    codes: np.ndarray, cardinalities: Sequence[int], root: int = 0
) -> list[tuple[int, int]]:
    """Arcs (parent, child) of the MWST on pairwise MI, oriented away from column `root`."""
    edges = max_spanning_tree(mutual_information(codes, cardinalities))
    n_vars = np.asarray(codes).shape[1]
    adjacency: dict[int, list[int]] = {i: [] for i in range(n_vars)}
    for i, j in edges:
        adjacency[i].append(j)
        adjacency[j].append(i)
    arcs, seen, queue = [], {root}, deque([root])
    while queue:  # breadth-first from the root: every tree edge points away from it
        u = queue.popleft()
        for v in sorted(adjacency[u]):
            if v not in seen:
                seen.add(v)
                arcs.append((u, v))
                queue.append(v)
    return arcs


def _has_path(children: dict[int, set[int]], src: int, dst: int) -> bool:
    """True when `dst` is reachable from `src` along the arcs in `children`."""
    stack, seen = [src], set()
    while stack:
        u = stack.pop()
        if u == dst:
            return True
        if u not in seen:
            seen.add(u)
            stack.extend(children[u])
    return False


def _start_arcs(
    tree: Iterable[tuple[int, int]],
    n_vars: int,
    forbidden: set[tuple[int, int]],
    mandatory: set[tuple[int, int]],
    max_parents: int | None,
) -> list[tuple[int, int]]:
    """The initial DAG: mandatory arcs, then tree arcs (flipped if forbidden) that keep it legal."""
    children: dict[int, set[int]] = {i: set() for i in range(n_vars)}
    indegree = [0] * n_vars
    arcs = []

    def add(u: int, v: int) -> bool:
        if (u, v) in forbidden or v in children[u] or u in children[v] or _has_path(children, v, u):
            return False
        if max_parents is not None and indegree[v] >= max_parents and (u, v) not in mandatory:
            return False
        children[u].add(v)
        indegree[v] += 1
        arcs.append((u, v))
        return True

    for u, v in sorted(mandatory):
        if not add(u, v):
            raise InvalidInputError(f"mandatory arcs are inconsistent (cycle or forbidden) at {u}->{v}")
    for u, v in tree:
        if not add(u, v):
            add(v, u)
    return arcs


def _name_pairs(
    pairs: Iterable[tuple[str, str]], index: dict[str, int], kind: str
) -> set[tuple[int, int]]:
    """Map (name, name) arcs to column indices, raising UnknownNameError for unknown names."""
    out = set()
    for pair in pairs:
        if len(pair) != 2:
            raise InvalidInputError(f"{kind} arcs must be (parent, child) pairs; got {pair!r}")
        for name in pair:
            if name not in index:
                raise UnknownNameError("variable", name, index)
        out.add((index[pair[0]], index[pair[1]]))
    return out


def _write_csv(path: str, codes: np.ndarray, names: Sequence[str]) -> None:
    """Write the integer codes as the CSV pyAgrum's BNLearner reads (labels '0'..'k-1')."""
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(",".join(names) + "\n")
        np.savetxt(fh, codes, fmt="%d", delimiter=",")


def _set_prior(learner: gum.BNLearner, prior: str, ess: float) -> None:
    """Select the Dirichlet prior of the CPT estimates."""
    if prior not in PRIORS:
        raise UnknownNameError("prior", prior, PRIORS)
    if not np.isfinite(ess) or ess < 0:
        raise InvalidInputError(f"ess must be a finite non-negative number; got {ess}")
    if prior == "bdeu":
        # BDeu: ess / (r_i q_i) pseudo-counts per cell, i.e. ess imaginary rows spread uniformly.
        learner.useBDeuPrior(float(ess))
    else:
        # Smoothing (Laplace/Lidstone): ess pseudo-counts added to every cell.
        learner.useSmoothingPrior(float(ess))


def learn_bn(
    data: object,
    names: Sequence[str] | None = None,
    cardinalities: Sequence[int] | None = None,
    *,
    root: str | None = None,
    start: str = "mwst",
    prior: str = "bdeu",
    ess: float = 1.0,
    max_parents: int | None = None,
    forbidden: Iterable[tuple[str, str]] = (),
    mandatory: Iterable[tuple[str, str]] = (),
    n_threads: int = 1,
) -> gum.BayesNet:
    """Learn structure (hill climbing on BIC from a Chow-Liu tree) and Dirichlet CPTs from codes.

    `data` is a DataFrame or an (N, V) array of state codes 0..k-1; `root` (default: the first
    variable, pass the task variable) orients the tree; `start` is 'mwst' or 'empty'; `prior`
    'bdeu' adds ess/(r q) pseudo-counts per CPT cell, 'smoothing' adds ess to every cell.
    `n_threads` is pyAgrum's thread count (1 by default: on shared cores more threads ran slower).
    """
    codes, names, cards = as_codes(data, names, cardinalities)
    index = {n: i for i, n in enumerate(names)}
    if root is None:
        root = names[0]
    if root not in index:
        raise UnknownNameError("variable", root, names)
    if start not in ("mwst", "empty"):
        raise UnknownNameError("start structure", start, ("mwst", "empty"))
    if max_parents is not None and (int(max_parents) != max_parents or max_parents < 0):
        raise InvalidInputError(f"max_parents must be a non-negative integer; got {max_parents}")
    forbidden_ix = _name_pairs(forbidden, index, "forbidden")
    mandatory_ix = _name_pairs(mandatory, index, "mandatory")
    if forbidden_ix & mandatory_ix:
        raise InvalidInputError(f"arcs both forbidden and mandatory: {sorted(forbidden_ix & mandatory_ix)}")

    tree = chow_liu_arcs(codes, cards, index[root]) if start == "mwst" else []
    arcs = _start_arcs(tree, len(names), forbidden_ix, mandatory_ix, max_parents)
    template = template_bn(names, cards)

    # BNLearner(DataFrame) leaves temporary CSV files behind: write our own and delete it.
    with tempfile.TemporaryDirectory(prefix="taskgrasp_bn_") as tmp:
        path = os.path.join(tmp, "data.csv")
        _write_csv(path, codes, names)
        learner = gum.BNLearner(path, template)
        learner.setNumberOfThreads(int(n_threads))
        learner.useScoreBIC()
        learner.useGreedyHillClimbing()
        learner.useNoPrior()  # BIC takes no prior; the Dirichlet prior is for the CPTs below
        if max_parents is not None:
            learner.setMaxIndegree(int(max_parents))
        for u, v in forbidden_ix:
            learner.addForbiddenArc(names[u], names[v])
        for u, v in mandatory_ix:
            learner.addMandatoryArc(names[u], names[v])
        dag = gum.DAG()
        for i in range(len(names)):
            dag.addNodeWithId(learner.idFromName(names[i]))
        for u, v in arcs:
            dag.addArc(learner.idFromName(names[u]), learner.idFromName(names[v]))
        learner.setInitialDAG(dag)
        learned = learner.learnDAG()
        bn = gum.BayesNet(template)
        for tail, head in learned.arcs():
            bn.addArc(learner.nameFromId(tail), learner.nameFromId(head))
        _set_prior(learner, prior, ess)
        learner.fitParameters(bn)
    return bn


def fit_parameters(
    bn: gum.BayesNet,
    data: object,
    names: Sequence[str] | None = None,
    *,
    prior: str = "bdeu",
    ess: float = 1.0,
) -> gum.BayesNet:
    """A copy of `bn` with its CPTs re-estimated from codes (same Dirichlet priors as `learn_bn`)."""
    bn_names = list(bn.names())
    if names is None and not hasattr(data, "columns"):
        names = [bn.variable(i).name() for i in sorted(bn.nodes())]
    cards = None
    if names is not None:
        for n in names:
            if n not in bn_names:
                raise UnknownNameError("variable", n, bn_names)
        cards = [bn.variable(n).domainSize() for n in names]
    codes, names, cards = as_codes(data, names, cards)
    missing = set(bn_names) - set(names)
    if missing:
        raise InvalidInputError(f"data lacks columns for network variables {sorted(missing)}")
    for n in names:
        var = bn.variable(n)
        if tuple(var.labels()) != tuple(str(i) for i in range(var.domainSize())):
            raise InvalidInputError(f"variable {n!r} must have labels 0..k-1 to be fitted from codes")
    out = gum.BayesNet(bn)
    with tempfile.TemporaryDirectory(prefix="taskgrasp_bn_") as tmp:
        path = os.path.join(tmp, "data.csv")
        _write_csv(path, codes, names)
        learner = gum.BNLearner(path, out)
        learner.setNumberOfThreads(1)
        _set_prior(learner, prior, ess)
        learner.fitParameters(out)
    return out
