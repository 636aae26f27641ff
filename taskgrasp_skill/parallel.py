"""fork_map: a function over items, spread over forked copies of this process.

The skill's planning tries grasps in physics (simulated closes, rehearsals with the robot) that start from
one world state and leave it as they found it, so they are independent. A forked child starts with the
parent's memory as it stands: the robosuite env, MuJoCo's data, the networks, mid-episode, with nothing to
rebuild or send. `multiprocessing` pools cannot do that (their workers fork once, at the pool's start, or
spawn afresh), which is why this is written by hand. Results come back pickled, in the items' order, and
are the serial ones bit for bit where `fn` is deterministic. Without `os.fork` (Windows), or for one
worker, it runs serially. A child runs `fn` alone and leaves by `os._exit`, so threads the parent runs
(rerun's recorder; JAX, which warns on every fork once imported) are neither needed nor disturbed there.
"""

from __future__ import annotations

import numbers
import os
import pickle
import signal
import traceback
from collections.abc import Callable, Sequence
from typing import TypeVar

from taskgrasp_skill.exceptions import InvalidInputError, TaskGraspError

T = TypeVar("T")
R = TypeVar("R")


class WorkerError(TaskGraspError, RuntimeError):
    """A forked worker died without a result (killed, out of memory), or its result could not be pickled."""


def available_cpus() -> int:
    """The CPUs this process may run on."""
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:  # pragma: no cover - macOS
        return os.cpu_count() or 1


def check_workers(workers: object) -> int:
    """A worker count, checked: an int >= 1."""
    if isinstance(workers, bool) or not isinstance(workers, numbers.Integral) or workers < 1:
        raise InvalidInputError(f"workers must be a whole number >= 1; got {workers!r}")
    return int(workers)


def fork_map(fn: Callable[[T], R], items: Sequence[T], workers: int) -> list[R]:
    """[fn(x) for x in items], with items[k::workers] run in the k-th forked child (k >= 1) and the rest here.

    Each child sees the state as it was at the fork, so `fn` must not depend on what the other items did.
    An exception raised by `fn` is raised here (the first in the items' order), as the serial loop would.
    """
    workers = min(check_workers(workers), len(items))
    if workers <= 1 or not hasattr(os, "fork"):
        return [fn(x) for x in items]
    children = []
    for k in range(1, workers):
        read, write = os.pipe()
        pid = os.fork()
        if pid == 0:  # the child: run its share, send it, leave without running the parent's exit handlers
            os.close(read)
            code = 0
            try:
                out = []
                for x in items[k::workers]:
                    try:
                        out.append((True, fn(x)))
                    except BaseException as exc:  # noqa: BLE001 - sent back and raised in the parent
                        out.append((False, _picklable(exc)))
                        break
                payload = pickle.dumps(out, protocol=pickle.HIGHEST_PROTOCOL)
            except BaseException as exc:  # noqa: BLE001 - an unpicklable result
                payload = pickle.dumps([(False, WorkerError(f"a worker's result could not be sent: {exc!r}"))])
                code = 1
            try:
                with os.fdopen(write, "wb") as f:
                    f.write(payload)
            finally:
                os._exit(code)
        os.close(write)
        children.append((pid, read))
    mine: list[tuple[bool, object]] = []
    for x in items[0::workers]:
        try:
            mine.append((True, fn(x)))
        except Exception as exc:  # noqa: BLE001 - raised below, in order, after the children are reaped
            mine.append((False, exc))
            break
        except BaseException:  # interrupted: stop the children too
            for pid, read in children:
                os.kill(pid, signal.SIGKILL)
                os.waitpid(pid, 0)
                os.close(read)
            raise
    shares = [mine]
    for pid, read in children:
        with os.fdopen(read, "rb") as f:
            data = f.read()
        os.waitpid(pid, 0)
        try:
            shares.append(pickle.loads(data))
        except Exception as exc:  # noqa: BLE001 - nothing or garbage came back
            shares.append([(False, WorkerError(f"a forked worker (pid {pid}) died without a result: {exc!r}"))])
    results: list[R] = []
    for i in range(len(items)):
        # a share that stopped at an exception ends there, and that item comes before its later ones
        ok, value = shares[i % workers][i // workers]
        if not ok:
            raise value
        results.append(value)
    return results


def _picklable(exc: BaseException) -> BaseException:
    """`exc` if it pickles, else a WorkerError carrying its text and traceback."""
    try:
        pickle.dumps(exc)
        return exc
    except Exception:  # noqa: BLE001
        return WorkerError("".join(traceback.format_exception(exc)))
