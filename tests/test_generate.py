"""Database generation: kill and resume, executors and worker counts agree, bad chunks, mismatches, labels."""

from __future__ import annotations

import math
import os
import shutil
import subprocess
import sys
import time

import pytest

from conftest import alive  # the suite's process helpers
from taskgrasp_skill.cli import main
from taskgrasp_skill.database import (
    DatabaseBusyError,
    DatabaseMismatchError,
    LabelOverride,
    generate,
    list_chunks,
    load_table,
    read_label_file,
    resolve_tutor,
)
from taskgrasp_skill.database.generate import HandLock
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, UnknownNameError
from taskgrasp_skill.tutor import default_tutor

N = 150  # sdh trials of the reference run: 6 chunks of 25 (the default 25 trials per instance)
CHUNK = 25


def _rows(table):
    """Rows without timing, NaN made comparable (a trial's record must not depend on how it was run)."""
    out = []
    for r in table.drop(["seconds"]).to_pylist():
        out.append({k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()})
    return out


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """An uninterrupted in-process run (one worker) of sdh trials 0..N-1."""
    out = tmp_path_factory.mktemp("reference")
    report = generate(out, ["sdh"], trials=N, workers=1, tutor=default_tutor(0), chunk_size=CHUNK, progress=False)
    assert report.hands["sdh"].chunks_written == N // CHUNK
    return out, _rows(load_table(out, "sdh", stable_only=False))


def test_kill_and_resume_with_two_workers_equals_one_worker(reference, tmp_path, kill_when):
    ref_dir, ref_rows = reference
    out = tmp_path / "db"
    cmd = [sys.executable, "-m", "taskgrasp_skill", "generate", "--hand", "sdh", "--trials", str(N),
           "--workers", "2", "--chunk-size", str(CHUNK), "--out", str(out), "--quiet"]
    env = {**os.environ, "MUJOCO_GL": "egl"}
    workers = kill_when(cmd, lambda: list_chunks(out / "sdh"), "a chunk written", 60, env=env, cwd=tmp_path)
    done = list_chunks(out / "sdh")
    assert 1 <= len(done) < N // CHUNK, "the kill must land between the first chunk and the end"
    assert workers, "the pool's worker processes were not seen"
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert f"{len(done)} already done, {N // CHUNK - len(done)} written" in result.stdout
    assert not [p.name for p in (out / "sdh").iterdir() if p.name.endswith(".tmp")]
    table = load_table(out, "sdh", stable_only=False)
    assert table.column("grasp_id").to_pylist() == [f"sdh-{t:08d}" for t in range(N)]
    assert _rows(table) == ref_rows  # killed + resumed on 2 workers == uninterrupted on 1
    assert [(a, b) for a, b, _ in list_chunks(out / "sdh")] == [(a, a + CHUNK - 1) for a in range(0, N, CHUNK)]
    # a third run finds nothing to do
    again = generate(out, ["sdh"], trials=N, workers=2, tutor=default_tutor(0), progress=False)
    assert again.hands["sdh"].chunks_written == 0 and again.hands["sdh"].chunks_existing == N // CHUNK


def test_ray_executor_equals_process_executor(reference, tmp_path):
    pytest.importorskip("ray")
    _, ref_rows = reference
    report = generate(tmp_path, ["sdh"], trials=2 * CHUNK, workers=2, tutor=default_tutor(0), chunk_size=CHUNK,
                      executor="ray", progress=False)
    assert report.hands["sdh"].chunks_written == 2
    assert _rows(load_table(tmp_path, "sdh", stable_only=False)) == ref_rows[: 2 * CHUNK]


def test_bad_chunks_are_reported_and_regenerated(reference, tmp_path):
    ref_dir, ref_rows = reference
    shutil.copytree(ref_dir / "sdh", tmp_path / "sdh")
    chunks = [p for _, _, p in list_chunks(tmp_path / "sdh")]
    data = chunks[1].read_bytes()
    chunks[1].write_bytes(data[: len(data) // 3])  # truncated
    chunks[4].write_bytes(b"PAR1" + os.urandom(2000))  # garbage
    (tmp_path / "sdh" / f".{chunks[2].name}.abc.tmp").write_bytes(b"half")  # left by a killed write
    with pytest.raises(CorruptFileError):
        load_table(tmp_path, "sdh")
    report = generate(tmp_path, ["sdh"], trials=N, workers=1, tutor=default_tutor(0), progress=False)
    rep = report.hands["sdh"]
    assert rep.chunks_written == 2 and rep.chunks_existing == N // CHUNK - 2
    assert len(rep.bad_chunks) == 2
    assert any(chunks[1].name in b for b in rep.bad_chunks) and any(chunks[4].name in b for b in rep.bad_chunks)
    assert "regenerated" in report.summary()
    assert not [p for p in (tmp_path / "sdh").iterdir() if p.name.endswith(".tmp")]
    assert _rows(load_table(tmp_path, "sdh", stable_only=False)) == ref_rows


def test_extending_a_database_supersedes_its_short_last_chunk(reference, tmp_path):
    _, ref_rows = reference
    generate(tmp_path, ["sdh"], trials=30, workers=1, tutor=default_tutor(0), chunk_size=CHUNK, progress=False)
    assert [(a, b) for a, b, _ in list_chunks(tmp_path / "sdh")] == [(0, 24), (25, 29)]
    report = generate(tmp_path, ["sdh"], trials=2 * CHUNK, workers=1, tutor=default_tutor(0), progress=False)
    assert report.hands["sdh"].removed == ["chunk-00000025-00000029.parquet"]
    assert [(a, b) for a, b, _ in list_chunks(tmp_path / "sdh")] == [(0, 24), (25, 49)]
    assert _rows(load_table(tmp_path, "sdh", stable_only=False)) == ref_rows[: 2 * CHUNK]
    # asking for fewer trials than stored runs nothing and keeps everything
    report = generate(tmp_path, ["sdh"], trials=10, workers=1, tutor=default_tutor(0), progress=False)
    assert report.hands["sdh"].chunks_written == 0
    assert load_table(tmp_path, "sdh", stable_only=False).num_rows == 2 * CHUNK


def test_other_settings_are_refused_unless_overwrite(reference, tmp_path, capsys):
    ref_dir, ref_rows = reference
    shutil.copytree(ref_dir / "sdh", tmp_path / "sdh")
    from taskgrasp_skill.trials import TrialConfig

    with pytest.raises(DatabaseMismatchError, match=r"trial_config\.base_seed: 0 != 3.*--overwrite"):
        generate(tmp_path, ["sdh"], trials=N, config=TrialConfig(base_seed=3), tutor=default_tutor(3),
                 progress=False)
    with pytest.raises(DatabaseMismatchError, match=r"tutor\.noise"):
        generate(tmp_path, ["sdh"], trials=N, tutor=default_tutor(0, noise=False), progress=False)
    with pytest.raises(DatabaseMismatchError, match="chunk_size: 25 != 50"):
        generate(tmp_path, ["sdh"], trials=N, tutor=default_tutor(0), chunk_size=50, progress=False)
    # the CLI reports it as an error with exit code 2, and leaves the database alone
    assert main(["generate", "--hand", "sdh", "--trials", "25", "--seed", "3", "--out", str(tmp_path),
                 "--quiet"]) == 2
    assert "--overwrite" in capsys.readouterr().err
    assert _rows(load_table(tmp_path, "sdh", stable_only=False)) == ref_rows
    # --overwrite replaces it
    assert main(["generate", "--hand", "sdh", "--trials", "25", "--seed", "3", "--workers", "1", "--out",
                 str(tmp_path), "--quiet", "--overwrite"]) == 0
    assert "sdh: 25 trials in 1 chunks" in capsys.readouterr().out
    table = load_table(tmp_path, "sdh", stable_only=False)
    assert table.num_rows == 25 and _rows(table) != ref_rows[:25]


def test_label_file_overrides_the_tutor(reference, tmp_path):
    _, ref_rows = reference
    stable = [r for r in ref_rows[:CHUNK] if r["status"] == "stable"][:3]
    a, b, c = (r["grasp_id"] for r in stable)
    path = tmp_path / "labels.csv"
    path.write_text(f"grasp_id,pouring,task_playing\n{a},1,0\n{b},,yes\n{c},false,\nsdh-99999999,1,1\n")
    tutor = LabelOverride(default_tutor(0), path)
    assert tutor.to_dict()["labels_file"] == "labels.csv" and tutor.to_dict()["overridden_grasps"] == 4
    generate(tmp_path / "db", ["sdh"], trials=CHUNK, workers=1, tutor=tutor, chunk_size=CHUNK, progress=False)
    rows = {r["grasp_id"]: r for r in _rows(load_table(tmp_path / "db", "sdh", stable_only=False))}
    ref = {r["grasp_id"]: r for r in ref_rows[:CHUNK]}
    expected = {a: {"task_pouring": True, "task_playing": False}, b: {"task_playing": True},
                c: {"task_pouring": False}}
    for gid, row in rows.items():
        want = {**ref[gid], **expected.get(gid, {})}
        assert row == want, gid
    # the same through the CLI
    assert main(["generate", "--hand", "sdh", "--trials", str(CHUNK), "--workers", "1", "--out",
                 str(tmp_path / "cli"), "--labels", str(path), "--quiet"]) == 0
    assert _rows(load_table(tmp_path / "cli", "sdh", stable_only=False)) == list(rows.values())


def test_label_file_errors(tmp_path):
    tasks = ("handover", "pouring")
    bad = tmp_path / "bad.csv"
    bad.write_text("grasp_id,juggling\nsdh-00000001,1\n")
    with pytest.raises(UnknownNameError, match="juggling"):
        read_label_file(bad, tasks)
    bad.write_text("grasp_id,pouring\nsdh-00000001,maybe\n")
    with pytest.raises(CorruptFileError, match=r"row 2, column 'pouring'"):
        read_label_file(bad, tasks)
    bad.write_text("grasp_id,pouring\nsdh-00000001,1\nsdh-00000001,0\n")
    with pytest.raises(CorruptFileError, match="appears 2 times"):
        read_label_file(bad, tasks)
    bad.write_text("id,pouring\nsdh-00000001,1\n")
    with pytest.raises(CorruptFileError, match="no grasp_id column"):
        read_label_file(bad, tasks)
    garbage = tmp_path / "labels.parquet"
    garbage.write_bytes(b"not parquet")
    with pytest.raises(CorruptFileError, match="labels.parquet"):
        read_label_file(garbage, tasks)
    import pandas as pd

    pd.DataFrame({"grasp_id": ["sdh-00000001"], "task_handover": [True]}).to_parquet(garbage)
    assert read_label_file(garbage, tasks) == {"sdh-00000001": {"handover": True}}
    (tmp_path / "labels.txt").write_text("grasp_id,pouring\n")
    with pytest.raises(InvalidInputError, match=".csv or .parquet"):
        read_label_file(tmp_path / "labels.txt", tasks)


def test_bad_arguments_are_refused(tmp_path):
    kw = dict(trials=25, workers=1, tutor=default_tutor(0), progress=False)
    with pytest.raises(UnknownNameError, match="robotiq"):
        generate(tmp_path, ["robotiq"], **kw)
    with pytest.raises(UnknownNameError, match="dask"):
        generate(tmp_path, ["sdh"], executor="dask", **kw)
    with pytest.raises(InvalidInputError, match="multiple of trials_per_instance"):
        generate(tmp_path, ["sdh"], chunk_size=30, **kw)
    with pytest.raises(InvalidInputError, match="workers"):
        generate(tmp_path, ["sdh"], **{**kw, "workers": 0})
    with pytest.raises(InvalidInputError, match="trials"):
        generate(tmp_path, ["sdh"], **{**kw, "trials": -5})
    with pytest.raises(InvalidInputError, match="module:callable"):
        resolve_tutor("taskgrasp_skill.tutor")
    with pytest.raises(UnknownNameError, match="no_such_tutor"):
        resolve_tutor("taskgrasp_skill.tutor:no_such_tutor")
    with pytest.raises(InvalidInputError, match="tasks"):
        generate(tmp_path, ["sdh"], **{**kw, "tutor": lambda r: {}})
    assert not list(tmp_path.rglob("chunk-*"))
    # the factory form: called with the seed
    assert resolve_tutor("taskgrasp_skill.tutor:default_tutor", seed=4).to_dict() == default_tutor(4).to_dict()


def test_concurrent_generate_is_refused(tmp_path):
    lock = HandLock(tmp_path / "sdh")
    try:
        with pytest.raises(DatabaseBusyError, match="another process"):
            generate(tmp_path, ["sdh"], trials=25, workers=1, tutor=default_tutor(0), progress=False)
    finally:
        lock.release()


def test_generate_cli_help_documents_the_options():
    result = subprocess.run([sys.executable, "-m", "taskgrasp_skill", "generate", "--help"], capture_output=True,
                            text=True, timeout=60)
    assert result.returncode == 0
    for option in ("--hand", "--trials", "--workers", "--out", "--executor", "--seed", "--chunk-size",
                   "--overwrite", "--tutor", "--labels", "grasp_id", "--stability", "dexgraspbench"):
        assert option in result.stdout


@pytest.mark.parametrize("workers,trials", [(1, 75), (2, 100)])
def test_ctrl_c_stops_at_once_keeps_the_chunks_and_resumes(reference, tmp_path, workers, trials, taskgrasp_command,
                                                           ctrl_c_when):
    _, ref_rows = reference
    out = tmp_path / "db"
    cmd = taskgrasp_command("generate", "--hand", "sdh", "--trials", trials, "--workers", workers, "--chunk-size",
                            CHUNK, "--out", out, "--quiet")
    env = {**os.environ, "MUJOCO_GL": "egl"}
    code, stderr, workers_seen = ctrl_c_when(cmd, lambda: bool(list_chunks(out / "sdh")), "no chunk written",
                                             60, 5, env=env, cwd=tmp_path)
    assert code == 130, stderr
    assert "Traceback" not in stderr, stderr
    kept = list_chunks(out / "sdh")
    assert 1 <= len(kept) < trials // CHUNK, "the interrupt must land between the first chunk and the end"
    assert f"sdh: kept {len(kept)} of {trials // CHUNK} chunks ({len(kept) * CHUNK} of {trials} trials)" in stderr
    assert "interrupted: stopped at once" in stderr and "to resume, rerun the same command" in stderr
    time.sleep(2)  # a queued chunk the interrupt did not stop would land now
    assert list_chunks(out / "sdh") == kept
    assert not any(alive(int(p)) for p in workers_seen), "worker processes outlived the interrupted generate"
    result = subprocess.run(cmd, capture_output=True, text=True, env=env, timeout=120, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    assert f"{len(kept)} already done, {trials // CHUNK - len(kept)} written" in result.stdout
    assert not [p.name for p in (out / "sdh").iterdir() if p.name.endswith(".tmp")]
    assert _rows(load_table(out, "sdh", stable_only=False)) == ref_rows[:trials]  # nothing lost or duplicated


def test_refused_arguments_create_nothing_and_remove_nothing(tmp_path):
    kw = dict(trials=25, workers=1, tutor=default_tutor(0), progress=False)
    with pytest.raises(InvalidInputError, match="multiple of trials_per_instance"):
        generate(tmp_path / "new", ["sdh"], chunk_size=30, **kw)
    assert not (tmp_path / "new").exists()
    assert main(["generate", "--hand", "sdh", "--trials", "25", "--chunk-size", "30", "--out",
                 str(tmp_path / "cli")]) == 2
    assert not (tmp_path / "cli").exists()
    (tmp_path / "empty").mkdir()
    with pytest.raises(InvalidInputError, match="multiple of trials_per_instance"):
        generate(tmp_path / "empty", ["sdh"], chunk_size=30, **kw)
    assert (tmp_path / "empty").is_dir()  # it was there before
    # a failure after the hand folder was made (another process holds a lock) leaves the new database folder out
    lock = HandLock(tmp_path / "busy" / "human")
    try:
        with pytest.raises(DatabaseBusyError):
            generate(tmp_path / "busy", ["sdh", "human"], **kw)
    finally:
        lock.release()
    assert sorted(p.name for p in (tmp_path / "busy").iterdir()) == ["human"]


def test_an_output_folder_that_is_a_file_is_refused_up_front(tmp_path, capsys):
    afile = tmp_path / "afile"
    afile.write_text("keep me")
    assert main(["generate", "--hand", "sdh", "--trials", "25", "--out", str(afile), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert f"taskgrasp generate: error: --out '{afile}'" in err and "not a folder" in err
    (tmp_path / "db").mkdir()
    (tmp_path / "db" / "sdh").write_text("not a folder")
    with pytest.raises(InvalidInputError, match=r"sdh database folder .*not a folder"):
        generate(tmp_path / "db", ["sdh"], trials=25, workers=1, tutor=default_tutor(0), progress=False)
    assert afile.read_text() == "keep me" and (tmp_path / "db" / "sdh").read_text() == "not a folder"


def test_the_cli_offers_the_trials_stability_protocols():
    from taskgrasp_skill.cli.database import STABILITY_CHOICES
    from taskgrasp_skill.trials import STABILITY_PROTOCOLS

    assert STABILITY_CHOICES == STABILITY_PROTOCOLS


def test_a_default_database_holds_the_trials_as_run_without_the_option(reference):
    """The database made with the default settings: the rows, schema and settings of the trials run directly
    (no DexGraspBench test, no dgb_* column, no "stability" in its settings)."""
    from taskgrasp_skill.database import read_metadata, records_to_table
    from taskgrasp_skill.trials import run_trials

    ref_dir, ref_rows = reference
    tutor = default_tutor(0)
    direct = records_to_table(run_trials("sdh", range(CHUNK), tutor=tutor), "sdh", tutor.tasks)
    assert _rows(direct) == ref_rows[:CHUNK]
    table = load_table(ref_dir, "sdh", stable_only=False)
    assert table.schema.remove_metadata() == direct.schema
    assert not [c for c in table.column_names if c.startswith("dgb_")]
    meta = read_metadata(ref_dir / "sdh")
    assert "stability" not in meta["trial_config"] and "dexgraspbench" not in meta["trial_config"]


def _wilson(k: int, n: int, z: float = 1.959963984540054) -> tuple[float, float]:
    """The 95% Wilson score interval, from its formula."""
    p = k / n
    centre, half = p + z * z / (2 * n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return (centre - half) / (1 + z * z / n), (centre + half) / (1 + z * z / n)


def test_the_stability_option_through_the_cli_then_stats_and_resume_refused(reference, tmp_path, capsys):
    """`generate --stability dexgraspbench` reaches the trials: our columns as in the default database, the
    verdicts in dgb_*, the rates in `stats`; resuming across the setting is refused unless --overwrite."""
    ref_dir, ref_rows = reference
    out = tmp_path / "dgb"
    cmd = ["generate", "--hand", "sdh", "--trials", str(CHUNK), "--workers", "1", "--out", str(out), "--quiet"]
    assert main(cmd + ["--stability", "dexgraspbench"]) == 0
    table = load_table(out, "sdh", stable_only=False)
    assert _rows(table.drop(["dgb_success", "dgb_delta_pos", "dgb_delta_angle"])) == ref_rows[:CHUNK]
    verdicts = table.column("dgb_success").to_pylist()
    featured = [v is not None for v in table.column("obcl").to_pylist()]
    assert [v is not None for v in verdicts] == featured and any(featured)
    for v, pos, deg in zip(verdicts, table.column("dgb_delta_pos").to_pylist(),
                           table.column("dgb_delta_angle").to_pylist()):
        assert (pos is None) == (deg is None) == (v is None)
        assert v is None or v == (pos < 0.05 and deg < 15.0)
    capsys.readouterr()
    assert main(["stats", str(out)]) == 0
    printed = capsys.readouterr().out
    n = sum(featured)
    k = sum(bool(v) for v in verdicts)
    ours = sum(f and s == "stable" for f, s in zip(featured, table.column("status").to_pylist()))
    line = next(l for l in printed.splitlines() if l.startswith("sdh ") and " of " in l)
    dgb_cell, our_cell = (f"{c} of {n}  {100 * c / n:.1f}%  [{100 * _wilson(c, n)[0]:.1f}, "
                          f"{100 * _wilson(c, n)[1]:.1f}]" for c in (k, ours))
    assert line.index(dgb_cell) < line.rindex(our_cell)  # DexGraspBench's rate, then ours beside it
    assert "DexGraspBench" in printed and "BODex" in printed
    assert main(["stats", str(ref_dir)]) == 0
    assert "DexGraspBench" not in capsys.readouterr().out  # no verdicts, no section
    # without the option, or the reverse, the database has other settings
    assert main(cmd) == 2
    err = capsys.readouterr().err
    assert "trial_config.stability" in err and "--overwrite" in err
    shutil.copytree(ref_dir / "sdh", tmp_path / "plain" / "sdh")
    from taskgrasp_skill.trials import TrialConfig

    with pytest.raises(DatabaseMismatchError, match=r"trial_config\.stability: None != \{'dexgraspbench'"):
        generate(tmp_path / "plain", ["sdh"], trials=N, config=TrialConfig(stability=("dexgraspbench",)),
                 tutor=default_tutor(0), progress=False)
    assert main(cmd + ["--overwrite"]) == 0
    table = load_table(out, "sdh", stable_only=False)
    assert "dgb_success" not in table.column_names and _rows(table) == ref_rows[:CHUNK]
