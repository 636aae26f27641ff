"""Exact inference in a discrete Bayesian network: hard, soft (likelihood) and partial evidence.

Evidence is a mapping from variable name to one of
  * an int state index (or a state label string): hard evidence, X = k;
  * a length-k non-negative vector L: virtual (likelihood) evidence, p(X = k | e) ∝ L_k p(X = k | rest);
  * None (or the name left out): the variable is not observed (partial evidence).

Soft evidence from a soft discretiser. For a continuous observation y the correct virtual evidence
on its state variable K is the likelihood L_k = p(y | k) = exp(log_density(y))_k, because the
network already carries the prior p(k). The memberships p(k | y) = lambda_k p(y | k) / p(y) contain
the mixture weights lambda_k, an estimate of that same prior: passing them as virtual evidence
counts the prior twice. `likelihood_from_log_density` and `likelihood_from_memberships` (which
divides by lambda_k) turn either output of a discretiser into the correct likelihood.

Single queries go through pyAgrum's LazyPropagation (junction tree, eq. 3 factorisation);
`BatchPosterior` answers many queries that share one evidence pattern in vectorised numpy.
"""

from __future__ import annotations

import functools
import math

from collections.abc import Collection, Iterable, Mapping, Sequence

import numpy as np
import pyagrum as gum

from taskgrasp_skill.exceptions import (
    DimensionError,
    InvalidInputError,
    NonFiniteError,
    UnknownNameError,
)

__all__ = [
    "BatchPosterior",
    "Inference",
    "likelihood_from_log_density",
    "likelihood_from_memberships",
    "posterior",
    "validate_evidence",
]

Evidence = Mapping[str, object]


def likelihood_from_log_density(log_density: np.ndarray) -> np.ndarray:
    """Virtual evidence p(y | k) from log p(y | k), rescaled per row so its largest entry is 1."""
    ld = np.asarray(log_density, dtype=np.float64)
    if np.any(np.isnan(ld)) or np.any(ld == np.inf):
        raise NonFiniteError("log densities hold NaN or +inf")
    top = np.max(ld, axis=-1, keepdims=True)
    if np.any(top == -np.inf):
        raise InvalidInputError("an observation has zero density under every state")
    # A per-row constant does not change the posterior; subtracting the max avoids underflow.
    return np.exp(ld - top)


def likelihood_from_memberships(memberships: np.ndarray, prior: np.ndarray) -> np.ndarray:
    """Virtual evidence p(y | k) ∝ p(k | y) / lambda_k from memberships and the mixture weights."""
    p = np.asarray(memberships, dtype=np.float64)
    lam = np.asarray(prior, dtype=np.float64)
    if lam.ndim != 1 or p.shape[-1] != lam.shape[0]:
        raise DimensionError(f"prior has shape {lam.shape}; expected ({p.shape[-1]},)")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(lam))):
        raise NonFiniteError("memberships or prior hold NaN or infinite values")
    if np.any(lam <= 0) or np.any(p < 0):
        raise InvalidInputError("prior must be positive and memberships non-negative")
    lik = p / lam
    return lik / lik.max(axis=-1, keepdims=True)


def _cards(bn: gum.BayesNet) -> dict[str, int]:
    """Variable name -> domain size."""
    return {bn.variable(i).name(): bn.variable(i).domainSize() for i in bn.nodes()}


def _check_variable(bn_names: Collection[str], name: object) -> str:
    """Raise UnknownNameError unless `name` is a variable of the network."""
    if name not in bn_names:
        raise UnknownNameError("variable", name, bn_names)
    return name  # type: ignore[return-value]


def _domains(bn: gum.BayesNet) -> dict[str, tuple[int, tuple[str, ...]]]:
    """Variable name -> (domain size, state labels), read once (each pyAgrum call costs ~1 us)."""
    out = {}
    for i in bn.nodes():
        var = bn.variable(i)
        out[var.name()] = (var.domainSize(), tuple(var.labels()))
    return out


def _hard_state(name: str, value: object, k: int, labels: tuple[str, ...]) -> int:
    """A hard observation as a plain int state index (pyAgrum rejects numpy integers)."""
    if isinstance(value, str):
        if value not in labels:
            raise UnknownNameError(f"state of {name}", value, labels)
        return labels.index(value)
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)):
        raise InvalidInputError(
            f"hard evidence on {name!r} must be an int state index or label; got {type(value).__name__}"
        )
    if not 0 <= value < k:
        raise UnknownNameError(f"state of {name}", int(value), range(k))
    return int(value)


def _soft_vector(name: str, value: object, k: int) -> list[float]:
    """A likelihood vector as a list of floats, checked for shape, sign and finiteness."""
    # fast path in plain Python for the common case (a float64 vector or a list of floats): numpy's
    # per-call overhead on 5-15 entries was half the cost of a query; anything else, and every error,
    # goes through the checks below, which name what is wrong
    vals = None
    if type(value) is np.ndarray and value.ndim == 1 and value.dtype == np.float64:
        vals = value.tolist()
    elif type(value) is list and all(type(x) is float for x in value):
        vals = value
    if vals is not None and len(vals) == k:
        top = max(vals)
        if sum(vals) < math.inf and top > 0.0 and min(vals) >= 0.0:  # the sum is NaN or inf if any entry is
            return [x / top for x in vals]
    try:
        vec = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"soft evidence on {name!r} must be numeric: {exc}") from exc
    if vec.shape != (k,):
        raise DimensionError(f"soft evidence on {name!r} has shape {vec.shape}; expected ({k},)")
    if not np.all(np.isfinite(vec)):
        raise NonFiniteError(f"soft evidence on {name!r} holds NaN or infinite values")
    top = vec.max()
    if top <= 0 or vec.min() < 0:
        raise InvalidInputError(f"soft evidence on {name!r} must be non-negative and not all zero")
    return (vec / top).tolist()


def _validate(
    domains: Mapping[str, tuple[int, tuple[str, ...]]], evidence: Evidence | None
) -> dict[str, int | list[float]]:
    """Evidence checked against the domains, as pyAgrum wants it (ints, lists), Nones dropped."""
    if evidence is None:
        return {}
    if not isinstance(evidence, Mapping):
        raise InvalidInputError(f"evidence must be a mapping name -> value; got {type(evidence).__name__}")
    out: dict[str, int | list[float]] = {}
    for name, value in evidence.items():
        if name not in domains:
            raise UnknownNameError("variable", name, domains)
        if value is None:
            continue
        k, labels = domains[name]
        if type(value) is int and 0 <= value < k:
            out[name] = value
        elif isinstance(value, (str, int, np.integer, bool, np.bool_)) or np.ndim(value) == 0:
            out[name] = _hard_state(name, value, k, labels)
        else:
            out[name] = _soft_vector(name, value, k)
    return out


def validate_evidence(bn: gum.BayesNet, evidence: Evidence | None) -> dict[str, int | list[float]]:
    """Check evidence against `bn`; return it as pyAgrum wants it (ints, lists), Nones dropped."""
    return _validate(_domains(bn), evidence)


def _finite_distribution(p: np.ndarray, what: str) -> np.ndarray:
    """Guard: a returned distribution is finite and normalised, never NaN."""
    total = float(p.sum())
    if not 0.0 < total < math.inf or (p < 0).any():  # entries >= 0, so a finite sum means all are finite
        raise InvalidInputError(f"the evidence has zero probability under the network ({what})")
    return p / total


class Inference:
    """Exact junction-tree inference (pyAgrum Shafer-Shenoy) on one network, reusing one engine.

    The engine computes only the posterior asked for (one target at a time): about 1.7x faster than
    LazyPropagation with every node a target, and Shafer-Shenoy is ~15 us ahead of LazyPropagation once
    there is one target (measured on the goal-inference networks, same posteriors to 1e-15).
    pyAgrum engines do not pickle: build one per process (the BayesNet itself pickles).
    """

    def __init__(self, bn: gum.BayesNet):
        self.bn = bn
        self._domains = _domains(bn)
        self._engine = gum.ShaferShenoyInference(bn)
        self._engine.setNumberOfThreads(1)
        self._engine.eraseAllTargets()
        self._target: str | None = None
        self._last: dict[str, int | list[float]] | None = None

    def _set_target(self, target: str) -> None:
        if self._target != target:
            self._engine.eraseAllTargets()
            self._engine.addTarget(target)
            self._target = target

    def _run(self, evidence: Evidence | None) -> gum.ShaferShenoyInference:
        ev = _validate(self._domains, evidence)
        engine = self._engine
        try:
            last = self._last
            self._last = None
            # Same variables, same hard/soft kinds as the previous query: change the values in
            # place, which lets pyAgrum keep its junction tree (about 2x faster). pyAgrum 3.3.1
            # raises NotFound when a soft evidence it pruned (cut off by hard evidence) is
            # changed (in chgEvidence with LazyPropagation, in makeInference with Shafer-Shenoy):
            # then start from scratch with setEvidence.
            if last is not None and last.keys() == ev.keys() and all(
                isinstance(v, int) == isinstance(last[n], int) for n, v in ev.items()
            ):
                try:
                    for name, value in ev.items():
                        if value != last[name]:
                            engine.chgEvidence(name, value)
                    engine.makeInference()
                except gum.NotFound:
                    engine.setEvidence(ev)
                    engine.makeInference()
            else:
                engine.setEvidence(ev)
                engine.makeInference()
            self._last = ev
        except gum.GumException as exc:
            raise InvalidInputError(f"pyAgrum rejected the evidence {ev}: {exc}") from exc
        return engine

    def posterior(self, target: str, evidence: Evidence | None = None) -> np.ndarray:
        """p(target | evidence) as an array over the target's states."""
        _check_variable(self._domains, target)
        self._set_target(target)
        engine = self._run(evidence)
        try:
            p = engine.posterior(target).toarray()
        except gum.GumException as exc:  # e.g. IncompatibleEvidence: p(evidence) = 0
            raise InvalidInputError(f"the evidence has zero probability under the network: {exc}") from exc
        return _finite_distribution(p, target)

    def joint(self, targets: Sequence[str], evidence: Evidence | None = None) -> np.ndarray:
        """p(targets | evidence) as an array with one axis per target, in the order given."""
        targets = list(targets)
        for t in targets:
            _check_variable(self._domains, t)
        if len(set(targets)) != len(targets) or not targets:
            raise InvalidInputError(f"targets must be distinct and non-empty; got {targets}")
        if len(targets) == 1:
            return self.posterior(targets[0], evidence)
        engine = gum.LazyPropagation(self.bn)  # a joint target would persist in the shared engine
        engine.setNumberOfThreads(1)
        try:
            engine.setEvidence(_validate(self._domains, evidence))
            engine.addJointTarget(set(targets))
            engine.makeInference()
            tensor = engine.jointPosterior(set(targets))
        except gum.GumException as exc:
            raise InvalidInputError(f"pyAgrum could not answer the joint query: {exc}") from exc
        axes = list(reversed(tensor.names))  # pyAgrum's toarray() axes are its names reversed
        arr = np.transpose(tensor.toarray(), [axes.index(t) for t in targets])
        return _finite_distribution(arr.astype(np.float64), ", ".join(targets))

    def evidence_probability(self, evidence: Evidence | None = None) -> float:
        """p(evidence) (for soft evidence: the expected likelihood, up to its scale)."""
        return float(self._run(evidence).evidenceProbability())

    def mpe(self, evidence: Evidence | None = None) -> dict[str, int]:
        """The most probable joint assignment of all unobserved variables given the evidence."""
        engine = gum.LazyPropagation(self.bn)  # Shafer-Shenoy offers no MPE
        engine.setNumberOfThreads(1)
        try:
            engine.setEvidence(_validate(self._domains, evidence))
            inst = engine.mpe()
        except gum.GumException as exc:
            raise InvalidInputError(f"pyAgrum could not answer the MPE query: {exc}") from exc
        return {inst.variable(i).name(): int(inst.val(i)) for i in range(inst.nbrDim())}


def posterior(bn: gum.BayesNet, target: str, evidence: Evidence | None = None) -> np.ndarray:
    """p(target | evidence) by exact inference (builds a throwaway engine; reuse `Inference` in loops)."""
    return Inference(bn).posterior(target, evidence)


class _Factor:
    """A table over named variables; axes in the order of `names`."""

    __slots__ = ("names", "table")

    def __init__(self, names: tuple[str, ...], table: np.ndarray):
        self.names = names
        self.table = table


def _cpt_factor(bn: gum.BayesNet, name: str) -> _Factor:
    """The CPT of `name` as a factor (pyAgrum's array axes are its variable names reversed)."""
    cpt = bn.cpt(name)
    return _Factor(tuple(reversed(cpt.names)), cpt.toarray().astype(np.float64))


def _multiply_sum(factors: Iterable[_Factor], keep: Sequence[str], ids: dict[str, int]) -> _Factor:
    """Product of factors summed down to the variables `keep` (one einsum)."""
    operands: list[object] = []
    for f in factors:
        operands += [f.table, [ids[n] for n in f.names]]
    table = _einsum(*operands, [ids[n] for n in keep])
    return _Factor(tuple(keep), table)


def _einsum(*operands_and_output: object) -> np.ndarray:
    """np.einsum(op0, sub0, op1, sub1, ..., out) along a path of pairwise contractions (`_pairwise_path`)."""
    *pairs, output = operands_and_output
    if len(pairs) == 2:  # one operand: nothing to pair (and numpy's path-driven einsum would skip its sums)
        return np.einsum(*pairs, output)
    subs = tuple(tuple(s) for s in pairs[1::2])
    sizes: dict[int, int] = {}
    for a, sub in zip(pairs[0::2], subs):
        sizes.update(zip(sub, np.shape(a)))
    return np.einsum(*pairs, output, optimize=list(_pairwise_path(subs, tuple(output), tuple(sorted(sizes.items())))))


@functools.lru_cache(maxsize=1024)
def _pairwise_path(subs: tuple[tuple[int, ...], ...], output: tuple[int, ...],
                   sizes: tuple[tuple[int, int], ...]) -> tuple:
    """An einsum path of pairwise steps, each the pair whose contraction shrinks the operands most (result's
    size less the two inputs', ties to fewer multiply-adds); cached, since a network's queries repeat shapes.

    Written here because numpy's greedy path stops pairing once every pair would grow an intermediate and
    contracts the rest in one nested loop over all their indices: on the shipped robot networks' batched
    p(o, a, c, T = 1) over 400 rows that took 0.5-1,660 ms a query, these paths 0.4-1.3 ms (the slowest case,
    the Armar-like hand's handover network, is one its likelihood factors make, sharing only the row axis).
    """
    dim = dict(sizes)
    size = lambda idx: math.prod(dim[x] for x in idx)  # noqa: E731
    live, out = [frozenset(s) for s in subs], frozenset(output)
    path: list[tuple[int, int]] = []
    while len(live) > 1:
        best = None
        for i in range(len(live)):
            for j in range(i + 1, len(live)):
                union = live[i] | live[j]
                rest = [s for k, s in enumerate(live) if k != i and k != j]
                result = frozenset(x for x in union if x in out or any(x in s for s in rest))
                key = (size(result) - size(live[i]) - size(live[j]), size(union))
                if best is None or key < best[0]:
                    best = (key, i, j, result)
        _, i, j, result = best
        path.append((i, j))
        live = [s for k, s in enumerate(live) if k not in (i, j)] + [result]
    return ("einsum_path", *path)


def _ancestors(bn: gum.BayesNet, names: Iterable[str]) -> set[str]:
    """`names` and all their ancestors: the variables that do not sum out to one given evidence on `names`."""
    out: set[str] = set()
    stack = list(names)
    while stack:
        n = stack.pop()
        if n not in out:
            out.add(n)
            stack.extend(bn.variable(p).name() for p in bn.parents(n))
    return out


def evidence_probabilities(bn: gum.BayesNet, likelihoods: Mapping[str, np.ndarray]) -> np.ndarray:
    """p(evidence) of many rows at once: `likelihoods` maps observed variables to (N, k) likelihoods (one-hot
    rows for hard states), and row n gets sum_x prod_v P(x_v | pa) prod_e L_e[n, x_e].

    What `Inference.evidence_probability` gives one row at a time, for rows that share the observed
    variables; pyAgrum has no batch query. Variables that are no ancestor of an observed one sum out to one
    and are dropped; the rest is one einsum with a row axis.
    """
    names = tuple(bn.names())
    if not likelihoods:
        raise InvalidInputError("evidence_probabilities needs at least one observed variable")
    cards = _cards(bn)
    rows = set()
    checked: dict[str, np.ndarray] = {}
    for name, lik in likelihoods.items():
        _check_variable(names, name)
        arr = np.asarray(lik, dtype=np.float64)
        if arr.ndim != 2 or arr.shape[1] != cards[name]:
            raise DimensionError(f"likelihoods for {name!r} must have shape (N, {cards[name]}); got {arr.shape}")
        if not np.all(np.isfinite(arr)) or np.any(arr < 0):
            raise InvalidInputError(f"likelihoods for {name!r} must be finite and non-negative")
        rows.add(arr.shape[0])
        checked[name] = arr
    if len(rows) != 1:
        raise DimensionError(f"likelihoods disagree on the number of rows: {sorted(rows)}")
    relevant = _ancestors(bn, checked)
    ids = {n: i for i, n in enumerate(names)}
    batch = len(names)
    operands: list[object] = []
    for n in sorted(relevant):
        f = _cpt_factor(bn, n)
        operands += [f.table, [ids[m] for m in f.names]]
    for n, arr in checked.items():
        operands += [arr, [batch, ids[n]]]
    return _einsum(*operands, [batch])


class BatchPosterior:
    """p(target | row) for many rows sharing one evidence pattern, vectorised in numpy.

    The construction eliminates, once, every variable that is neither the target nor observed
    (barren descendants are dropped, the rest summed out by variable elimination with a
    min-size order), leaving factors over the target and the observed variables. When the
    target's Markov blanket is observed these are exactly the blanket's CPTs. A call then
    indexes the factors with the hard states of every row and contracts the soft variables'
    likelihoods with one einsum over a batch axis. No library exposes this pre-eliminated
    factor set, hence the hand-written elimination.

    `__call__` takes a mapping name -> (N,) int states (hard) | (N, k) likelihoods (soft) | None
    (unobserved in every row), or an (N, n_observed) int array of hard states in the order of
    `observed_vars`. A row whose likelihood is all ones is unobserved in that variable, which
    gives per-row partial evidence within one pattern.
    """

    def __init__(
        self,
        bn: gum.BayesNet,
        target: str,
        observed_vars: Sequence[str],
        max_factor_size: int = 50_000_000,
    ):
        names = tuple(bn.names())
        _check_variable(names, target)
        observed = tuple(observed_vars)
        for n in observed:
            _check_variable(names, n)
        if target in observed:
            raise InvalidInputError(f"the target {target!r} cannot also be observed")
        if len(set(observed)) != len(observed):
            raise InvalidInputError(f"observed variables repeat: {observed}")
        self.target = target
        self.observed_vars = observed
        self.cards = _cards(bn)
        self._ids = {n: i for i, n in enumerate(names)}

        # Variables that are not ancestors of the query or the evidence sum out to 1: drop them.
        relevant = _ancestors(bn, [target, *observed])
        factors = [_cpt_factor(bn, n) for n in sorted(relevant)]
        hidden = relevant - set(observed) - {target}
        while hidden:  # greedy min-size elimination order
            sizes = {v: self._scope_size(factors, v) for v in sorted(hidden)}
            var = min(sizes, key=sizes.get)
            if sizes[var] > max_factor_size:
                raise InvalidInputError(
                    f"eliminating {var!r} needs a factor of {sizes[var]:.0f} entries (> {max_factor_size}); "
                    "use Inference row by row for this evidence pattern"
                )
            involved = [f for f in factors if var in f.names]
            scope = sorted({m for f in involved for m in f.names} - {var}, key=self._ids.get)
            factors = [f for f in factors if var not in f.names]
            factors.append(_multiply_sum(involved, scope, self._ids))
            hidden.discard(var)
        # A constant scale per factor cancels in the normalisation; scaling to max 1 keeps
        # long products away from underflow.
        for f in factors:
            top = f.table.max()
            if top > 0:
                f.table = f.table / top
        self._factors = [f for f in factors if f.names]
        self._plans: dict[frozenset[str], list[tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]]] = {}

    def _scope_size(self, factors: Sequence[_Factor], var: str) -> float:
        """Entries of the factor that eliminating `var` would create."""
        scope = {m for f in factors if var in f.names for m in f.names} - {var}
        return float(np.prod([self.cards[m] for m in scope], dtype=np.float64))

    def _plan(self, soft: frozenset[str]) -> list[tuple[np.ndarray, tuple[str, ...], tuple[str, ...]]]:
        """Factors that matter when `soft` (soft or unobserved) variables are summed per row.

        Each factor comes transposed to (hard axes..., other axes...).
        """
        if soft not in self._plans:
            # Keep the factors connected to the target through summed variables; the others
            # are constant in the target for every row and cancel.
            keep = {i for i, f in enumerate(self._factors) if self.target in f.names}
            frontier = set(keep)
            while frontier:
                linked = {m for i in frontier for m in self._factors[i].names if m in soft}
                frontier = {
                    i for i, f in enumerate(self._factors) if i not in keep and linked & set(f.names)
                }
                keep |= frontier
            plan = []
            for i in sorted(keep):
                f = self._factors[i]
                hard = tuple(n for n in f.names if n in self.observed_vars and n not in soft)
                rest = tuple(n for n in f.names if n not in hard)
                order = [f.names.index(n) for n in hard + rest]
                plan.append((np.ascontiguousarray(np.transpose(f.table, order)), hard, rest))
            self._plans[soft] = plan
        return self._plans[soft]

    def _parse(self, evidence: object, n_rows: int | None) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray], int]:
        """Split and check evidence into hard states and soft likelihoods; return them and N."""
        if isinstance(evidence, Mapping):
            items = dict(evidence)
            for name in items:
                if name not in self.observed_vars:
                    raise UnknownNameError("observed variable", name, self.observed_vars)
            missing = [n for n in self.observed_vars if n not in items]
            if missing:
                raise InvalidInputError(f"evidence lacks observed variables {missing} (pass None if unobserved)")
        else:
            arr = np.asarray(evidence)
            if arr.ndim != 2 or arr.shape[1] != len(self.observed_vars):
                raise DimensionError(
                    f"hard evidence must have shape (N, {len(self.observed_vars)}); got {arr.shape}"
                )
            items = {n: arr[:, j] for j, n in enumerate(self.observed_vars)}
        hard: dict[str, np.ndarray] = {}
        soft: dict[str, np.ndarray] = {}
        for name, value in items.items():
            if value is None:
                continue
            k = self.cards[name]
            arr = np.asarray(value)
            if arr.ndim == 1:
                if arr.dtype.kind not in "iu":
                    if arr.dtype.kind == "f" and not np.all(np.isfinite(arr)):
                        raise NonFiniteError(f"hard evidence on {name!r} holds NaN or infinite values")
                    if arr.dtype.kind != "f" or np.any(arr != np.round(arr)):
                        raise InvalidInputError(f"hard evidence on {name!r} must be integer states")
                arr = arr.astype(np.intp)
                if arr.size and (arr.min() < 0 or arr.max() >= k):
                    bad = arr[(arr < 0) | (arr >= k)][0]
                    raise UnknownNameError(f"state of {name}", int(bad), range(k))
                hard[name] = arr
            elif arr.ndim == 2:
                if arr.shape[1] != k:
                    raise DimensionError(f"likelihoods for {name!r} have {arr.shape[1]} columns; expected {k}")
                arr = arr.astype(np.float64)
                if not np.all(np.isfinite(arr)):
                    raise NonFiniteError(f"likelihoods for {name!r} hold NaN or infinite values")
                if np.any(arr < 0):
                    raise InvalidInputError(f"likelihoods for {name!r} hold negative values")
                top = arr.max(axis=1, keepdims=True)
                if np.any(top <= 0):
                    row = int(np.argmax(top[:, 0] <= 0))
                    raise InvalidInputError(f"likelihoods for {name!r} are all zero in row {row}")
                soft[name] = arr / top
            else:
                raise DimensionError(f"evidence on {name!r} must be (N,) states or (N, {k}) likelihoods")
        sizes = {v.shape[0] for v in (*hard.values(), *soft.values())}
        if n_rows is not None:
            sizes.add(int(n_rows))
        if len(sizes) != 1:
            raise DimensionError(
                "evidence arrays disagree on the number of rows" if sizes else "no evidence: pass n_rows"
            )
        return hard, soft, sizes.pop()

    def __call__(self, evidence: object, n_rows: int | None = None) -> np.ndarray:
        """p(target | row) for every row, shape (N, k_target), rows summing to one."""
        hard, soft, n = self._parse(evidence, n_rows)
        ids = self._ids
        batch = len(ids)  # an einsum index no variable uses
        k_t = self.cards[self.target]
        # Soft and unobserved variables are summed; einsum sums every index absent from the output.
        summed = frozenset(n for n in self.observed_vars if n not in hard)
        operands: list[object] = []
        batched, simple = False, True  # simple: every operand is (N, k_T) or (k_T,): a plain product
        for table, hard_names, rest in self._plan(summed):
            if hard_names:
                operands += [table[tuple(hard[h] for h in hard_names)], [batch, *(ids[r] for r in rest)]]
                batched = True
            else:
                operands += [table, [ids[r] for r in rest]]
            simple &= rest == (self.target,)
        for name, lik in soft.items():
            operands += [lik, [batch, ids[name]]]
            batched, simple = True, False
        if simple:
            out = np.ones((n, k_t))
            for sub in operands[0::2]:
                out *= sub
        else:
            out_sub = [batch, ids[self.target]] if batched else [ids[self.target]]
            out = _einsum(*operands, out_sub)
            out = np.broadcast_to(out, (n, k_t)).copy()
        total = out.sum(axis=1, keepdims=True)
        bad = ~(np.isfinite(total[:, 0]) & (total[:, 0] > 0))
        if np.any(bad):
            raise InvalidInputError(f"row {int(np.argmax(bad))} has zero probability under the network")
        return out / total
