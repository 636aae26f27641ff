"""Install layout: envs/ and hands/ install as taskgrasp_skill.envs and taskgrasp_skill.hands only."""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import taskgrasp_skill.envs
import taskgrasp_skill.hands

REPO = Path(__file__).resolve().parents[1]


def test_editable_layout_maps_the_top_level_folders():
    assert Path(taskgrasp_skill.envs.__file__).resolve().parent == REPO / "envs"
    assert Path(taskgrasp_skill.hands.__file__).resolve().parent == REPO / "hands"


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("wheel")
    proc = subprocess.run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "-q", "-w",
                           str(out), str(REPO)], capture_output=True, text=True)
    assert proc.returncode == 0, f"building the wheel failed:\n{proc.stderr[-2000:]}"
    return next(out.glob("taskgrasp_skill-*.whl"))


def test_wheel_holds_subpackages_and_no_generic_top_level(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    tops = {n.split("/")[0] for n in names}
    assert "envs" not in tops and "hands" not in tops and "tests" not in tops
    for must in ("taskgrasp_skill/envs/physics.py", "taskgrasp_skill/envs/objects/mug.py",
                 "taskgrasp_skill/hands/spec.py", "taskgrasp_skill/cli/__init__.py",
                 "taskgrasp_skill/skill/facade.py", "taskgrasp_skill/loop/episode.py", "taskgrasp_skill/record/writer.py",
                 "taskgrasp_skill/models/manifest.json", "taskgrasp_skill/models/demos.json",  # the shipped models
                 "taskgrasp_skill/models/demos_test.json", "taskgrasp_skill/models/armar/klr/pouring.npz"):
        assert must in names


def test_regular_install_imports(wheel, tmp_path):
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "-q", "--target", str(target), str(wheel)],
                   check=True, capture_output=True)
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": str(target)}
    code = ("import taskgrasp_skill, taskgrasp_skill.envs, taskgrasp_skill.hands, taskgrasp_skill.envs.objects;"
            "from taskgrasp_skill.hands import get_hand; print(taskgrasp_skill.hands.__file__, get_hand('sdh').dof)")
    # run from an empty folder with -I-like isolation from the checkout, so only the wheel can answer
    out = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=env, check=True, capture_output=True,
                         text=True).stdout
    path, dof = out.split()
    assert Path(path).resolve().is_relative_to(target.resolve())
    assert dof == "7"
