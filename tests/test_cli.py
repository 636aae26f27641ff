"""The command line: help texts, show-hands pictures, errors."""

from __future__ import annotations

import subprocess
import sys

import matplotlib.image
import numpy as np
import pytest

from taskgrasp_skill.cli import main


def test_module_and_console_script_help():
    out = subprocess.run([sys.executable, "-m", "taskgrasp_skill", "--help"], capture_output=True, text=True,
                         check=True).stdout
    assert "show-hands" in out and "infers what the grasp was for" in out


def test_show_hands_writes_pictures_that_are_not_blank(tmp_path):
    assert main(["show-hands", "--out", str(tmp_path), "--seeds", "1"]) == 0
    hands = sorted(p.name for p in (tmp_path / "hands").glob("*.png"))
    assert hands == sorted(f"{h}_{s}.png" for h in ("human", "armar", "sdh") for s in ("open", "closed"))
    assert len(list((tmp_path / "objects").glob("*.png"))) == 4
    assert len(list((tmp_path / "grasps").glob("*.png"))) == 12
    for name in ("human_open", "human_closed"):
        img = matplotlib.image.imread(tmp_path / "hands" / f"{name}.png")[..., :3]
        skin = np.all(np.abs(img - np.array([0.87, 0.72, 0.60])) < 0.25, axis=-1)
        assert skin.mean() > 0.01  # the hand is in the picture
    open_, closed = (matplotlib.image.imread(tmp_path / "hands" / f"human_{s}.png") for s in ("open", "closed"))
    assert np.abs(open_ - closed).mean() > 0.005  # closing changes the picture


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_bad_arguments_exit_nonzero():
    with pytest.raises(SystemExit):
        main(["show-hands", "--seeds", "many"])
