"""Test-wide set-up: headless rendering and one BLAS thread (the suite runs two workers on two cores)."""

import os

# MuJoCo chooses its GL backend when first imported, so this must precede every test module's imports.
if not os.environ.get("DISPLAY"):
    os.environ.setdefault("MUJOCO_GL", "egl")
for var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(var, "1")
