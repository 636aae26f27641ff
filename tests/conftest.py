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
