"""Generating the grasp database: fixed trial chunks run in parallel, resumable after a kill.

Trials 0..N-1 of a hand are cut into chunks of `chunk_size` consecutive indices (a multiple of
`TrialConfig.trials_per_instance`, so a chunk starts on a fresh object instance). A chunk is run by
one worker with its own TrialRunner, its stable grasps labelled by the tutor, and written atomically
as `DIR/<hand>/chunk-<first>-<last>.parquet`. Because a trial is fully determined by (hand, index,
TrialConfig), any executor and worker count gives the same rows, and a rerun after a kill only
runs the chunks whose file is missing (or failed validation): no grasp is lost or duplicated.
"""

from __future__ import annotations

import fcntl
import logging
import os
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from tqdm.auto import tqdm

from taskgrasp_skill.database.executors import (  # noqa: F401 - run_chunk re-exported
    EXECUTORS,
    ChunkJob,
    ChunkResult,
    _run_process,
    _run_ray,
    run_chunk,
)
from taskgrasp_skill.database.labelling import (
    LabelOverride,
    check_tutor,
    read_label_file,
    resolve_tutor,
)
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, TaskGraspError, check_name
from taskgrasp_skill.hands import HAND_NAMES
from taskgrasp_skill.io import check_output_dir
from taskgrasp_skill.trials import STATUSES, TrialConfig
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
    write_metadata,
)

__all__ = [
    "DEFAULT_CHUNK_INSTANCES",
    "DEFAULT_TRIALS",
    "EXECUTORS",
    "DatabaseBusyError",
    "DatabaseMismatchError",
    "GenerateReport",
    "GenerationInterrupted",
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
LOCK_FILE = ".lock"


class DatabaseMismatchError(InvalidInputError):
    """An existing database was made with other settings (config, tutor, package or schema version)."""


class DatabaseBusyError(TaskGraspError, RuntimeError):
    """Another process is generating into the same hand folder."""


class GenerationInterrupted(KeyboardInterrupt):
    """`generate` was interrupted (Ctrl-C): the chunks written are kept; `report` holds what this call did."""

    def __init__(self, report: "GenerateReport"):
        super().__init__("generate was interrupted")
        self.report = report

    def summary(self) -> str:
        """What the database folder keeps and how to resume, from the chunk files on disk."""
        lines = ["interrupted: stopped at once; every chunk written is kept (none is half-written)"]
        for h in self.report.hands.values():
            spans = [(f, min(l, h.trials - 1)) for f, l, _ in list_chunks(hand_dir(self.report.out_dir, h.hand))
                     if f < h.trials]
            done = sum(l - f + 1 for f, l in spans)
            lines.append(f"{h.hand}: kept {len(spans)} of {h.chunks_planned} chunks ({done} of {h.trials} trials) "
                         f"in {hand_dir(self.report.out_dir, h.hand)}")
        lines.append("to resume, rerun the same command: only the missing chunks run")
        return "\n".join(lines)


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
class HandLock:
    """An exclusive advisory lock on a hand folder, released when the process ends (even by SIGKILL)."""

    def __init__(self, folder: Path):
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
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


def _check_chunk_size(chunk_size: object, config: TrialConfig) -> None:
    """Raise unless `chunk_size` is a positive multiple of the config's trials per object instance."""
    if isinstance(chunk_size, bool) or not isinstance(chunk_size, int) or chunk_size < 1 or (
            chunk_size % config.trials_per_instance):
        raise InvalidInputError(f"chunk size {chunk_size!r} must be a positive multiple of trials_per_instance "
                                f"({config.trials_per_instance})")


def _prepare_hand(out_dir: Path, hand: str, n: int, config: TrialConfig, tutor: object, chunk_size: int | None,
                  overwrite: bool, first_trial: int = 0
                  ) -> tuple[dict, HandReport, list[tuple[int, int]], list[tuple[int, int, Path]]]:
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
    _check_chunk_size(chunk_size, config)
    if first_trial % chunk_size:
        raise InvalidInputError(f"the first trial {first_trial} is not a multiple of the chunk size {chunk_size}")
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
    end = first_trial + n
    planned = [(a, min(a + chunk_size, end) - 1) for a in range(first_trial, end, chunk_size)]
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


def _check_arguments(hands: str | Iterable[str], trials: int | Mapping[str, int] | None, workers: int | None,
                     config: TrialConfig | None, tutor: object, executor: str,
                     chunk_size: int | None) -> tuple[list[str], int, TrialConfig, object, dict[str, int]]:
    """Every argument of `generate` checked before anything is created: hands, workers, config, tutor, counts."""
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
    if chunk_size is not None:
        _check_chunk_size(chunk_size, config)
    tutor = resolve_tutor(tutor, seed=config.base_seed)
    check_tutor(tutor)
    return hands, workers, config, tutor, _trial_counts(hands, trials)


def _remove_if_unused(folders: Sequence[Path]) -> None:
    """Remove folders this call created and left without a chunk (our lock and metadata only), deepest first."""
    for folder in sorted(folders, key=lambda p: len(p.parts), reverse=True):
        if not folder.is_dir() or list_chunks(folder):
            continue
        for p in folder.iterdir():
            if p.is_file() and (p.name == LOCK_FILE or _ours(p)):
                p.unlink()
        try:
            folder.rmdir()
        except OSError:  # something else is in it: not ours to remove
            pass


def _run_jobs(jobs: list[ChunkJob], report: GenerateReport, valid: dict, executor: str, workers: int,
              progress: bool) -> None:
    """Run the chunk jobs, filling the hands' reports as each chunk is written."""
    bar = tqdm(total=sum(j.last - j.first + 1 for j in jobs), unit="trial", disable=not progress,
               desc="generate " + "+".join(report.hands), smoothing=0.1)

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
        run = _run_process if executor == "process" else _run_ray
        run(jobs, min(workers, len(jobs)), done)
    finally:
        bar.close()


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
    first_trial: int = 0,
) -> GenerateReport:
    """Run the missing chunks of trials 0..N-1 of each hand into `out_dir` (resumes; see module doc).

    `first_trial`: run trials first_trial..first_trial+N-1 instead (a multiple of the chunk size), e.g. trials past
    the default database's for demonstrations no model saw; the trials are the same as in a database from 0.
    `tutor`: a tutor object, 'module:callable', or None for `taskgrasp_skill.tutor.default_tutor(seed)`
    with the config's base seed. `chunk_size` defaults to the existing database's, else 4 instances.
    Every argument and the output folder are checked before anything is created. An interruption
    (Ctrl-C) stops at once, keeps the chunks written and raises GenerationInterrupted (a KeyboardInterrupt).
    """
    t0 = time.perf_counter()
    hands, workers, config, tutor, counts = _check_arguments(hands, trials, workers, config, tutor, executor,
                                                             chunk_size)
    if isinstance(first_trial, bool) or not isinstance(first_trial, int) or first_trial < 0:
        raise InvalidInputError(f"the first trial must be a non-negative integer; got {first_trial!r}")
    out = check_output_dir(out_dir, "database folder")
    for h in hands:
        check_output_dir(hand_dir(out, h), f"{h} database folder")
    created = [p for p in (out, *(hand_dir(out, h) for h in hands)) if not p.exists()]
    report = GenerateReport(str(out_dir), executor, workers)
    locks, jobs, valid = [], [], {}
    try:
        for h in hands:
            locks.append(HandLock(hand_dir(out, h)))
            meta, rep, todo, valid[h] = _prepare_hand(out, h, counts[h], config, tutor, chunk_size, overwrite,
                                                        first_trial)
            report.hands[h] = rep
            folder = hand_dir(out, h)
            jobs += [ChunkJob(h, a, b, str(folder / chunk_name(a, b)), meta, config, tutor) for a, b in todo]
        if jobs:
            _run_jobs(jobs, report, valid, executor, workers, progress)
    except KeyboardInterrupt as exc:
        report.seconds = time.perf_counter() - t0
        raise GenerationInterrupted(report) from exc
    except Exception:
        _remove_if_unused([p for p in created if p == out or any(lock.folder == p for lock in locks)])
        raise
    finally:
        for lock in locks:
            lock.release()
    report.seconds = time.perf_counter() - t0
    return report
