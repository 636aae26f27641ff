"""Generating the grasp database: fixed trial chunks run in parallel, resumable after a kill.

Trials 0..N-1 of a hand are cut into chunks of `chunk_size` consecutive indices (a multiple of
`TrialConfig.trials_per_instance`, so a chunk starts on a fresh object instance). A chunk is run by
one worker with its own TrialRunner, its stable grasps labelled by the tutor, and written atomically
as `DIR/<hand>/chunk-<first>-<last>.parquet`. Because a trial is fully determined by (hand, index,
TrialConfig), any executor and worker count gives the same rows, and a rerun after a kill only
runs the chunks whose file is missing (or failed validation): no grasp is lost or duplicated.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import importlib
import inspect
import logging
import math
import multiprocessing as mp
import os
import pickle
import signal
import time
from collections import Counter
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass, field
from pathlib import Path

from taskgrasp_skill.exceptions import (
    CorruptFileError,
    InvalidInputError,
    SimulationError,
    TaskGraspError,
    UnknownNameError,
    check_name,
)
from taskgrasp_skill.hands import HAND_NAMES
from taskgrasp_skill.trials import STATUSES, GraspRecord, TrialConfig, TrialRunner
from taskgrasp_skill.database.schema import TASK_PREFIX, check_tasks
from taskgrasp_skill.database.storage import (
    METADATA_FILE,
    build_metadata,
    chunk_name,
    hand_dir,
    list_chunks,
    metadata_differences,
    read_chunk,
    read_metadata,
    resolve_chunks,
    write_chunk,
    write_metadata,
)

__all__ = [
    "DEFAULT_CHUNK_INSTANCES",
    "DEFAULT_TRIALS",
    "EXECUTORS",
    "DatabaseBusyError",
    "DatabaseMismatchError",
    "GenerateReport",
    "HandReport",
    "LabelOverride",
    "generate",
    "read_label_file",
    "resolve_tutor",
]

log = logging.getLogger("taskgrasp_skill.database")

# The fewest whole chunks that reach the paper's Table I sizes (4,760 / 6,767 / 7,865 stable labelled grasps)
# with >= 100 positives per task: 4,803 / 6,787 / 8,029 at the default config. Trials are fixed by their
# index, so a smaller count is a prefix of a larger one.
DEFAULT_TRIALS = {"human": 15000, "armar": 18100, "sdh": 11000}
DEFAULT_CHUNK_INSTANCES = 4  # chunk = 4 object instances (100 trials, ~5 s of work at the default config)
EXECUTORS = ("process", "ray")
LOCK_FILE = ".lock"


class DatabaseMismatchError(InvalidInputError):
    """An existing database was made with other settings (config, tutor, package or schema version)."""


class DatabaseBusyError(TaskGraspError, RuntimeError):
    """Another process is generating into the same hand folder."""


# --------------------------------------------------------------------------------------- tutors
def check_tutor(tutor: object) -> tuple[str, ...]:
    """Validate the tutor interface (callable, `tasks`, `to_dict()`); returns its tasks."""
    if not callable(tutor):
        raise InvalidInputError(f"the tutor must be callable(record) -> dict; got {type(tutor).__name__}")
    if not hasattr(tutor, "tasks"):
        raise InvalidInputError(f"the tutor {type(tutor).__name__} has no `tasks` attribute")
    if not callable(getattr(tutor, "to_dict", None)):
        raise InvalidInputError(f"the tutor {type(tutor).__name__} has no to_dict() for the metadata")
    d = tutor.to_dict()
    if not isinstance(d, dict):
        raise InvalidInputError(f"tutor.to_dict() must return a dict; got {type(d).__name__}")
    return check_tasks(tutor.tasks)


def resolve_tutor(spec: object = None, seed: int = 0) -> object:
    """A tutor from None (the default tutor), a tutor object, or 'module:callable' (a tutor or a factory).

    A factory (a class, or a callable without `tasks`) is called with `seed=seed` if it takes a `seed`
    argument, else with no arguments.
    """
    if spec is None:
        from taskgrasp_skill.tutor import default_tutor

        tutor = default_tutor(seed=seed)
    elif isinstance(spec, str):
        module, sep, attr = spec.partition(":")
        if not sep or not module or not attr:
            raise InvalidInputError(f"tutor {spec!r} must be written module:callable")
        try:
            obj = importlib.import_module(module)
        except ImportError as exc:
            raise InvalidInputError(f"cannot import the tutor module {module!r}: {exc}") from exc
        for part in attr.split("."):
            if not hasattr(obj, part):
                raise UnknownNameError(f"attribute of {module}", part, [n for n in dir(obj) if not n.startswith("_")])
            obj = getattr(obj, part)
        if isinstance(obj, type) or not hasattr(obj, "tasks"):
            try:
                takes_seed = "seed" in inspect.signature(obj).parameters
            except (TypeError, ValueError):
                takes_seed = False
            obj = obj(seed=seed) if takes_seed else obj()
        tutor = obj
    else:
        tutor = spec
    check_tutor(tutor)
    return tutor


def _as_bool(value: object, where: str) -> bool | None:
    """A label cell: bool, 0/1, true/false, yes/no; empty or NaN is None (keep the tutor's label)."""
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return None
    if isinstance(value, str):
        v = value.strip().lower()
        if v == "":
            return None
        if v in ("1", "true", "yes", "y", "t"):
            return True
        if v in ("0", "false", "no", "n", "f"):
            return False
    elif isinstance(value, (bool, int, float)) or hasattr(value, "item"):
        v = value.item() if hasattr(value, "item") else value
        if v in (0, 1):
            return bool(v)
    raise CorruptFileError(f"{where}: {value!r} is not a label (use 1/0, true/false or leave it empty)")


def read_label_file(path: str | os.PathLike, tasks: Sequence[str]) -> dict[str, dict[str, bool]]:
    """Labels of a CSV or Parquet file: {grasp_id: {task: bool}}, empty cells left out.

    Format: a `grasp_id` column ("<hand>-<trial:08d>", as in the database) and one column per task,
    named `<task>` or `task_<task>` (any subset of the tutor's tasks); cells 1/0, true/false, yes/no,
    or empty to keep the tutor's label for that grasp and task.
    """
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise InvalidInputError(f"labels file {path} does not exist")
    suffix = path.suffix.lower()
    try:
        if suffix == ".csv":
            df = pd.read_csv(path, dtype=str, keep_default_na=False)
        elif suffix in (".parquet", ".pq"):
            df = pd.read_parquet(path)
        else:
            raise InvalidInputError(f"labels file {path}: use a .csv or .parquet file")
    except InvalidInputError:
        raise
    except Exception as exc:  # pandas and pyarrow raise many kinds for unreadable files
        raise CorruptFileError(f"{path}: not a readable labels file ({exc})") from exc
    if "grasp_id" not in df.columns:
        raise CorruptFileError(f"{path}: no grasp_id column (columns: {list(df.columns)})")
    columns = {}
    for c in df.columns:
        if c == "grasp_id":
            continue
        task = c[len(TASK_PREFIX):] if str(c).startswith(TASK_PREFIX) else str(c)
        check_name(f"task column of {path.name}", task, tasks)
        if task in columns.values():
            raise CorruptFileError(f"{path}: two columns label task {task!r}")
        columns[c] = task
    ids = [str(g) for g in df["grasp_id"]]
    dup = [g for g, n in Counter(ids).items() if n > 1]
    if dup:
        raise CorruptFileError(f"{path}: grasp_id {dup[0]!r} appears {Counter(ids)[dup[0]]} times")
    out: dict[str, dict[str, bool]] = {}
    for i, gid in enumerate(ids):
        row = {}
        for c, task in columns.items():
            v = _as_bool(df[c].iloc[i], f"{path}, row {i + 2}, column {c!r}")
            if v is not None:
                row[task] = v
        if row:
            out[gid] = row
    return out


class LabelOverride:
    """A tutor whose labels are replaced, grasp by grasp and task by task, by those of a labels file."""

    def __init__(self, tutor: object, path: str | os.PathLike):
        self.tutor = tutor
        self.labels = read_label_file(path, check_tutor(tutor))
        self.file = Path(path).name  # only the name: no machine paths in the metadata
        self.sha256 = hashlib.sha256(Path(path).read_bytes()).hexdigest()

    @property
    def tasks(self) -> tuple[str, ...]:
        """The wrapped tutor's tasks."""
        return tuple(self.tutor.tasks)

    def __call__(self, record: GraspRecord) -> dict[str, bool]:
        """The tutor's labels with the file's entries for this grasp on top."""
        out = dict(self.tutor(record))
        out.update(self.labels.get(record.grasp_id, {}))
        return out

    def to_dict(self) -> dict:
        """The wrapped tutor's description plus the labels file's name and checksum."""
        return {"kind": "label_override", "base": self.tutor.to_dict(), "labels_file": self.file,
                "labels_sha256": self.sha256, "overridden_grasps": len(self.labels)}


# ----------------------------------------------------------------------------------- one chunk
@dataclass(frozen=True)
class ChunkJob:
    """Everything a worker needs to make one chunk file."""

    hand: str
    first: int
    last: int
    path: str
    meta: dict
    config: TrialConfig
    tutor: object


@dataclass(frozen=True)
class ChunkResult:
    """What a worker reports back: the chunk's trials, status counts and wall time."""

    hand: str
    first: int
    last: int
    counts: dict
    seconds: float


def _labels(tutor: object, record: GraspRecord, tasks: tuple[str, ...]) -> dict[str, bool]:
    """The tutor's labels of a stable record, checked: exactly the tutor's tasks, bool values."""
    labels = tutor(record)
    if not isinstance(labels, Mapping):
        raise InvalidInputError(f"the tutor returned {type(labels).__name__} for {record.grasp_id}, not a dict")
    for t in labels:
        check_name(f"task returned by the tutor for {record.grasp_id}", t, tasks)
    missing = [t for t in tasks if t not in labels]
    if missing:
        raise InvalidInputError(f"the tutor gave no label for tasks {missing} of {record.grasp_id}")
    return {t: bool(labels[t]) for t in tasks}


def run_chunk(job: ChunkJob) -> ChunkResult:
    """Run trials job.first..job.last with a fresh TrialRunner, label the stable ones, write the chunk."""
    from threadpoolctl import threadpool_limits

    t0 = time.perf_counter()
    tasks = tuple(job.meta["tasks"])
    # One BLAS thread: workers already fill the cores, and results must not depend on thread counts.
    with threadpool_limits(limits=1):
        runner = TrialRunner(job.hand, job.config)
        records = []
        for t in range(job.first, job.last + 1):
            rec = runner.run(t)
            if rec.stable:
                rec.labels = _labels(job.tutor, rec, tasks)
            records.append(rec)
        write_chunk(job.path, records, job.meta)
    counts = dict(Counter(r.status for r in records))
    return ChunkResult(job.hand, job.first, job.last, counts, time.perf_counter() - t0)


def _worker_init(parent: int) -> None:
    """Pool worker start: die with the parent (a killed `generate` leaves no orphans writing chunks)."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(1, int(signal.SIGKILL))  # PR_SET_PDEATHSIG (Linux); elsewhere the pool's pipes end it
    except (OSError, AttributeError):
        pass
    if os.getppid() != parent:  # the parent died before prctl took effect
        os._exit(1)


# -------------------------------------------------------------------------------------- reports
@dataclass
class HandReport:
    """What `generate` did for one hand."""

    hand: str
    trials: int
    chunk_size: int
    chunks_planned: int = 0
    chunks_existing: int = 0
    chunks_written: int = 0
    bad_chunks: list[str] = field(default_factory=list)  # "file: reason" of files that failed validation
    removed: list[str] = field(default_factory=list)  # superseded (shorter) chunks removed
    counts: dict[str, int] = field(default_factory=dict)  # statuses of the newly run trials
    seconds: float = 0.0


@dataclass
class GenerateReport:
    """What `generate` did, per hand."""

    out_dir: str
    executor: str
    workers: int
    hands: dict[str, HandReport] = field(default_factory=dict)
    seconds: float = 0.0

    def summary(self) -> str:
        """A few lines for the console."""
        lines = []
        for h in self.hands.values():
            counts = ", ".join(f"{s} {h.counts.get(s, 0)}" for s in STATUSES)
            lines.append(f"{h.hand}: {h.trials} trials in {h.chunks_planned} chunks of {h.chunk_size}; "
                         f"{h.chunks_existing} already done, {h.chunks_written} written ({counts})")
            lines += [f"  regenerated {b}" for b in h.bad_chunks]
        lines.append(f"{self.seconds:.1f} s with {self.workers} worker(s), executor {self.executor}; "
                     f"database: {self.out_dir}")
        return "\n".join(lines)


# ----------------------------------------------------------------------------------- planning
class _Lock:
    """An exclusive advisory lock on a hand folder, released when the process ends (even by SIGKILL)."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        self.fh = open(folder / LOCK_FILE, "a+")
        try:
            fcntl.flock(self.fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            self.fh.close()
            raise DatabaseBusyError(f"another process is generating into {folder}") from exc

    def release(self) -> None:
        """Unlock and close."""
        fcntl.flock(self.fh, fcntl.LOCK_UN)
        self.fh.close()


def _is_temp(p: Path) -> bool:
    """A temporary file of an interrupted atomic write (io.atomic_write_bytes names them .<name>.*.tmp)."""
    return p.name.endswith(".tmp") and (p.name.startswith(".chunk-") or p.name.startswith(f".{METADATA_FILE}."))


def _ours(p: Path) -> bool:
    """Files generate may delete: chunks, metadata, and temporary files of interrupted writes."""
    return (p.name.startswith("chunk-") and p.name.endswith(".parquet")) or p.name == METADATA_FILE or _is_temp(p)


def _prepare_hand(out_dir: Path, hand: str, n: int, config: TrialConfig, tutor: object, chunk_size: int | None,
                  overwrite: bool) -> tuple[dict, HandReport, list[tuple[int, int]], list[tuple[int, int, Path]]]:
    """Check or create the hand's metadata, validate its chunks; return what is left to run."""
    folder = hand_dir(out_dir, hand)
    tasks = check_tutor(tutor)
    old = None
    if (folder / METADATA_FILE).exists() and not overwrite:
        try:
            old = read_metadata(folder)
        except CorruptFileError as exc:
            raise CorruptFileError(f"{exc}; rerun with --overwrite to discard {folder}") from exc
    if chunk_size is None:
        chunk_size = old["chunk_size"] if old else DEFAULT_CHUNK_INSTANCES * config.trials_per_instance
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1 or (
            chunk_size % config.trials_per_instance):
        raise InvalidInputError(f"chunk size {chunk_size!r} must be a positive multiple of trials_per_instance "
                                f"({config.trials_per_instance})")
    meta = build_metadata(hand, tasks, config, tutor.to_dict(), chunk_size)
    if overwrite:
        for p in folder.iterdir() if folder.is_dir() else ():
            if p.is_file() and _ours(p):
                p.unlink()
    elif old is None and list_chunks(folder):
        raise CorruptFileError(f"{folder}: chunk files without {METADATA_FILE}; rerun with --overwrite")
    if old is not None:
        if old["fingerprint"] != meta["fingerprint"]:
            diff = "; ".join(metadata_differences(old, meta))
            raise DatabaseMismatchError(
                f"{folder} holds a database made with other settings ({diff}); rerun with --overwrite to "
                f"replace it, or choose another output folder"
            )
        meta = old  # keep its creation time
    else:
        write_metadata(folder, meta)
    for p in folder.iterdir():  # temporary files of writes a kill interrupted (we hold the lock)
        if _is_temp(p):
            p.unlink()
    report = HandReport(hand, n, chunk_size)
    valid = []
    for first, last, path in list_chunks(folder):
        try:
            if first % chunk_size or last - first + 1 > chunk_size:
                raise CorruptFileError(f"{path}: trials {first}..{last} do not fit the chunk size {chunk_size}")
            read_chunk(path, meta)
            valid.append((first, last, path))
        except CorruptFileError as exc:
            log.warning("invalid chunk, regenerating it: %s", exc)
            report.bad_chunks.append(str(exc))
            path.unlink()
    valid, superseded = resolve_chunks(valid, chunk_size, str(folder))
    for _, _, path in superseded:
        report.removed.append(path.name)
        path.unlink()
    planned = [(a, min(a + chunk_size, n) - 1) for a in range(0, n, chunk_size)]
    report.chunks_planned = len(planned)
    todo = []
    for a, b in planned:
        if any(f <= a and b <= l for f, l, _ in valid):
            report.chunks_existing += 1
        else:
            todo.append((a, b))
    return meta, report, todo, valid


def _trial_counts(hands: Sequence[str], trials: int | Mapping[str, int] | None) -> dict[str, int]:
    """Trials per hand from an int (every hand), a mapping, or None (DEFAULT_TRIALS)."""
    out = {}
    for h in hands:
        n = DEFAULT_TRIALS[h] if trials is None else (trials[h] if isinstance(trials, Mapping) else trials)
        if isinstance(n, bool) or not isinstance(n, int) or n < 1:
            raise InvalidInputError(f"number of trials for {h} must be a positive integer; got {n!r}")
        out[h] = n
    return out


# ------------------------------------------------------------------------------------ executors
def _run_process(jobs: list[ChunkJob], workers: int, done: Callable[[ChunkResult], None]) -> None:
    if workers == 1:  # no pool: same code path, no start-up cost
        for job in jobs:
            done(run_chunk(job))
        return
    for job in jobs[:1]:
        try:
            pickle.dumps(job.tutor)
        except Exception as exc:  # noqa: BLE001 - any pickling failure means the same thing here
            raise InvalidInputError(f"the tutor cannot be sent to worker processes ({exc}); use a module-level "
                                    f"tutor or workers=1") from exc
    # spawn: a fresh interpreter per worker; forking a process that holds MuJoCo/GL state is unsafe.
    pool = ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn"),
                               initializer=_worker_init, initargs=(os.getpid(),))
    try:
        pending = {pool.submit(run_chunk, job) for job in jobs}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                done(fut.result())
    except BrokenProcessPool as exc:
        raise SimulationError(f"a worker process died ({exc}); rerun to resume from the chunks written") from exc
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(jobs: list[ChunkJob], workers: int, done: Callable[[ChunkResult], None]) -> None:
    try:
        import ray
    except ImportError as exc:
        raise InvalidInputError("executor 'ray' needs Ray: pip install 'taskgrasp-skill[ray]'") from exc
    started = False
    if not ray.is_initialized():
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
        started = True
    try:
        remote = ray.remote(num_cpus=1)(run_chunk)
        pending = [remote.remote(job) for job in jobs]
        while pending:
            finished, pending = ray.wait(pending, num_returns=1)
            for ref in finished:
                done(ray.get(ref))
    finally:
        if started:
            ray.shutdown()


def generate(
    out_dir: str | os.PathLike,
    hands: str | Iterable[str] = HAND_NAMES,
    trials: int | Mapping[str, int] | None = None,
    workers: int | None = None,
    config: TrialConfig | None = None,
    tutor: object = None,
    executor: str = "process",
    chunk_size: int | None = None,
    progress: bool = True,
    overwrite: bool = False,
) -> GenerateReport:
    """Run the missing chunks of trials 0..N-1 of each hand into `out_dir` (resumes; see module doc).

    `tutor`: a tutor object, 'module:callable', or None for `taskgrasp_skill.tutor.default_tutor(seed)`
    with the config's base seed. `chunk_size` defaults to the existing database's, else 4 instances.
    """
    t0 = time.perf_counter()
    hands = [hands] if isinstance(hands, str) else list(hands)
    if not hands:
        raise InvalidInputError("no hands to generate")
    for h in hands:
        check_name("hand", h, HAND_NAMES)
    if len(set(hands)) != len(hands):
        raise InvalidInputError(f"hands listed twice: {hands}")
    check_name("executor", executor, EXECUTORS)
    workers = (os.cpu_count() or 1) if workers is None else workers
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise InvalidInputError(f"workers must be a positive integer; got {workers!r}")
    config = config or TrialConfig()
    if not isinstance(config, TrialConfig):
        raise InvalidInputError(f"config must be a TrialConfig; got {type(config).__name__}")
    tutor = resolve_tutor(tutor, seed=config.base_seed)
    counts = _trial_counts(hands, trials)
    out = Path(out_dir)
    report = GenerateReport(str(out_dir), executor, workers)
    locks, jobs, valid = [], [], {}
    try:
        for h in hands:
            locks.append(_Lock(hand_dir(out, h)))
            meta, rep, todo, valid[h] = _prepare_hand(out, h, counts[h], config, tutor, chunk_size, overwrite)
            report.hands[h] = rep
            folder = hand_dir(out, h)
            jobs += [ChunkJob(h, a, b, str(folder / chunk_name(a, b)), meta, config, tutor) for a, b in todo]
        if jobs:
            from tqdm.auto import tqdm

            bar = tqdm(total=sum(j.last - j.first + 1 for j in jobs), unit="trial", disable=not progress,
                       desc="generate " + "+".join(hands), smoothing=0.1)

            def done(res: ChunkResult) -> None:
                rep = report.hands[res.hand]
                rep.chunks_written += 1
                rep.seconds += res.seconds
                for s, c in res.counts.items():
                    rep.counts[s] = rep.counts.get(s, 0) + c
                # A shorter chunk of a previous, smaller run is now inside this one: remove the copy.
                for f, l, p in valid[res.hand]:
                    if res.first <= f and l <= res.last and (f, l) != (res.first, res.last) and p.exists():
                        p.unlink()
                        rep.removed.append(p.name)
                bar.update(res.last - res.first + 1)

            try:
                workers_used = min(workers, len(jobs))
                if executor == "process":
                    _run_process(jobs, workers_used, done)
                else:
                    _run_ray(jobs, workers_used, done)
            finally:
                bar.close()
    finally:
        for lock in locks:
            lock.release()
    report.seconds = time.perf_counter() - t0
    return report
