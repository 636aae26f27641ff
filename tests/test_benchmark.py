"""`taskgrasp benchmark`: the protocol's statistics, the sealed splits, a resumable run and its report."""

from __future__ import annotations

import json
import math
from pathlib import Path

import pandas as pd
import pytest
from scipy.stats import binom

from taskgrasp_skill.benchmark import (SPLITS, BenchmarkConfig, episode_path, loss_cause, mcnemar_exact,
                                       run_benchmark, wilson, write_report)
from taskgrasp_skill.benchmark.protocol import PRACTICE_SEEDS
from taskgrasp_skill.exceptions import InvalidInputError, UnknownNameError
from taskgrasp_skill.model_files import default_models_dir
from taskgrasp_skill.tutor import AFFORDING_CLASSES

REFERENCE = Path(__file__).resolve().parents[1] / "scripts" / "reference" / "outcomes_seeds_1000_1019.json"
pytestmark = pytest.mark.skipif(not (default_models_dir() / "manifest.json").exists(), reason="no shipped models")


def test_the_intervals_and_the_paired_test_against_their_formulas():
    z = 1.959963984540054
    for k, n in ((0, 5), (3, 10), (19, 20), (50, 100)):
        p = k / n  # Wilson's score interval, written out
        centre, half = (p + z * z / (2 * n)) / (1 + z * z / n), z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
        assert wilson(k, n) == pytest.approx((max(0.0, centre - half), min(1.0, centre + half)), abs=1e-9)
    for wins, losses in ((0, 0), (3, 0), (7, 2), (10, 10)):
        n = wins + losses  # exact McNemar: twice the binomial tail of the rarer discordant outcome, at most 1
        expected = 1.0 if n == 0 else min(1.0, 2 * sum(binom.pmf(i, n, 0.5) for i in range(min(wins, losses) + 1)))
        assert mcnemar_exact(wins, losses) == pytest.approx(expected, rel=1e-9)


def test_a_failure_is_put_down_to_its_first_cause():
    ok = dict(success=False, inferred_task="pouring", true_task="pouring", object_class="mug", grasp_feasible=True,
              affording_simulated=3, chosen_affording=True, held=True)
    cases = [({}, "executed_otherwise"), ({"held": False}, "dropped"), ({"chosen_affording": False}, "passed_over"),
             ({"affording_simulated": 0}, "unavailable"), ({"grasp_feasible": False}, "unreachable"),
             ({"object_class": "hammer"}, "object"), ({"inferred_task": "tool_use"}, "goal")]
    for change, cause in cases:
        assert loss_cause(ok | change, AFFORDING_CLASSES) == cause
    assert loss_cause(ok | {"success": True}, AFFORDING_CLASSES) is None


def test_the_splits_are_sealed_from_each_other_and_bad_settings_refused():
    assert not set(SPLITS["dev"]) & set(SPLITS["test"])
    assert range(1000, 5100) == SPLITS["dev"][: 4100]  # the ranges settings were chosen on are development ranges
    assert BenchmarkConfig(split="test", episodes=3).seeds == SPLITS["test"][:3]
    with pytest.raises(UnknownNameError, match="held_out"):
        BenchmarkConfig(split="held_out")
    with pytest.raises(InvalidInputError, match="episodes"):
        BenchmarkConfig(episodes=0)
    with pytest.raises(InvalidInputError, match="distinct"):
        BenchmarkConfig(policies=("bn", "bn"))
    with pytest.raises(UnknownNameError, match="shadow"):
        BenchmarkConfig(robots=("shadow",))
    with pytest.raises(UnknownNameError, match="kitchen"):
        BenchmarkConfig(scene="kitchen")
    assert not set(PRACTICE_SEEDS) & (set(SPLITS["dev"]) | set(SPLITS["test"]))  # practice never meets a split


def test_a_run_reproduces_the_recorded_episodes_resumes_and_reports(tmp_path):
    """bn-rehearse on the dev split's first seed is the recorded episode (scripts/reference, recorded before the
    benchmark existed); a rerun with one more episode runs only that one; the report and tables follow."""
    out = tmp_path / "run"
    with pytest.raises(UnknownNameError, match="grasp policy"):
        run_benchmark(out, BenchmarkConfig(robots=("sdh",), policies=("greedy",), split="dev", episodes=1))
    assert not out.exists()  # refused before anything was made
    first = BenchmarkConfig(robots=("sdh",), policies=("bn-rehearse", "taskgrasp_skill.skill.policy:check_choice"),
                            split="dev", episodes=1)
    held_out = default_models_dir() / "demos.json"  # the reference's demonstrations
    rows = run_benchmark(out, first, progress=False, demos=held_out)
    recorded = json.loads(REFERENCE.read_text())["sdh"][0]
    mine = next(r for r in rows if r["policy"] == "bn-rehearse")
    for key in ("true_task", "inferred_task", "chosen_object", "grasp_probability", "lifted", "held", "success",
                "affording_simulated", "chosen_affording", "rehearsed_held"):
        assert mine[key] == recorded[key], key
    kept = episode_path(out, ("sdh", "bn-rehearse", 1000)).stat().st_mtime_ns
    rows = run_benchmark(out, BenchmarkConfig(robots=("sdh",), policies=first.policies, split="dev", episodes=2),
                         progress=False, demos=held_out)
    assert len(rows) == 4 and episode_path(out, ("sdh", "bn-rehearse", 1000)).stat().st_mtime_ns == kept
    assert {r["seed"] for r in rows} == {1000, 1001}
    with pytest.raises(InvalidInputError, match="split"):
        run_benchmark(out, BenchmarkConfig(robots=("sdh",), split="test", episodes=1), progress=False)
    with pytest.raises(InvalidInputError, match="scene"):  # the episodes so far were on the staged table
        run_benchmark(out, BenchmarkConfig(robots=("sdh",), policies=first.policies, split="dev", episodes=2,
                                           scene="natural"), progress=False, demos=held_out)
    with pytest.raises(InvalidInputError, match="demos"):  # the dev split's own demonstrations, not the reference's
        run_benchmark(out, BenchmarkConfig(robots=("sdh",), policies=first.policies, split="dev", episodes=2),
                      progress=False)
    config = BenchmarkConfig(robots=("sdh",), policies=first.policies, split="dev", episodes=2)
    report = write_report(out, rows, config, {"workers": 1, "cores": 1, "probe_steps": 10, "probe_before": 1.0,
                                              "probe_after": 1.0})
    text = report.read_text()
    assert "## sdh, policy bn-rehearse" in text and "McNemar" in text and "95%" in text
    table = pd.read_parquet(out / "outcomes.parquet")
    assert len(table) == 4 and set(table["policy"]) == set(first.policies)
    assert (out / "success.png").stat().st_size > 10_000


def test_ctrl_c_stops_a_run_at_once_and_keeps_the_finished_episodes(tmp_path, taskgrasp_command, ctrl_c_when,
                                                                     process_alive):
    """Ctrl-C ends `taskgrasp benchmark` with 130 without waiting for the episodes in flight: none lands after."""
    import os
    import time

    out = tmp_path / "run"
    cmd = taskgrasp_command("benchmark", "--robot", "sdh", "--policy", "random", "--split", "dev", "--episodes", 6,
                            "--workers", 2, "--out", out, "--quiet")
    code, stderr, workers = ctrl_c_when(cmd, lambda: bool(list(out.glob("episodes/*/*/*.json"))),
                                        "no episode finished", 120, 20, env={**os.environ, "MUJOCO_GL": "egl"})
    assert code == 130, stderr
    kept = sorted(out.glob("episodes/*/*/*.json"))
    assert 1 <= len(kept) < 6 and f"{len(kept)} finished episodes kept" in stderr and "rerun the same command" in stderr
    time.sleep(3)  # an episode in flight that the interrupt did not stop would land now
    assert sorted(out.glob("episodes/*/*/*.json")) == kept
    assert workers and not any(process_alive(int(p)) for p in workers), "worker processes outlived the interrupted run"
