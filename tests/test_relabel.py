"""Relabelling a database without simulating again: new labels where the tutor says, nothing else touched."""

from __future__ import annotations

import shutil

import numpy as np
import pyarrow as pa
import pytest

from taskgrasp_skill.cli import main
from taskgrasp_skill.database import generate, load_table
from taskgrasp_skill.database import relabel as relabel_module
from taskgrasp_skill.database.relabel import relabel
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, UnknownNameError
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.tutor import FunctionTutor, default_tutor

CHUNK, N = 25, 100


def by_fvol(record) -> dict[str, bool]:
    """A tutor of our own: every task afforded exactly when the grasp leaves most of the object free."""
    free = float(np.asarray(record.features["fvol"]).reshape(-1)[0]) > 0.8
    return dict.fromkeys(TASKS, free)


@pytest.fixture(scope="module")
def db(tmp_path_factory):
    out = tmp_path_factory.mktemp("db")
    generate(out, ["sdh"], trials=N, workers=1, tutor=default_tutor(0), chunk_size=CHUNK, progress=False)
    return out


def _copy(db, tmp_path):
    shutil.copytree(db, tmp_path / "db")
    return tmp_path / "db"


def _plain(value):
    """Rows as plain data with NaN as a marker (NaN equals nothing, not even itself)."""
    if isinstance(value, float) and value != value:
        return "NaN"
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value


def _labels(table: pa.Table) -> dict[str, list]:
    return {t: table.column(f"task_{t}").to_pylist() for t in TASKS}


def test_new_labels_follow_the_tutor_and_nothing_else_changes(db, tmp_path):
    out = _copy(db, tmp_path)
    before = load_table(out, "sdh", stable_only=False)
    (report,) = relabel(out, tutor=FunctionTutor(by_fvol, TASKS), progress=False)
    assert (report.relabelled, report.already_done) == (N // CHUNK, 0)
    after = load_table(out, "sdh", stable_only=False)
    stable = np.array([s == "stable" for s in after.column("status").to_pylist()])
    assert report.labelled == stable.sum() > 0
    fvol = np.array([np.nan if v is None else v for v in after.column("fvol").to_pylist()], dtype=float)
    for t, col in _labels(after).items():
        assert [c is None for c in col] == list(~stable)  # only stable trials carry labels
        np.testing.assert_array_equal(np.array([bool(c) for c in np.array(col, dtype=object)[stable]]),
                                      fvol[stable] > 0.8)
    keep = [c for c in before.column_names if not c.startswith("task_")]
    assert _plain(after.select(keep).to_pylist()) == _plain(before.select(keep).to_pylist())  # every trial as it was
    # and back to the rules the database was made with: its labels exactly as generated
    relabel(out, tutor=default_tutor(0), progress=False)
    assert _labels(load_table(out, "sdh", stable_only=False)) == _labels(before)


def test_the_default_tutor_keeps_the_database_seed_and_finds_nothing_to_do(db, tmp_path):
    out = _copy(db, tmp_path)
    (report,) = relabel(out, progress=False)
    assert (report.relabelled, report.already_done) == (0, N // CHUNK)


def test_a_killed_relabel_resumes_and_loses_nothing(db, tmp_path, monkeypatch):
    out = _copy(db, tmp_path)
    real, written = relabel_module.write_chunk, []

    def dies_after_two(path, records, meta):
        if len(written) == 2:
            raise KeyboardInterrupt  # as a kill between two chunks
        real(path, records, meta)
        written.append(path)

    monkeypatch.setattr(relabel_module, "write_chunk", dies_after_two)
    with pytest.raises(KeyboardInterrupt):
        relabel(out, tutor=FunctionTutor(by_fvol, TASKS), progress=False)
    with pytest.raises(CorruptFileError, match="other settings"):  # half relabelled: refused, not mixed
        load_table(out, "sdh", stable_only=False)
    monkeypatch.setattr(relabel_module, "write_chunk", real)
    (report,) = relabel(out, tutor=FunctionTutor(by_fvol, TASKS), progress=False)
    assert (report.relabelled, report.already_done) == (N // CHUNK - 2, 2)
    fresh = _copy(db, tmp_path / "fresh")
    relabel(fresh, tutor=FunctionTutor(by_fvol, TASKS), progress=False)
    assert _plain(load_table(out, "sdh", stable_only=False).to_pylist()) == _plain(
        load_table(fresh, "sdh", stable_only=False).to_pylist())


def test_relabel_from_the_command_line_with_a_labels_file(db, tmp_path, capsys):
    out = _copy(db, tmp_path)
    table = load_table(out, "sdh")
    gid = table.column("grasp_id").to_pylist()[0]
    was = table.column("task_handover").to_pylist()[0]
    (tmp_path / "labels.csv").write_text(f"grasp_id,handover\n{gid},{int(not was)}\n")
    assert main(["relabel", "--db", str(out), "--labels", str(tmp_path / "labels.csv"), "--quiet"]) == 0
    assert f"sdh: {N // CHUNK} chunks relabelled" in capsys.readouterr().out
    again = load_table(out, "sdh")
    assert again.column("task_handover").to_pylist()[0] == (not was)
    assert _labels(again.slice(1)) == _labels(table.slice(1))  # the rest as the rules label them


def test_bad_relabels_are_refused(db, tmp_path):
    with pytest.raises(InvalidInputError, match="no grasp database"):
        relabel(tmp_path, progress=False)
    with pytest.raises(UnknownNameError, match="armar"):
        relabel(db, hands=["armar"], progress=False)
    with pytest.raises(InvalidInputError):
        relabel(db, tutor=object(), progress=False)
