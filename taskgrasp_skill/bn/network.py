"""TaskNetwork: a Bayesian network over a table of mixed discrete and continuous features.

Continuous features are soft-discretised (Section V): every one gets a `SoftDiscretizer` whose
states become one discrete BN variable. Training rows are hard-coded to their most likely state
(argmax of the memberships), the data X_d on which the paper learns structure and CPTs
(Section IV-B). At query time a continuous observation y enters as virtual evidence, by default
its likelihood p(y | k) (see `taskgrasp_skill.bn.infer`); a continuous query variable is read
back through its discretiser: eq. 9 reconstructions and densities sum_k p(k | e) p(x | k).

Files written by `save(directory)`:
  network.bif        the discrete network (BIF; pgmpy and other tools read it; states 0..k-1),
  cpts.npz           the same CPTs in float64, keyed by variable, axes in pyAgrum's order
                     (pyAgrum 3.3.1's BIF reader parses numbers in single precision, ~1e-8 off),
  discretizers.npz   every discretiser's fitted arrays, keyed '<variable>.<attribute>',
  network.json       the variable spec, constructor parameters, each discretiser's class name,
                     parameters and fitted scalars, and the SHA-256 of the three files above.
Each file is written to a temporary name and moved into place; network.json goes last, so a
reader never pairs files from two different saves without noticing.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import pyagrum as gum
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, clone
from sklearn.utils import check_random_state, get_tags

from taskgrasp_skill.bn.infer import BatchPosterior, Inference, likelihood_from_log_density
from taskgrasp_skill.bn.learn import learn_bn
from taskgrasp_skill.discretize.base import SoftDiscretizer
from taskgrasp_skill.exceptions import (
    CorruptFileError,
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    NotFittedError,
    UnknownNameError,
    check_name,
)
from taskgrasp_skill.validation import as_2d_finite

__all__ = ["TaskNetwork", "Variable", "default_discretizer"]

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")  # BIF identifiers
_SOFT_MODES = ("likelihood", "membership", "hard")
_FORMAT = "taskgrasp-skill/TaskNetwork"
_VERSION = 1
_FILES = ("network.bif", "cpts.npz", "discretizers.npz", "network.json")
_DATA_FILES = _FILES[:-1]  # checksummed in network.json


@dataclass(frozen=True)
class Variable:
    """One feature: discrete with `states` (labels), or continuous with `dim` and a discretiser.

    `discretizer` is an unfitted SoftDiscretizer (cloned at fit) or a zero-argument factory;
    None picks `default_discretizer(dim)`: SOM-based for dim > 1, 1-D bins for dim == 1.
    """

    name: str
    states: tuple | None = None
    dim: int | None = None
    discretizer: SoftDiscretizer | Callable[[], SoftDiscretizer] | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise InvalidInputError(f"variable name {self.name!r} must be an identifier (letters, digits, _)")
        if (self.states is None) == (self.dim is None):
            raise InvalidInputError(
                f"variable {self.name!r} needs exactly one of states (discrete) or dim (continuous)"
            )
        if self.states is not None:
            states = tuple(self.states)
            object.__setattr__(self, "states", states)
            if not states or len(set(states)) != len(states):
                raise InvalidInputError(f"variable {self.name!r} needs distinct states; got {states}")
            for s in states:
                if not isinstance(s, (str, int, float, bool)):
                    raise InvalidInputError(f"state {s!r} of {self.name!r} must be a str, int, float or bool")
            if self.discretizer is not None:
                raise InvalidInputError(f"discrete variable {self.name!r} takes no discretiser")
        else:
            if isinstance(self.dim, bool) or not isinstance(self.dim, (int, np.integer)) or self.dim < 1:
                raise InvalidInputError(f"variable {self.name!r} needs an integer dim >= 1; got {self.dim!r}")
            object.__setattr__(self, "dim", int(self.dim))
            d = self.discretizer
            if d is not None and not isinstance(d, SoftDiscretizer) and not callable(d):
                raise InvalidInputError(f"discretizer of {self.name!r} must be a SoftDiscretizer or a factory")

    @property
    def kind(self) -> str:
        """'discrete' or 'continuous'."""
        return "discrete" if self.states is not None else "continuous"

    @classmethod
    def discrete(cls, name: str, states: Sequence) -> "Variable":
        """A discrete variable with the given state labels."""
        return cls(name, states=tuple(states))

    @classmethod
    def continuous(cls, name: str, dim: int = 1, discretizer: object | None = None) -> "Variable":
        """A continuous variable of dimension `dim`."""
        return cls(name, dim=dim, discretizer=discretizer)


def default_discretizer(dim: int, random_state: int | None = None) -> SoftDiscretizer:
    """Algorithm VI.1's choice: SOM-based discretisation for dim > 1, equal-width bins + GMM for dim 1."""
    from taskgrasp_skill.discretize.bins import BinsDiscretizer
    from taskgrasp_skill.discretize.som import SOMDiscretizer

    # At least two states: a one-state variable carries no information, and BIF cannot even write it.
    if dim == 1:
        return BinsDiscretizer(k_range=(2, 10), random_state=random_state)
    # K from 4: on a smooth, one-lump feature such as the contact centre, Davies-Bouldin's minimum is
    # K = 2, halves that erase the positions separating tasks (dish washing holds the lower part, pouring
    # the upper: with 2 states of `coc`, BN^H recognised 35 of 54 held-out dish-washing demonstrations;
    # searched from 4, it picks 15 states and recognises 48)
    return SOMDiscretizer(k_range=(4, 15), random_state=random_state)


def _sha256(path: str) -> str:
    """Hex SHA-256 of a file."""
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def _atomic(path: str, write: Callable[[str], None]) -> None:
    """Write through `write(tmp_path)`, then move into place (no half-written file at `path`)."""
    tmp = f"{path}.tmp-{os.getpid()}"
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)


class TaskNetwork(BaseEstimator):
    """A discrete Bayesian network over soft-discretised mixed features, queried with any evidence.

    Parameters
    ----------
    variables : the features, as `Variable`s (discrete with states, or continuous with dim).
    target : name of the class variable (e.g. the binary task T); roots the Chow-Liu start tree.
    prior, ess : Dirichlet prior of the CPTs ('bdeu' or 'smoothing') and its weight.
    max_parents, forbidden, mandatory : structure constraints (arcs as (parent, child) names).
    soft_evidence : how a continuous observation y enters: 'likelihood' (p(y | k), correct),
        'membership' (p(k | y), counts the prior twice; for comparison), 'hard' (argmax state).
    random_state : seed of the discretisers (each gets a seed drawn from it).
    """

    def __init__(
        self,
        variables: Sequence[Variable],
        target: str,
        *,
        prior: str = "bdeu",
        ess: float = 1.0,
        max_parents: int | None = None,
        forbidden: Sequence[tuple[str, str]] = (),
        mandatory: Sequence[tuple[str, str]] = (),
        soft_evidence: str = "likelihood",
        random_state: int | None = None,
    ):
        self.variables = variables
        self.target = target
        self.prior = prior
        self.ess = ess
        self.max_parents = max_parents
        self.forbidden = forbidden
        self.mandatory = mandatory
        self.soft_evidence = soft_evidence
        self.random_state = random_state

    # ------------------------------------------------------------------------------ validation
    def _spec(self) -> dict[str, Variable]:
        """The variables by name, checked."""
        spec: dict[str, Variable] = {}
        for v in self.variables:
            if not isinstance(v, Variable):
                raise InvalidInputError(f"variables must be Variable objects; got {type(v).__name__}")
            if v.name in spec:
                raise InvalidInputError(f"variable {v.name!r} is declared twice")
            spec[v.name] = v
        check_name("target variable", self.target, spec)
        check_name("soft evidence mode", self.soft_evidence, _SOFT_MODES)
        return spec

    def _check_fitted(self) -> None:
        if not hasattr(self, "bn_"):
            raise NotFittedError("TaskNetwork is not fitted yet; call fit(table) first")

    def _columns(self, table: object, spec: Mapping[str, Variable]) -> dict[str, object]:
        """The table's columns by variable name (a mapping, or a DataFrame with name or name_i columns)."""
        if hasattr(table, "columns") and hasattr(table, "to_numpy"):
            cols = [str(c) for c in table.columns]
            out, used = {}, set()
            for name, var in spec.items():
                if name in cols:
                    out[name] = list(table[name]) if table[name].dtype == object else table[name].to_numpy()
                    used.add(name)
                elif var.kind == "continuous" and var.dim > 1 and all(f"{name}_{i}" in cols for i in range(var.dim)):
                    parts = [f"{name}_{i}" for i in range(var.dim)]
                    out[name] = table[parts].to_numpy()
                    used.update(parts)
            extra = [c for c in cols if c not in used]
            if extra:
                raise UnknownNameError("variable", extra[0], spec)
            return out
        if not isinstance(table, Mapping):
            raise InvalidInputError(
                f"table must be a mapping name -> column or a DataFrame; got {type(table).__name__}"
            )
        for name in table:
            check_name("variable", name, spec)
        return dict(table)

    @staticmethod
    def _n_rows(columns: Mapping[str, object]) -> int:
        """The common number of rows of the columns (DimensionError if they disagree)."""
        sizes = {len(c) if not np.isscalar(c) else -1 for c in columns.values() if c is not None}
        if -1 in sizes:
            raise DimensionError("table columns must be sequences of rows, not scalars")
        if len(sizes) > 1:
            raise DimensionError(f"table columns disagree on the number of rows: {sorted(sizes)}")
        if not sizes or 0 in sizes:
            raise DimensionError("the table has no rows")
        return sizes.pop()

    @staticmethod
    def _discrete_codes(var: Variable, column: object) -> tuple[np.ndarray, np.ndarray]:
        """State indices of a discrete column and its missing-value mask (None = missing)."""
        lookup = {s: i for i, s in enumerate(var.states)}
        arr = np.asarray(column, dtype=object if isinstance(column, list) else None)
        if arr.ndim != 1:
            raise DimensionError(f"column {var.name!r} must be 1-D; got shape {arr.shape}")
        missing = np.array([v is None for v in arr]) if arr.dtype == object else np.zeros(len(arr), bool)
        if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
            raise NonFiniteError(f"column {var.name!r} holds NaN; use None for a missing value")
        codes = np.zeros(len(arr), dtype=np.intp)
        present = ~missing
        values = arr[present]
        if values.size:
            try:
                uniq, inverse = np.unique(values, return_inverse=True)
            except TypeError:  # mixed label types: fall back to a per-row lookup
                uniq = list(dict.fromkeys(values.tolist()))
                inverse = np.array([uniq.index(v) for v in values.tolist()])
            mapped = []
            for u in (uniq.tolist() if isinstance(uniq, np.ndarray) else uniq):
                if isinstance(u, float) and np.isnan(u):
                    raise NonFiniteError(f"column {var.name!r} holds NaN; use None for a missing value")
                if u not in lookup:
                    raise UnknownNameError(f"state of {var.name}", u, var.states)
                mapped.append(lookup[u])
            codes[present] = np.asarray(mapped, dtype=np.intp)[inverse]
        return codes, missing

    @staticmethod
    def _continuous_rows(var: Variable, column: object) -> tuple[np.ndarray, np.ndarray]:
        """(N, dim) values of a continuous column and its missing mask (None rows = missing)."""
        if isinstance(column, list) or (isinstance(column, np.ndarray) and column.dtype == object):
            missing = np.array([v is None for v in column], dtype=bool)
            try:
                present = [np.reshape(np.asarray(v, dtype=np.float64), -1) for v in column if v is not None]
            except (TypeError, ValueError) as exc:
                raise InvalidInputError(f"values of {var.name!r} must be numeric: {exc}") from exc
            if any(p.shape != (var.dim,) for p in present):
                raise DimensionError(f"every value of {var.name!r} must have {var.dim} components")
            rows = np.zeros((len(missing), var.dim))
            if present:
                rows[~missing] = as_2d_finite(np.stack(present), var.name, var.dim)
            return rows, missing
        arr = np.asarray(column)
        if var.dim == 1 and arr.ndim == 1:
            arr = arr[:, None]
        if arr.ndim != 2:
            raise DimensionError(f"column {var.name!r} must be (N, {var.dim}); got shape {arr.shape}")
        return as_2d_finite(arr, var.name, var.dim), np.zeros(len(arr), dtype=bool)

    # ------------------------------------------------------------------------------------- fit
    def fit(self, table: object, y: None = None) -> "TaskNetwork":
        """Fit the discretisers, hard-code training states (argmax memberships), learn the BN."""
        spec = self._spec()
        columns = self._columns(table, spec)
        lacking = [n for n in spec if n not in columns or columns[n] is None]
        if lacking:
            raise InvalidInputError(f"the training table lacks columns {lacking}")
        n = self._n_rows(columns)
        seeds = check_random_state(self.random_state).randint(0, 2**31 - 1, size=len(spec))
        discretizers: dict[str, SoftDiscretizer] = {}
        codes = np.zeros((n, len(spec)), dtype=np.int64)
        cards = []
        for j, (name, var) in enumerate(spec.items()):
            if var.kind == "discrete":
                c, missing = self._discrete_codes(var, columns[name])
                if missing.any():
                    raise InvalidInputError(f"training column {name!r} has missing values")
                codes[:, j] = c
                cards.append(len(var.states))
                continue
            x, missing = self._continuous_rows(var, columns[name])
            if missing.any():
                raise InvalidInputError(f"training column {name!r} has missing values")
            disc = self._make_discretizer(var, int(seeds[j]))
            if get_tags(disc).target_tags.required:  # a label-aware discretiser: cut where the target changes
                disc.fit(x, self._target_codes(spec, columns))
            else:
                disc.fit(x)
            # Training states are hard: argmax p(k | y), the X_d of Algorithm VI.1.
            codes[:, j] = np.argmax(disc.transform(x), axis=1)
            discretizers[name] = disc
            cards.append(int(disc.n_states_))
        self.bn_ = learn_bn(
            codes,
            list(spec),
            cards,
            root=self.target,
            prior=self.prior,
            ess=self.ess,
            max_parents=self.max_parents,
            forbidden=self.forbidden,
            mandatory=self.mandatory,
        )
        self.variables_ = spec
        self.discretizers_ = discretizers
        self.cardinalities_ = dict(zip(spec, cards))
        target = spec[self.target]
        self.classes_ = target.states if target.kind == "discrete" else tuple(range(self.cardinalities_[self.target]))
        self._reset_caches()
        return self

    def _target_codes(self, spec: Mapping[str, Variable], columns: Mapping[str, object]) -> np.ndarray:
        """The target's training states, for discretisers fitted against it (the target must be discrete)."""
        target = spec[self.target]
        if target.kind != "discrete":
            raise InvalidInputError(f"a label-aware discretiser needs a discrete target; {self.target!r} is continuous")
        return self._discrete_codes(target, columns[self.target])[0]

    def _make_discretizer(self, var: Variable, seed: int) -> SoftDiscretizer:
        """A fresh discretiser for `var`, seeded from the network's random_state when it has none."""
        proto = var.discretizer
        if proto is None:
            disc = default_discretizer(var.dim)
        elif isinstance(proto, SoftDiscretizer):
            disc = clone(proto)
        else:
            disc = proto()
            if not isinstance(disc, SoftDiscretizer):
                raise InvalidInputError(f"the discretiser factory of {var.name!r} returned {type(disc).__name__}")
        if "random_state" in disc.get_params(deep=False) and disc.get_params(deep=False)["random_state"] is None:
            disc.set_params(random_state=seed)
        return disc

    def _reset_caches(self) -> None:
        self._engine: Inference | None = None
        self._batches: dict[tuple[str, tuple[str, ...]], BatchPosterior] = {}

    def __getstate__(self) -> dict:
        state = self.__dict__.copy()
        state.pop("_engine", None)  # pyAgrum engines do not pickle; rebuilt on demand
        state.pop("_batches", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._reset_caches()

    # ------------------------------------------------------------------------------- evidence
    def _soft(self, name: str, values: np.ndarray) -> np.ndarray:
        """Virtual evidence for continuous rows (N, dim) under the network's soft_evidence mode."""
        disc = self.discretizers_[name]
        if self.soft_evidence == "likelihood":
            return likelihood_from_log_density(disc.log_density(values))
        memberships = disc.transform(values)
        if self.soft_evidence == "membership":
            return memberships
        return np.eye(disc.n_states_)[np.argmax(memberships, axis=1)]

    def _row_evidence(self, evidence: Mapping | None, query: str | None) -> dict[str, object]:
        """One observation as pyAgrum evidence (int states, likelihood vectors); the query is ignored."""
        self._check_fitted()
        if evidence is None:
            return {}
        if not isinstance(evidence, Mapping):
            raise InvalidInputError(f"evidence must be a mapping name -> value; got {type(evidence).__name__}")
        out: dict[str, object] = {}
        for name, value in evidence.items():
            check_name("variable", name, self.variables_)
            if value is None or name == query:
                continue
            var = self.variables_[name]
            if var.kind == "discrete":
                if isinstance(value, (list, tuple, np.ndarray)) or value not in var.states:
                    raise UnknownNameError(f"state of {name}", value, var.states)
                out[name] = var.states.index(value)
            else:
                try:
                    row = np.reshape(np.asarray(value, dtype=np.float64), (1, -1))
                except (TypeError, ValueError) as exc:
                    raise InvalidInputError(f"value of {name!r} must be numeric: {exc}") from exc
                lik = self._soft(name, as_2d_finite(row, name, var.dim))[0]
                out[name] = int(np.argmax(lik)) if self.soft_evidence == "hard" else lik
        return out

    def _table_evidence(self, table: object, query: str) -> tuple[dict[str, np.ndarray | None], int]:
        """A table of observations as BatchPosterior evidence: hard codes or (N, k) likelihoods."""
        self._check_fitted()
        columns = self._columns(table, self.variables_)
        columns.pop(query, None)  # the queried variable's own column is ignored
        n = self._n_rows(columns) if any(c is not None for c in columns.values()) else None
        out: dict[str, np.ndarray | None] = {}
        for name, column in columns.items():
            if column is None:
                out[name] = None
                continue
            var = self.variables_[name]
            k = self.cardinalities_[name]
            if var.kind == "discrete":
                codes, missing = self._discrete_codes(var, column)
                if not missing.any():
                    out[name] = codes
                    continue
                lik = np.eye(k)[codes]
            else:
                rows, missing = self._continuous_rows(var, column)
                lik = np.ones((len(rows), k))
                if (~missing).any():
                    lik[~missing] = self._soft(name, rows[~missing])
            lik[missing] = 1.0  # a missing value: uniform likelihood, i.e. unobserved in that row
            out[name] = None if missing.all() else lik
        return out, n

    # ---------------------------------------------------------------------------------- queries
    def _inference(self) -> Inference:
        if getattr(self, "_engine", None) is None:
            self._engine = Inference(self.bn_)
        return self._engine

    def posterior(self, var: str, evidence: Mapping | None = None) -> np.ndarray:
        """p(var | evidence) over var's states for one observation (name -> value or None)."""
        self._check_fitted()
        check_name("variable", var, self.variables_)
        return self._inference().posterior(var, self._row_evidence(evidence, var))

    def posteriors(self, var: str, table: object) -> np.ndarray:
        """p(var | row) for every row of a table, shape (N, k), by the vectorised batch path."""
        self._check_fitted()
        check_name("variable", var, self.variables_)
        evidence, n = self._table_evidence(table, var)
        if n is None:
            raise DimensionError("the table has no columns besides the queried variable; cannot count rows")
        observed = tuple(sorted(evidence))
        key = (var, observed)
        if key not in self._batches:
            self._batches[key] = BatchPosterior(self.bn_, var, observed)
        return self._batches[key](evidence, n_rows=n)

    def log_joint(self, evidence: Mapping, target_state: object | None = None) -> float:
        """log p(evidence [, target = target_state]) with continuous values as densities p(y | k).

        The scale of soft evidence matters here (unlike for posteriors): each continuous value enters as
        exp(log p(y | k) - m) with its row maximum m added back in the log, so scores of different
        candidates (objects, grasps) are comparable. This is how p(o | t) and p(a | o, t) are ranked.
        """
        self._check_fitted()
        if self.soft_evidence != "likelihood":
            raise InvalidInputError("log_joint needs soft_evidence='likelihood'")
        ev: dict[str, object] = {}
        offset = 0.0
        for name, value in (evidence or {}).items():
            check_name("variable", name, self.variables_)
            if value is None or name == self.target:
                continue
            var = self.variables_[name]
            if var.kind == "discrete":
                if value not in var.states:
                    raise UnknownNameError(f"state of {name}", value, var.states)
                ev[name] = var.states.index(value)
                continue
            row = as_2d_finite(np.reshape(np.asarray(value, dtype=np.float64), (1, -1)), name, var.dim)
            ld = self.discretizers_[name].log_density(row)[0]
            top = float(np.max(ld))
            offset += top
            ev[name] = np.exp(ld - top)
        if target_state is not None:
            t = self.variables_[self.target]
            if target_state not in t.states:
                raise UnknownNameError(f"state of {self.target}", target_state, t.states)
            ev[self.target] = t.states.index(target_state)
        p = self._inference().evidence_probability(ev)
        return float(np.log(max(p, 1e-300)) + offset)

    def log_joints(self, evidence: Mapping[str, object], target_state: object | None = None) -> np.ndarray:
        """`log_joint` of many rows at once: name -> a value shared by every row, or a column of N rows.

        Discrete values are states, continuous ones (dim,) vectors (shared) or (N, dim) rows; None leaves a
        variable unobserved. One batched contraction (`evidence_probabilities`) instead of a pyAgrum query
        per row: ranking the planner's hundreds of hypotheses by log p(o, a, c, T = 1) is per-episode work.
        """
        from taskgrasp_skill.bn.infer import evidence_probabilities

        self._check_fitted()
        if self.soft_evidence != "likelihood":
            raise InvalidInputError("log_joints needs soft_evidence='likelihood'")
        liks: dict[str, np.ndarray] = {}
        offsets: list[np.ndarray] = []
        n_rows: set[int] = set()
        for name, value in (evidence or {}).items():
            check_name("variable", name, self.variables_)
            if value is None or name == self.target:
                continue
            var = self.variables_[name]
            k = self.cardinalities_[name]
            if var.kind == "discrete":
                shared = not isinstance(value, (list, tuple, np.ndarray))
                codes, missing = self._discrete_codes(var, [value] if shared else list(value))
                if missing.any():
                    raise InvalidInputError(f"column {name!r} has missing values; pass None to leave it out")
                liks[name] = np.eye(k)[codes]
            else:
                arr = np.asarray(value, dtype=np.float64)
                rows = as_2d_finite(arr.reshape(1, -1) if arr.ndim <= 1 else arr, name, var.dim)
                ld = self.discretizers_[name].log_density(rows)
                top = ld.max(axis=1)
                offsets.append(top)
                liks[name] = np.exp(ld - top[:, None])
            if liks[name].shape[0] > 1:
                n_rows.add(liks[name].shape[0])
        if len(n_rows) > 1:
            raise DimensionError(f"evidence columns disagree on the number of rows: {sorted(n_rows)}")
        if target_state is not None:
            t = self.variables_[self.target]
            if target_state not in t.states:
                raise UnknownNameError(f"state of {self.target}", target_state, t.states)
            liks[self.target] = np.eye(self.cardinalities_[self.target])[[t.states.index(target_state)]]
        n = n_rows.pop() if n_rows else 1
        liks = {name: np.broadcast_to(lik, (n, lik.shape[1])) for name, lik in liks.items()}
        if not liks:
            return np.zeros(n)  # nothing observed: p = 1
        p = evidence_probabilities(self.bn_, liks)
        offset = np.sum([np.broadcast_to(o, (n,)) for o in offsets], axis=0) if offsets else 0.0
        return np.log(np.maximum(p, 1e-300)) + offset

    def predict_proba(self, table: object) -> np.ndarray:
        """p(target | row) for every row, shape (N, n_classes); columns follow `classes_`."""
        return self.posteriors(self.target, table)

    def predict(self, table: object) -> np.ndarray:
        """The most probable target state of every row."""
        proba = self.predict_proba(table)
        return np.asarray(self.classes_, dtype=object)[np.argmax(proba, axis=1)]

    def _continuous(self, var: str) -> SoftDiscretizer:
        self._check_fitted()
        check_name("variable", var, self.variables_)
        if var not in self.discretizers_:
            raise InvalidInputError(f"variable {var!r} is discrete; reconstruct/density need a continuous one")
        return self.discretizers_[var]

    def reconstruct(self, var: str, evidence: Mapping | None = None, method: str = "weighted") -> np.ndarray:
        """E(var | evidence) in var's space: eq. 9 ('weighted') or the most likely state's mean."""
        disc = self._continuous(var)
        return disc.inverse_transform(self.posterior(var, evidence)[None, :], method=method)[0]

    def density(self, var: str, points: np.ndarray, evidence: Mapping | None = None) -> np.ndarray:
        """p(x | evidence) = sum_k p(k | e) p(x | k) at `points` (M, dim) of a continuous variable."""
        disc = self._continuous(var)
        x = as_2d_finite(points, "points", disc.n_features_in_)
        p = self.posterior(var, evidence)
        with np.errstate(divide="ignore"):  # a state with p(k | e) = 0 contributes nothing
            return np.exp(logsumexp(disc.log_density(x) + np.log(p)[None, :], axis=1))

    @property
    def arcs(self) -> list[tuple[str, str]]:
        """The learned arcs as (parent, child) names."""
        self._check_fitted()
        name = self.bn_.variable
        return sorted((name(a).name(), name(b).name()) for a, b in self.bn_.arcs())

    # ----------------------------------------------------------------------------- persistence
    def save(self, directory: str | os.PathLike) -> None:
        """Write network.bif, discretizers.npz and network.json into `directory` (see module doc)."""
        self._check_fitted()
        directory = os.fspath(directory)
        os.makedirs(directory, exist_ok=True)
        paths = {f: os.path.join(directory, f) for f in _FILES}
        arrays, meta_vars = {}, []
        for name, var in self.variables_.items():
            entry: dict = {"name": name, "kind": var.kind, "n_states": self.cardinalities_[name]}
            if var.kind == "discrete":
                entry["states"] = list(var.states)
            else:
                state = self.discretizers_[name].get_state()
                entry["dim"] = var.dim
                entry["discretizer"] = {k: state[k] for k in ("class", "params", "attributes")}
                for key, arr in state["arrays"].items():
                    arrays[f"{name}.{key}"] = arr
            meta_vars.append(entry)

        def npz_writer(content: dict[str, np.ndarray]) -> Callable[[str], None]:
            def write(tmp: str) -> None:
                with open(tmp, "wb") as fh:
                    np.savez(fh, **content)

            return write

        cpts = {n: self.bn_.cpt(n).toarray() for n in self.variables_}
        _atomic(paths["network.bif"], self.bn_.saveBIF)
        _atomic(paths["cpts.npz"], npz_writer(cpts))
        _atomic(paths["discretizers.npz"], npz_writer(arrays))
        meta = {
            "format": _FORMAT,
            "version": _VERSION,
            "target": self.target,
            "params": {
                "prior": self.prior,
                "ess": float(self.ess),
                "max_parents": self.max_parents,
                "forbidden": [list(a) for a in self.forbidden],
                "mandatory": [list(a) for a in self.mandatory],
                "soft_evidence": self.soft_evidence,
                "random_state": self.random_state if isinstance(self.random_state, (int, type(None))) else None,
            },
            "variables": meta_vars,
            "sha256": {f: _sha256(paths[f]) for f in _DATA_FILES},
        }

        def write_json(tmp: str) -> None:
            with open(tmp, "w", encoding="utf-8") as fh:
                json.dump(meta, fh, indent=1)

        _atomic(paths["network.json"], write_json)

    @classmethod
    def load(cls, directory: str | os.PathLike) -> "TaskNetwork":
        """Read a network written by `save`; CorruptFileError if a file is unreadable or mismatched."""
        directory = os.fspath(directory)
        paths = {f: os.path.join(directory, f) for f in _FILES}
        for f, p in paths.items():
            if not os.path.isfile(p):
                raise CorruptFileError(f"{f} is missing from the saved network directory")
        try:
            with open(paths["network.json"], encoding="utf-8") as fh:
                meta = json.load(fh)
            if meta.get("format") != _FORMAT or meta.get("version") != _VERSION:
                raise CorruptFileError(f"network.json is not a {_FORMAT} v{_VERSION} file")
            for f in _DATA_FILES:
                if _sha256(paths[f]) != meta["sha256"][f]:
                    raise CorruptFileError(f"{f} does not match the checksum in network.json")
            variables, cards = [], {}
            with np.load(paths["discretizers.npz"], allow_pickle=False) as npz:
                arrays = {k: npz[k] for k in npz.files}
            with np.load(paths["cpts.npz"], allow_pickle=False) as npz:
                cpts = {k: npz[k] for k in npz.files}
            discretizers = {}
            for entry in meta["variables"]:
                name = entry["name"]
                cards[name] = int(entry["n_states"])
                if entry["kind"] == "discrete":
                    variables.append(Variable.discrete(name, entry["states"]))
                    continue
                prefix = f"{name}."
                state = dict(entry["discretizer"])
                state["arrays"] = {k[len(prefix):]: v for k, v in arrays.items() if k.startswith(prefix)}
                disc = SoftDiscretizer.from_state(state)
                if disc.n_states_ != cards[name] or disc.n_features_in_ != int(entry["dim"]):
                    raise CorruptFileError(f"the discretiser of {name!r} does not match its variable")
                discretizers[name] = disc
                variables.append(Variable.continuous(name, int(entry["dim"]), clone(disc)))
            params = meta["params"]
            net = cls(
                variables,
                meta["target"],
                prior=params["prior"],
                ess=params["ess"],
                max_parents=params["max_parents"],
                forbidden=[tuple(a) for a in params["forbidden"]],
                mandatory=[tuple(a) for a in params["mandatory"]],
                soft_evidence=params["soft_evidence"],
                random_state=params["random_state"],
            )
            spec = net._spec()
        except CorruptFileError:
            raise
        except (OSError, ValueError, KeyError, TypeError, AttributeError) as exc:
            raise CorruptFileError(f"cannot read the saved network in {directory!r}: {exc}") from exc
        try:
            bn = gum.loadBN(paths["network.bif"])
        except gum.GumException as exc:
            raise CorruptFileError(f"network.bif is not a readable BIF file: {exc}") from exc
        bn_cards = {bn.variable(i).name(): bn.variable(i).domainSize() for i in bn.nodes()}
        if bn_cards != cards or set(cpts) != set(cards):
            raise CorruptFileError(f"network.bif variables {bn_cards} do not match network.json {cards}")
        for name, exact in cpts.items():
            tensor = bn.cpt(name)
            approx = tensor.toarray()
            if exact.shape != approx.shape or not np.allclose(exact, approx, rtol=0, atol=1e-6):
                raise CorruptFileError(f"the CPT of {name!r} in cpts.npz does not match network.bif")
            tensor.fillWith(exact.ravel().tolist())  # restore float64 precision lost by the reader
        net.bn_ = bn
        net.variables_ = spec
        net.discretizers_ = discretizers
        net.cardinalities_ = {n: cards[n] for n in spec}
        target = spec[net.target]
        net.classes_ = target.states if target.kind == "discrete" else tuple(range(cards[net.target]))
        net._reset_caches()
        return net
