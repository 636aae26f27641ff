"""Test-wide set-up: headless rendering and one BLAS thread (the suite runs two workers on two cores)."""

import os

# MuJoCo chooses its GL backend when first imported, so this must precede every test module's imports.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")

import sys  # noqa: E402

import pytest  # noqa: E402

# A shell starts background jobs with Ctrl-C ignored and Python then keeps it so; a terminal's command has it.
_AS_IN_A_TERMINAL = ("import runpy, signal, sys; signal.signal(signal.SIGINT, signal.default_int_handler); "
                     "sys.argv[0] = 'taskgrasp'; runpy.run_module('taskgrasp_skill', run_name='__main__')")


@pytest.fixture
def taskgrasp_command():
    """`python -m taskgrasp_skill ARGS` as a terminal starts it, with Ctrl-C live however the suite was started."""
    return lambda *args: [sys.executable, "-c", _AS_IN_A_TERMINAL, *map(str, args)]


def alive(pid: int) -> bool:
    """Whether a process id is running (not gone, not a zombie)."""
    try:
        return open(f"/proc/{pid}/stat").read().split()[2] != "Z"
    except FileNotFoundError:
        return False


def children(pid: int) -> list[str]:
    """The pids of a process's children."""
    try:
        return open(f"/proc/{pid}/task/{pid}/children").read().split()
    except FileNotFoundError:
        return []


@pytest.fixture
def process_alive():
    """Whether a process id is running (not gone, not a zombie)."""
    return alive


@pytest.fixture
def ctrl_c_when():
    """Run a command in its own process group, send the group SIGINT (Ctrl-C) once `ready()` holds; return
    (exit code, stderr, the child pids seen while it ran)."""
    import os
    import signal
    import subprocess
    import time

    def run(cmd, ready, what: str, within: float, stop_within: float, **popen):
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                start_new_session=True, **popen)  # SIGINT then reaches its workers too
        seen: set[str] = set()
        deadline = time.monotonic() + within
        try:
            while not ready():
                seen.update(children(proc.pid))
                assert proc.poll() is None, proc.communicate()[1]
                assert time.monotonic() < deadline, f"{what} within {within:.0f} s"
                time.sleep(0.02)
            os.killpg(proc.pid, signal.SIGINT)
            _, stderr = proc.communicate(timeout=stop_within)
        finally:
            if proc.poll() is None:
                proc.kill()
                proc.communicate()
        return proc.returncode, stderr, seen

    return run


@pytest.fixture
def kill_when():
    """Run a command, SIGKILL it once `ready()` holds, and wait until the workers it had started are gone too;
    return their pids (a killed job must leave no orphans writing files)."""
    import signal
    import subprocess
    import time

    def run(cmd, ready, what: str, within: float, **popen) -> set[str]:
        proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, **popen)
        workers: set[str] = set()
        deadline = time.monotonic() + within
        try:
            while not ready():
                workers.update(children(proc.pid))
                assert proc.poll() is None, proc.stderr.read().decode()
                assert time.monotonic() < deadline, f"{what} within {within:.0f} s"
                time.sleep(0.02)
        finally:
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            proc.stderr.close()
        deadline = time.monotonic() + 10
        while any(alive(int(p)) for p in workers) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not any(alive(int(p)) for p in workers), "worker processes outlived the killed job"
        return workers

    return run
