"""Shared pieces of the paper's experiments: the run configuration, data sets per (hand, task), seeds, workers.

Every experiment reads the same per-(hand, task) balanced data set (Table I's N_positive * 2 rows, see
`taskgrasp_skill.database.balanced_dataset`), optionally capped to `max_rows` by a seeded, class-balanced
subsample so a full run fits its time budget. Seeds of every split and model are derived from the run's
seed and the (hand, task, trial) they belong to, so a job gives the same numbers whichever worker runs it.
"""

from __future__ import annotations

import os
import zlib
from collections.abc import Callable, Iterable, Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import pyarrow as pa

from taskgrasp_skill.database import balanced_dataset, database_hands, load_table, table_features
from taskgrasp_skill.database.schema import task_column
from taskgrasp_skill.database.storage import table_metadata
from taskgrasp_skill.baselines.task_klr import klr_matrix
from taskgrasp_skill.exceptions import InvalidInputError, check_name
from taskgrasp_skill.features import CONSTRAINT_FEATURES, TASKS
from taskgrasp_skill.hands import HAND_NAMES

__all__ = [
    "EvalConfig",
    "TaskData",
    "derive_seed",
    "klr_matrix",
    "load_hand_table",
    "partial_features",
    "resolve_hands",
    "run_jobs",
    "stratified_split",
    "task_data",
]


@dataclass(frozen=True)
class EvalConfig:
    """Settings of one `taskgrasp evaluate` run (build with `EvalConfig.make`)."""

    trials: int = 30  # M of Algorithm VI.2
    quick: bool = False
    workers: int = 2
    seed: int = 0
    hands: tuple[str, ...] | None = None  # None: every hand in the database
    tasks: tuple[str, ...] = TASKS
    holdout: float = 0.2  # Algorithm VI.2: 20% hold-out
    max_rows: int | None = 2000  # cap on a (hand, task) balanced set (the paper's largest human set: 1,992)
    min_positives: int = 15  # fewer positives: the (hand, task) is skipped (10-fold CV needs >= 10 a class)
    klr_cv: int = 10  # Algorithm VI.2: 10-fold CV inside each trial's training set
    klr_etas: tuple[float, ...] = (1e-3, 1e-2, 1e-1, 1.0)
    klr_bandwidth_factors: tuple[float, ...] = (0.5, 1.0, 2.0, 4.0)  # times sqrt(n_features)
    klr_components: int = 100  # Nystroem landmarks
    fcon_rows: int = 1992  # Fig. 12: the paper's 1,594 training + 398 test cases of human handover
    fcon_cases: int = 3
    gplvm_inducing: int = 20
    gplvm_max_iter: int = 1000
    map_lat: int = 72  # Fig. 11 lat-long grid (2.5 degree cells)
    map_lon: int = 144
    timing_queries: int = 100  # single BN queries timed for the runtime table

    @classmethod
    def make(cls, trials: int | None = None, quick: bool = False, workers: int | None = None, seed: int = 0,
             hands: Sequence[str] | None = None, **overrides: object) -> "EvalConfig":
        """The full or `quick` preset with the given overrides (trials None: 30, or 3 when quick)."""
        base = cls()
        if quick:
            # --quick: a smoke run of every experiment in a few minutes, not numbers to quote.
            base = replace(base, quick=True, trials=3, max_rows=600, fcon_rows=600, klr_etas=(1e-2, 1e-1, 1.0),
                           klr_bandwidth_factors=(0.5, 1.0, 2.0), klr_components=40, gplvm_inducing=12,
                           gplvm_max_iter=200, map_lat=45, map_lon=90, timing_queries=30)
        if trials is not None:
            base = replace(base, trials=trials)
        base = replace(base, workers=workers if workers is not None else max(1, os.cpu_count() or 1), seed=seed,
                       hands=tuple(hands) if hands is not None else None)
        if overrides:
            base = replace(base, **overrides)
        base.validate()
        return base

    def validate(self) -> None:
        """Raise InvalidInputError (or UnknownNameError) for a setting outside its range."""
        for name in ("trials", "workers", "min_positives", "klr_cv", "klr_components", "fcon_rows", "fcon_cases",
                     "gplvm_inducing", "gplvm_max_iter", "map_lat", "map_lon", "timing_queries"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
                raise InvalidInputError(f"{name} must be an integer >= 1; got {value!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, (int, np.integer)) or self.seed < 0:
            raise InvalidInputError(f"seed must be an integer >= 0; got {self.seed!r}")
        if not 0.05 <= self.holdout <= 0.5:
            raise InvalidInputError(f"holdout must be in [0.05, 0.5]; got {self.holdout!r}")
        if self.max_rows is not None and (not isinstance(self.max_rows, (int, np.integer)) or self.max_rows < 40):
            raise InvalidInputError(f"max_rows must be None or an integer >= 40; got {self.max_rows!r}")
        if self.klr_cv < 2:
            raise InvalidInputError(f"klr_cv must be at least 2; got {self.klr_cv}")
        if self.hands is not None:
            if not self.hands:
                raise InvalidInputError("hands must name at least one hand")
            for h in self.hands:
                check_name("hand", h, HAND_NAMES)
        if not self.tasks:
            raise InvalidInputError("tasks must name at least one task")
        for t in self.tasks:
            check_name("task", t, TASKS)

    def as_dict(self) -> dict:
        """The settings as plain data (for the report)."""
        return asdict(self)


@dataclass
class TaskData:
    """One (hand, task) balanced data set: features in TaskNetwork form plus the rows' identities."""

    hand: str
    task: str
    features: dict[str, np.ndarray]  # incl. T (0/1)
    grasp_ids: np.ndarray
    object_class: np.ndarray
    object_seed: np.ndarray
    object_params: list[str] = field(default_factory=list)  # JSON of each row's object instance
    object_T_palm: np.ndarray | None = None  # (N, 16) final palm poses, row-major
    n_balanced: int = 0  # rows of the balanced set before the max_rows cap

    @property
    def n(self) -> int:
        """Number of rows."""
        return int(len(self.grasp_ids))

    @property
    def n_positive(self) -> int:
        """Rows with T = 1."""
        return int(np.sum(self.features["T"]))

    def take(self, idx: np.ndarray) -> "TaskData":
        """The rows `idx`."""
        idx = np.asarray(idx)
        return TaskData(self.hand, self.task, {k: v[idx] for k, v in self.features.items()}, self.grasp_ids[idx],
                        self.object_class[idx], self.object_seed[idx], [self.object_params[i] for i in idx],
                        None if self.object_T_palm is None else self.object_T_palm[idx], self.n_balanced)


def resolve_hands(db_dir: str | os.PathLike, hands: Sequence[str] | None) -> list[str]:
    """The hands to evaluate: the requested ones (each must have a database) or every hand present."""
    folder = Path(db_dir)
    if not folder.is_dir():
        raise InvalidInputError(f"no grasp database folder at {os.fspath(db_dir)!r}")
    present = database_hands(folder)
    if hands is None:
        if not present:
            raise InvalidInputError(f"{os.fspath(db_dir)!r} holds no grasp database (no <hand>/metadata.json)")
        return present
    out = []
    for h in hands:
        check_name("hand", h, HAND_NAMES)
        if h not in present:
            raise InvalidInputError(f"the database has no {h!r} hand; it holds {present or 'none'}")
        out.append(h)
    return list(dict.fromkeys(out))


def load_hand_table(db_dir: str | os.PathLike, hand: str) -> tuple[pa.Table, dict]:
    """The stable grasps of `hand` (sorted by trial) and the database metadata."""
    table = load_table(db_dir, hand, stable_only=True)
    return table, table_metadata(table) or {}


def derive_seed(seed: int, *keys: object) -> int:
    """A 31-bit seed for the job named by `keys` (strings hashed with CRC-32), stable across processes."""
    parts = [int(seed)] + [zlib.crc32(str(k).encode()) if not isinstance(k, (int, np.integer)) else int(k)
                           for k in keys]
    return int(np.random.SeedSequence(parts).generate_state(1)[0] & 0x7FFFFFFF)


def _cap(y: np.ndarray, max_rows: int | None, seed: int) -> np.ndarray:
    """Row indices of a seeded subsample of at most max_rows with as many positives as negatives."""
    idx = np.arange(len(y))
    if max_rows is None or len(y) <= max_rows:
        return idx
    rng = np.random.default_rng(seed)
    half = max_rows // 2
    pos, neg = idx[y == 1], idx[y == 0]
    keep = np.concatenate([rng.choice(pos, min(half, len(pos)), replace=False),
                           rng.choice(neg, min(half, len(neg)), replace=False)])
    return np.sort(keep)


def task_data(table: pa.Table, hand: str, task: str, seed: int, max_rows: int | None) -> TaskData:
    """The balanced set of (hand, task), capped to max_rows (seeded and class-balanced)."""
    bal = balanced_dataset(table, hand, task, seed=derive_seed(seed, "balance", hand, task), shortfall="subsample")
    feats = table_features(bal, hand, task)
    keep = _cap(feats["T"], max_rows, derive_seed(seed, "cap", hand, task))
    poses = bal.column("object_T_palm").to_pylist()
    return TaskData(
        hand, task, {k: v[keep] for k, v in feats.items()},
        np.asarray(bal.column("grasp_id").to_pylist(), dtype=object)[keep],
        np.asarray(bal.column("object_class").to_pylist(), dtype=object)[keep],
        np.asarray(bal.column("object_seed").to_pylist(), dtype=np.int64)[keep],
        [bal.column("object_params")[int(i)].as_py() for i in keep],
        np.array([poses[int(i)] if poses[int(i)] is not None else [np.nan] * 16 for i in keep], dtype=float),
        n_balanced=int(bal.num_rows),
    )


def positives_of(table: pa.Table, task: str) -> int:
    """Stable grasps labelled with `task` (nulls count as not afforded)."""
    col = table.column(task_column(task)).to_numpy(zero_copy_only=False)
    return int(np.sum([bool(v) for v in col if v is not None]))


def stratified_split(y: np.ndarray, holdout: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Algorithm VI.2's hold-out split: (train, test) indices, `holdout` of each class in the test set."""
    from sklearn.model_selection import train_test_split

    idx = np.arange(len(y))
    train, test = train_test_split(idx, test_size=holdout, stratify=y, random_state=seed)
    return np.sort(train), np.sort(test)


def partial_features(selected: Sequence[str]) -> list[str]:
    """The selected features without the constraint (C) features: the partial observation."""
    return [f for f in selected if f not in CONSTRAINT_FEATURES]


def run_jobs(jobs: Iterable[tuple[Callable, tuple]], workers: int, progress: bool, desc: str) -> list:
    """Run fn(*args) for every job in `workers` loky processes (one BLAS thread each); results in job order."""
    from joblib import Parallel, delayed
    from tqdm import tqdm

    jobs = list(jobs)
    bar = tqdm(total=len(jobs), desc=desc, unit="job", disable=not progress)
    out: list = [None] * len(jobs)
    if workers == 1 or len(jobs) <= 1:
        for i, (fn, args) in enumerate(jobs):
            out[i] = _indexed(i, fn, args)[1]
            bar.update()
        bar.close()
        return out
    # inner_max_num_threads=1: each worker's BLAS gets one thread, so two workers never fight over two cores.
    from joblib import parallel_config

    with parallel_config(backend="loky", inner_max_num_threads=1):
        results = Parallel(n_jobs=workers, return_as="generator_unordered")(
            delayed(_indexed)(i, fn, args) for i, (fn, args) in enumerate(jobs))
        for i, res in results:
            out[i] = res
            bar.update()
    bar.close()
    return out


def _indexed(i: int, fn: Callable, args: tuple) -> tuple[int, object]:
    """(i, fn(*args)) with BLAS capped to one thread."""
    import scipy.linalg  # noqa: F401  - load every BLAS the jobs use first: threadpoolctl caps loaded ones only
    import sklearn.mixture  # noqa: F401
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1):
        return i, fn(*args)
