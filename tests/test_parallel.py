"""fork_map: the serial map's results, in order, computed in forked copies of the process."""

from __future__ import annotations

import os

import numpy as np
import pytest

from taskgrasp_skill.exceptions import InvalidInputError
from taskgrasp_skill.parallel import WorkerError, available_cpus, fork_map

pytestmark = pytest.mark.skipif(not hasattr(os, "fork"), reason="needs os.fork")


@pytest.mark.parametrize("workers", [1, 2, 3, 7])
def test_results_are_the_serial_ones_in_order(workers):
    items = list(range(11))
    assert fork_map(lambda x: (x * x, x % 3), items, workers) == [(x * x, x % 3) for x in items]
    assert fork_map(lambda x: x, [], workers) == []


def test_the_work_is_shared_among_processes_that_start_from_the_parents_state():
    state = {"table": np.arange(5.0)}  # set up after any pool could have been made: a fork sees it as it is

    def work(i):
        state["table"][i] += 100.0  # a child's change stays in the child
        return os.getpid(), float(state["table"].sum())

    out = fork_map(work, [0, 1, 2, 3], 2)
    pids = [p for p, _ in out]
    assert pids[0] == pids[2] == os.getpid() and pids[1] == pids[3] != os.getpid()
    # each process saw the start state plus its own items' changes, in order
    assert [s for _, s in out] == [110.0, 110.0, 210.0, 210.0]
    np.testing.assert_array_equal(state["table"], [100.0, 1.0, 102.0, 3.0, 4.0])  # the parent's own items only


@pytest.mark.parametrize("where", [0, 1])  # raised here (item 0) or in the child (item 1)
def test_an_exception_is_raised_as_the_serial_loop_would(where):
    def work(i):
        if i == where:
            raise InvalidInputError(f"bad item {i}")
        return i

    with pytest.raises(InvalidInputError, match=f"bad item {where}"):
        fork_map(work, [0, 1, 2, 3], 2)


def test_a_worker_that_dies_is_reported():
    def work(i):
        if i == 1:
            os._exit(3)  # as if killed: nothing comes back
        return i

    with pytest.raises(WorkerError, match="died without a result"):
        fork_map(work, [0, 1], 2)


def test_an_unpicklable_result_is_reported():
    with pytest.raises(WorkerError, match="could not be sent"):
        fork_map(lambda i: (lambda: i), [0, 1], 2)


@pytest.mark.parametrize("workers", [0, -1, 1.5, True, "2"])
def test_a_bad_worker_count_is_refused(workers):
    with pytest.raises(InvalidInputError, match="workers"):
        fork_map(lambda x: x, [1, 2], workers)


def test_available_cpus_is_positive():
    assert available_cpus() >= 1
