"""TaskNetwork: a Bayesian network over a table of mixed discrete and continuous features.

Continuous features are soft-discretised (Section V): every one gets a `SoftDiscretizer` whose
states become one discrete BN variable. Training rows are hard-coded to their most likely state
(argmax of the memberships), the data X_d on which the paper learns structure and CPTs
(Section IV-B). At query time a continuous observation y enters as virtual evidence, by default
its likelihood p(y | k) (see `taskgrasp_skill.bn.evidence`); a continuous query variable is read
back through its discretiser: eq. 9 reconstructions and densities sum_k p(k | e) p(x | k).

Here: the estimator (fit, evidence from its fitted discretisers, queries). Its features are declared
with `Variable` (`taskgrasp_skill.bn.variable`), its tables read by `taskgrasp_skill.bn.columns`, and
its files written and read by `NetworkFiles` (`taskgrasp_skill.bn.persistence`, the format).
"""

from __future__ import annotations

import reprlib
from collections.abc import Mapping, Sequence

import numpy as np
from scipy.special import logsumexp
from sklearn.base import BaseEstimator, clone
from sklearn.utils import check_random_state, get_tags

from taskgrasp_skill.bn.batch import BatchPosterior, evidence_probabilities
from taskgrasp_skill.bn.columns import continuous_rows, count_rows, discrete_codes, table_columns
from taskgrasp_skill.bn.counts import count_families, cpts_from_counts, set_cpts
from taskgrasp_skill.bn.evidence import likelihood_from_log_density
from taskgrasp_skill.bn.infer import Inference
from taskgrasp_skill.bn.learn import learn_bn
from taskgrasp_skill.bn.persistence import NetworkFiles, _sha256  # noqa: F401 - _sha256 for the tests
from taskgrasp_skill.bn.variable import Variable, default_discretizer
from taskgrasp_skill.discretize.base import SoftDiscretizer
from taskgrasp_skill.exceptions import (
    DimensionError,
    InvalidInputError,
    NotFittedError,
    UnknownNameError,
    check_name,
)
from taskgrasp_skill.validation import as_2d_finite

__all__ = ["TaskNetwork", "Variable", "default_discretizer"]

_SOFT_MODES = ("likelihood", "membership", "hard")


class TaskNetwork(NetworkFiles, BaseEstimator):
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

    # ------------------------------------------------------------------------------------- fit
    def fit(self, table: object, y: None = None) -> "TaskNetwork":
        """Fit the discretisers, hard-code training states (argmax memberships), learn the BN."""
        spec = self._spec()
        columns = table_columns(table, spec)
        lacking = [n for n in spec if n not in columns or columns[n] is None]
        if lacking:
            raise InvalidInputError(f"the training table lacks columns {lacking}")
        n = count_rows(columns)
        seeds = check_random_state(self.random_state).randint(0, 2**31 - 1, size=len(spec))
        discretizers: dict[str, SoftDiscretizer] = {}
        codes = np.zeros((n, len(spec)), dtype=np.int64)
        cards = []
        for j, (name, var) in enumerate(spec.items()):
            if var.kind == "discrete":
                c, missing = discrete_codes(var, columns[name])
                if missing.any():
                    raise InvalidInputError(f"training column {name!r} has missing values")
                codes[:, j] = c
                cards.append(len(var.states))
                continue
            x, missing = continuous_rows(var, columns[name])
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
        self.counts_ = count_families(self.bn_, codes, list(spec))
        target = spec[self.target]
        self.classes_ = target.states if target.kind == "discrete" else tuple(range(self.cardinalities_[self.target]))
        self._reset_caches()
        return self

    def partial_fit(self, table: object, y: None = None, sample_weight: object = None) -> "TaskNetwork":
        """Learn the parameters from more rows: their (weighted) counts join the Dirichlet counts, the structure
        and discretisers stay. The CPTs are then those of estimating from the training rows and these at once.

        Rows are coded as training rows are (argmax memberships of the fitted discretisers); every variable,
        the target too, must be given in every row. `sample_weight`: one non-negative weight per row (a row of
        weight w counts as w rows).

        Raises:
            NotFittedError: not fitted yet.
            InvalidInputError: a column or value missing, or the network has no counts (saved without them).
            DimensionError: a column's rows or the weights do not match.
        """
        self._check_fitted()
        if getattr(self, "counts_", None) is None:
            raise InvalidInputError("this network was saved without its counts; retrain it to learn from more rows")
        codes = self._hard_codes(table_columns(table, self.variables_))
        added = count_families(self.bn_, codes, list(self.variables_), None if sample_weight is None else
                               np.asarray(sample_weight, dtype=float).reshape(-1))
        self.counts_ = {n: self.counts_[n] + added[n] for n in self.counts_}
        set_cpts(self.bn_, cpts_from_counts(self.bn_, self.counts_, self.prior, self.ess))
        self._reset_caches()
        return self

    def _hard_codes(self, columns: Mapping[str, object]) -> np.ndarray:
        """(N, V) training states of complete rows: class indices, and the fitted discretisers' argmax states."""
        lacking = [n for n in self.variables_ if n not in columns or columns[n] is None]
        if lacking:
            raise InvalidInputError(f"the rows lack columns {lacking}")
        codes = np.zeros((count_rows(columns), len(self.variables_)), dtype=np.int64)
        for j, (name, var) in enumerate(self.variables_.items()):
            if var.kind == "discrete":
                c, missing = discrete_codes(var, columns[name])
            else:
                x, missing = continuous_rows(var, columns[name])
                c = np.argmax(self.discretizers_[name].transform(x), axis=1)
            if missing.any():
                raise InvalidInputError(f"column {name!r} has missing values; every row must be complete")
            codes[:, j] = c
        return codes

    def _target_codes(self, spec: Mapping[str, Variable], columns: Mapping[str, object]) -> np.ndarray:
        """The target's training states, for discretisers fitted against it (the target must be discrete)."""
        target = spec[self.target]
        if target.kind != "discrete":
            raise InvalidInputError(f"a label-aware discretiser needs a discrete target; {self.target!r} is continuous")
        return discrete_codes(target, columns[self.target])[0]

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

    def _row_evidence(self, evidence: Mapping | None, query: str) -> dict[str, object]:
        """One observation as int states and likelihood vectors; a value on the query is refused."""
        self._check_fitted()
        if evidence is None:
            return {}
        if not isinstance(evidence, Mapping):
            raise InvalidInputError(f"evidence must be a mapping name -> value; got {type(evidence).__name__}")
        out: dict[str, object] = {}
        for name, value in evidence.items():
            check_name("variable", name, self.variables_)
            if value is None:
                continue
            if name == query:
                raise InvalidInputError(
                    f"evidence on the queried variable {query!r} ({reprlib.repr(value)}): p({query} | evidence) "
                    f"cannot be conditioned on {query} itself; leave it out or pass None"
                )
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
        columns = table_columns(table, self.variables_)
        columns.pop(query, None)  # the queried variable's own column is ignored
        n = count_rows(columns) if any(c is not None for c in columns.values()) else None
        out: dict[str, np.ndarray | None] = {}
        for name, column in columns.items():
            if column is None:
                out[name] = None
                continue
            var = self.variables_[name]
            k = self.cardinalities_[name]
            if var.kind == "discrete":
                codes, missing = discrete_codes(var, column)
                if not missing.any():
                    out[name] = codes
                    continue
                lik = np.eye(k)[codes]
            else:
                rows, missing = continuous_rows(var, column)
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

    def _batch(self, var: str, observed: tuple[str, ...]) -> BatchPosterior:
        """The batch engine of one query variable and evidence pattern, built once."""
        key = (var, observed)
        if key not in self._batches:
            self._batches[key] = BatchPosterior(self.bn_, var, observed)
        return self._batches[key]

    def posterior(self, var: str, evidence: Mapping | None = None) -> np.ndarray:
        """p(var | evidence) over var's states for one observation.

        Answered by the batch path on one row, whose fixed elimination order gives the same bits on
        every load of a network (pyAgrum's junction tree may not).

        Args:
            var: the queried variable.
            evidence: name -> value (a state of a discrete variable, a point of a continuous one) or None
                (unobserved). The queried variable itself must be left out or None.

        Returns:
            The distribution over var's states, shape (k,).

        Raises:
            UnknownNameError: an unknown variable or state.
            InvalidInputError: evidence on `var`, or a value of the wrong type or shape.
            ZeroProbabilityError: the evidence is impossible under the network.
        """
        self._check_fitted()
        check_name("variable", var, self.variables_)
        ev = self._row_evidence(evidence, var)
        try:
            batch = self._batch(var, tuple(sorted(ev)))
        except InvalidInputError:  # eliminating this pattern needs too large a factor: pyAgrum's junction tree copes
            return self._inference().posterior(var, ev)
        return batch.one(ev)

    def posteriors(self, var: str, table: object) -> np.ndarray:
        """p(var | row) for every row of a table, shape (N, k), by the vectorised batch path."""
        self._check_fitted()
        check_name("variable", var, self.variables_)
        evidence, n = self._table_evidence(table, var)
        if n is None:
            raise DimensionError("the table has no columns besides the queried variable; cannot count rows")
        return self._batch(var, tuple(sorted(evidence)))(evidence, n_rows=n)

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
                codes, missing = discrete_codes(var, [value] if shared else list(value))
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
