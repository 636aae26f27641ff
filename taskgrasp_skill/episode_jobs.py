"""Episode jobs over worker processes or Ray tasks, each worker loading the models and demonstrations once.

A job is any picklable tuple; `work(job)` (a module-level function, so a pool can send it) runs it in a
worker and reads the worker's state through `worker_state()`: the models folder, the demonstrations, the
run's `context` (plain settings every job shares, e.g. the scene) and a cache for its skills. Results come back
to `done(job, result)` as they finish, in the caller's process, so the caller writes each at once and a killed
run loses only the jobs in flight. Used by the benchmark and by practice.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

from threadpoolctl import threadpool_limits

from taskgrasp_skill.exceptions import InvalidInputError
from taskgrasp_skill.model_files import read_demos
from taskgrasp_skill.process_pool import die_with_parent, stop_pool

EXECUTORS = ("process", "ray")
Work = Callable[[tuple], dict]

_WORKER: dict = {}


def worker_state() -> dict:
    """This worker's models folder ("models"), demonstrations ("demos", "demos_path"), the run's "context" and skill
    cache ("skills")."""
    return _WORKER


def init_worker(models: str, demos: str, context: dict | None = None) -> None:
    """One BLAS thread per worker (the workers share the cores), and the demonstrations loaded once."""
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    threadpool_limits(1)
    _WORKER.clear()
    _WORKER.update(models=models, demos=read_demos(demos), demos_path=demos, context=dict(context or {}), skills={})


def _init_pool_worker(parent: int, models: str, demos: str, context: dict | None) -> None:
    """A pool worker: dies with the parent, leaves Ctrl-C to it, then loads as `init_worker`."""
    die_with_parent(parent)
    init_worker(models, demos, context)


def _ray_job(models: str, demos: str, context: dict | None, work: Work, job: tuple) -> dict:
    """One job as a Ray task: the worker process's models and demonstrations loaded on its first task."""
    if (_WORKER.get("models"), _WORKER.get("demos_path"), _WORKER.get("context")) != (models, demos, context or {}):
        init_worker(models, demos, context)
    return work(job)


def run_jobs(jobs: Iterable[tuple], models: str, demos: str, workers: int, done: Callable[[tuple, dict], None],
             work: Work, executor: str = "process", context: dict | None = None) -> None:
    """Run `work` on every job with `workers` processes (in this one for 1) or Ray tasks, handing each result
    to `done` as it comes."""
    jobs = list(jobs)
    if executor == "ray":
        _run_ray(jobs, models, demos, workers, done, work, context)
        return
    if workers == 1 or len(jobs) <= 1:
        init_worker(models, demos, context)
        for job in jobs:
            done(job, work(job))
        return
    pool = ProcessPoolExecutor(workers, initializer=_init_pool_worker,
                               initargs=(os.getpid(), models, demos, context))
    try:
        running = {pool.submit(work, j): j for j in jobs[:workers * 2]}
        queued = jobs[workers * 2:]
        while running:
            finished, _ = wait(running, return_when=FIRST_COMPLETED)
            for f in finished:
                done(running.pop(f), f.result())
                if queued:
                    job = queued.pop(0)
                    running[pool.submit(work, job)] = job
    except BaseException:  # Ctrl-C or a failed job: the jobs in flight are dropped, not waited for
        stop_pool(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _run_ray(jobs: list[tuple], models: str, demos: str, workers: int, done: Callable[[tuple, dict], None],
             work: Work, context: dict | None) -> None:
    """Run the jobs as Ray tasks, at most `workers` at once, handing each result to `done` as it comes."""
    try:  # lazily: Ray is an optional dependency (the 'ray' extra)
        import ray
    except ImportError as exc:
        raise InvalidInputError("executor 'ray' needs Ray: pip install 'taskgrasp-skill[ray]'") from exc
    if not jobs:
        return
    started = not ray.is_initialized()
    if started:
        ray.init(num_cpus=workers, include_dashboard=False, log_to_driver=False)
    try:
        remote = ray.remote(num_cpus=1)(_ray_job)
        running = {remote.remote(models, demos, context, work, j): j for j in jobs[:workers]}
        queued = jobs[workers:]
        while running:
            finished, _ = ray.wait(list(running), num_returns=1)
            for ref in finished:
                done(running.pop(ref), ray.get(ref))
                if queued:
                    job = queued.pop(0)
                    running[remote.remote(models, demos, context, work, job)] = job
    finally:
        if started:
            ray.shutdown()
