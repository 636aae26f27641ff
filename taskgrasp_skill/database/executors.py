"""Running the chunk jobs of database generation: `run_chunk` makes one chunk file (trials, tutor labels,
atomic write) in a worker; `_run_process` (a spawned process pool) and `_run_ray` run many, reporting
each `ChunkResult` as it finishes."""

from __future__ import annotations

import multiprocessing as mp
import os
import pickle
import time
from collections import Counter
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from dataclasses import dataclass

from threadpoolctl import threadpool_limits

from taskgrasp_skill.database.storage import write_chunk
from taskgrasp_skill.exceptions import InvalidInputError, SimulationError, check_name
from taskgrasp_skill.process_pool import die_with_parent, stop_pool
from taskgrasp_skill.trials import GraspRecord, TrialConfig, TrialRunner

__all__ = ["EXECUTORS", "ChunkJob", "ChunkResult", "label_record", "run_chunk"]

EXECUTORS = ("process", "ray")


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


def label_record(tutor: object, record: GraspRecord, tasks: tuple[str, ...]) -> dict[str, bool]:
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
    t0 = time.perf_counter()
    tasks = tuple(job.meta["tasks"])
    # One BLAS thread: workers already fill the cores, and results must not depend on thread counts.
    with threadpool_limits(limits=1):
        runner = TrialRunner(job.hand, job.config)
        records = []
        for t in range(job.first, job.last + 1):
            rec = runner.run(t)
            if rec.stable:
                rec.labels = label_record(job.tutor, rec, tasks)
            records.append(rec)
        write_chunk(job.path, records, job.meta)
    counts = dict(Counter(r.status for r in records))
    return ChunkResult(job.hand, job.first, job.last, counts, time.perf_counter() - t0)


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
                               initializer=die_with_parent, initargs=(os.getpid(),))
    try:
        pending = {pool.submit(run_chunk, job) for job in jobs}
        while pending:
            finished, pending = wait(pending, return_when=FIRST_COMPLETED)
            for fut in finished:
                done(fut.result())
    except BrokenProcessPool as exc:
        raise SimulationError(f"a worker process died ({exc}); rerun to resume from the chunks written") from exc
    except BaseException:  # Ctrl-C or a failed chunk: nothing queued may run after this
        stop_pool(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(jobs: list[ChunkJob], workers: int, done: Callable[[ChunkResult], None]) -> None:
    try:  # lazily: Ray is an optional dependency (the 'ray' extra)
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
