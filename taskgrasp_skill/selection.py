"""Feature selection of Algorithm VI.1: HITON-MB on discretised data, then a backward SVM wrapper.

HITON (Aliferis, Tsamardinos, Statnikov 2003) induces the Markov blanket of the task variable
with conditional-independence tests; a support vector machine then removes blanket members
greedily while the cross-validated accuracy does not drop. Every column of the data is one
variable: a multivariate feature discretised into one state variable (npos, dir, ...) is a
single column, so the selection keeps or drops the whole group.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import combinations

import numpy as np
from scipy.stats import chi2
from sklearn.base import clone
from sklearn.model_selection import StratifiedKFold, cross_val_score
from sklearn.svm import LinearSVC

from taskgrasp_skill.bn.learn import as_codes
from taskgrasp_skill.exceptions import InvalidInputError, UnknownNameError

__all__ = ["CITest", "g2_test", "hiton_mb", "hiton_pc", "select_features", "svm_backward"]


def g2_test(
    codes: np.ndarray, x: int, y: int, z: Sequence[int] = (), cardinalities: Sequence[int] | None = None
) -> tuple[float, int, float]:
    """G^2 test of X ⊥ Y | Z on integer codes: (statistic, degrees of freedom, p-value).

    G^2 = 2 sum O ln(O / E), E = N_xz N_yz / N_z, summed over the strata of Z that occur. The
    degrees of freedom get the usual zero-cell correction: per stratum (r_z - 1)(c_z - 1) with
    r_z, c_z the numbers of X and Y values seen in it. With 0 degrees of freedom p = 1.
    """
    codes = np.asarray(codes)
    cards = codes.max(axis=0) + 1 if cardinalities is None else np.asarray(cardinalities)
    rx, ry = int(cards[x]), int(cards[y])
    if len(z):
        # Only the strata that occur: compress the joint Z configuration to 0..q-1.
        zcode = np.ravel_multi_index(tuple(codes[:, j] for j in z), tuple(int(cards[j]) for j in z))
        _, zcode = np.unique(zcode, return_inverse=True)
        q = int(zcode.max()) + 1
    else:
        zcode, q = np.zeros(codes.shape[0], dtype=np.int64), 1
    counts = np.bincount((zcode * rx + codes[:, x]) * ry + codes[:, y], minlength=q * rx * ry)
    counts = counts.reshape(q, rx, ry).astype(np.float64)
    n_xz = counts.sum(axis=2, keepdims=True)
    n_yz = counts.sum(axis=1, keepdims=True)
    n_z = n_xz.sum(axis=1, keepdims=True)
    expected = n_xz * n_yz / n_z
    nz = counts > 0
    stat = float(2.0 * np.sum(counts[nz] * np.log(counts[nz] / expected[nz])))
    rows = (n_xz[:, :, 0] > 0).sum(axis=1)
    cols = (n_yz[:, 0, :] > 0).sum(axis=1)
    dof = int(np.sum(np.maximum(rows - 1, 0) * np.maximum(cols - 1, 0)))
    pval = float(chi2.sf(max(stat, 0.0), dof)) if dof > 0 else 1.0
    return max(stat, 0.0), dof, pval


class CITest:
    """Cached G^2 independence decisions on one integer data set.

    A test with fewer than `min_samples_per_dof` rows per degree of freedom is not trusted and
    the pair counts as dependent (the conservative rule of Tsamardinos et al.'s MMHC, 2006).
    """

    def __init__(
        self,
        codes: np.ndarray,
        cardinalities: Sequence[int],
        alpha: float = 0.05,
        min_samples_per_dof: float = 5.0,
    ):
        if not 0 < alpha < 1:
            raise InvalidInputError(f"alpha must be in (0, 1); got {alpha}")
        self.codes = np.asarray(codes, dtype=np.int64)
        self.cards = np.asarray(cardinalities, dtype=np.int64)
        self.alpha = float(alpha)
        self.min_samples_per_dof = float(min_samples_per_dof)
        self._cache: dict[tuple[int, int, frozenset[int]], float] = {}
        self.n_tests = 0

    def pvalue(self, x: int, y: int, z: Sequence[int] = ()) -> float:
        """p-value of X ⊥ Y | Z (0 when the test is unreliable: assume dependence)."""
        key = (min(x, y), max(x, y), frozenset(z))
        if key not in self._cache:
            self.n_tests += 1
            _, dof, p = g2_test(self.codes, x, y, sorted(z), self.cards)
            if dof > 0 and self.codes.shape[0] < self.min_samples_per_dof * dof:
                p = 0.0
            self._cache[key] = p
        return self._cache[key]

    def independent(self, x: int, y: int, z: Sequence[int] = ()) -> bool:
        """True when the test accepts X ⊥ Y | Z at level alpha."""
        return self.pvalue(x, y, z) > self.alpha


def _separating_set(test: CITest, x: int, t: int, pool: Sequence[int], max_k: int) -> tuple[int, ...] | None:
    """A subset S of `pool` with |S| <= max_k and X ⊥ T | S, or None."""
    pool = [p for p in pool if p != x]
    for k in range(min(max_k, len(pool)) + 1):
        for s in combinations(pool, k):
            if test.independent(x, t, s):
                return s
    return None


def _hiton_pc(test: CITest, t: int, n_vars: int, max_k: int) -> tuple[list[int], dict[int, tuple[int, ...]]]:
    """Interleaved HITON-PC: parents and children of column t, and a separating set for the rest."""
    sepsets: dict[int, tuple[int, ...]] = {}
    open_list = []
    for v in range(n_vars):
        if v == t:
            continue
        if test.independent(v, t):
            sepsets[v] = ()
        else:
            open_list.append(v)
    # Strongest association first (smallest p-value; ties by column order).
    open_list.sort(key=lambda v: (test.pvalue(v, t), v))
    tpc: list[int] = []
    for v in open_list:
        tpc.append(v)
        # Interleaved elimination (HITON 2003): after each admission re-check every member.
        for w in list(tpc):
            s = _separating_set(test, w, t, [u for u in tpc if u != w], max_k)
            if s is not None:
                tpc.remove(w)
                sepsets[w] = s
    return tpc, sepsets


def _prepare(data: object, target: str, names: Sequence[str] | None, cardinalities: Sequence[int] | None):
    """Codes, names, cardinalities and the target's column index."""
    codes, names, cards = as_codes(data, names, cardinalities)
    if target not in names:
        raise UnknownNameError("variable", target, names)
    return codes, names, cards, names.index(target)


def hiton_pc(
    data: object,
    target: str,
    alpha: float = 0.05,
    max_k: int = 3,
    *,
    names: Sequence[str] | None = None,
    cardinalities: Sequence[int] | None = None,
    min_samples_per_dof: float = 5.0,
) -> list[str]:
    """Parents and children of `target` by HITON-PC on integer data (a DataFrame or array + names)."""
    if int(max_k) != max_k or max_k < 0:
        raise InvalidInputError(f"max_k must be a non-negative integer; got {max_k}")
    codes, names, cards, t = _prepare(data, target, names, cardinalities)
    pc, _ = _hiton_pc(CITest(codes, cards, alpha, min_samples_per_dof), t, len(names), int(max_k))
    return [names[i] for i in sorted(pc)]


def hiton_mb(
    data: object,
    target: str,
    alpha: float = 0.05,
    max_k: int = 3,
    *,
    names: Sequence[str] | None = None,
    cardinalities: Sequence[int] | None = None,
    symmetric: bool = False,
    min_samples_per_dof: float = 5.0,
) -> list[str]:
    """Markov blanket of `target` by HITON-MB: HITON-PC plus spouses, in column order.

    A spouse Y (a child's other parent) is a member of PC(X) for some X in PC(T) that is not
    adjacent to T, but dependent on T given its separating set plus X (X is a collider), and
    still dependent given the rest of the blanket. `symmetric` keeps X in PC(T) only if T is
    also in PC(X) (the AND rule).
    """
    if int(max_k) != max_k or max_k < 0:
        raise InvalidInputError(f"max_k must be a non-negative integer; got {max_k}")
    codes, names, cards, t = _prepare(data, target, names, cardinalities)
    test = CITest(codes, cards, alpha, min_samples_per_dof)
    n_vars = len(names)
    pc, sepsets = _hiton_pc(test, t, n_vars, int(max_k))
    pcs = {x: _hiton_pc(test, x, n_vars, int(max_k))[0] for x in pc}
    if symmetric:
        pc = [x for x in pc if t in pcs[x]]
    mb = set(pc)
    for x in pc:
        for y in pcs[x]:
            if y == t or y in mb or y in pc:
                continue
            sep = sepsets.get(y, ())
            if x in sep:
                continue
            if not test.independent(y, t, tuple(sep) + (x,)):
                mb.add(y)
    # Shrink: a spouse admitted through a faint separating set (a near-unfaithful marginal
    # independence) is dropped when the rest of the blanket separates it from T.
    for y in sorted(mb - set(pc)):
        if test.independent(y, t, tuple(sorted(mb - {y}))):
            mb.discard(y)
    return [names[i] for i in sorted(mb)]


def svm_backward(
    data: object,
    target: str,
    candidates: Sequence[str],
    *,
    names: Sequence[str] | None = None,
    cardinalities: Sequence[int] | None = None,
    estimator: object | None = None,
    cv: int = 5,
    tol: float = 0.0,
    random_state: int | None = 0,
) -> list[str]:
    """Greedy backward elimination: drop the candidate whose removal keeps CV accuracy highest,
    while accuracy does not fall by more than `tol`; returns the kept candidates in order.

    Each variable enters the SVM as the one-hot block of its states (so a group is kept or
    removed whole); the default classifier is a linear SVM, scored by stratified k-fold
    accuracy. scikit-learn's SequentialFeatureSelector is not used: in backward mode it never
    scores the full set and always removes a first feature.
    """
    codes, names, cards, t = _prepare(data, target, names, cardinalities)
    index = {n: i for i, n in enumerate(names)}
    cand = list(candidates)
    for c in cand:
        if c not in index:
            raise UnknownNameError("variable", c, names)
        if c == target:
            raise InvalidInputError(f"the target {target!r} cannot be a candidate feature")
    if len(set(cand)) != len(cand):
        raise InvalidInputError(f"candidates repeat: {cand}")
    if len(cand) <= 1:
        return cand
    y = codes[:, t]
    blocks = {c: np.eye(cards[index[c]])[codes[:, index[c]]] for c in cand}
    model = LinearSVC(C=1.0, max_iter=10_000, random_state=random_state) if estimator is None else estimator
    counts = np.bincount(y)
    counts = counts[counts > 0]
    if counts.size < 2 or counts.min() < 2:
        raise InvalidInputError(f"the target {target!r} needs two classes with at least 2 rows each")
    folds = StratifiedKFold(n_splits=min(int(cv), int(counts.min())), shuffle=True, random_state=random_state)

    def score(subset: Sequence[str]) -> float:
        x = np.hstack([blocks[c] for c in subset])
        return float(np.mean(cross_val_score(clone(model), x, y, cv=folds, scoring="accuracy")))

    current, best = cand, score(cand)
    while len(current) > 1:
        trials = [(score([c for c in current if c != drop]), -k) for k, drop in enumerate(current)]
        top, neg_k = max(trials)  # best accuracy; ties go to the earliest candidate
        if top < best - tol:
            break
        current = [c for k, c in enumerate(current) if k != -neg_k]
        best = top
    return current


def select_features(
    data: object,
    target: str,
    alpha: float = 0.05,
    max_k: int = 3,
    *,
    names: Sequence[str] | None = None,
    cardinalities: Sequence[int] | None = None,
    svm: bool = True,
    cv: int = 5,
    tol: float = 0.0,
    random_state: int | None = 0,
) -> list[str]:
    """Step 1 of Algorithm VI.1: the HITON-MB blanket of `target`, pruned by the SVM wrapper."""
    mb = hiton_mb(data, target, alpha, max_k, names=names, cardinalities=cardinalities)
    if not svm:
        return mb
    return svm_backward(
        data, target, mb, names=names, cardinalities=cardinalities, cv=cv, tol=tol, random_state=random_state
    )
