"""The benchmark's own policies (klr, oracle), the KLR files they load, and the Ray executor."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from sklearn.metrics import roc_auc_score

from taskgrasp_skill.baselines import KernelLogisticRegression
from taskgrasp_skill.baselines.task_klr import TaskKLR, klr_matrix
from taskgrasp_skill.benchmark import BenchmarkConfig, run_benchmark
from taskgrasp_skill.benchmark.policies import KLRPolicy, benchmark_policy, oracle
from taskgrasp_skill.database import balanced_dataset, load_table, table_features
from taskgrasp_skill.database.generate import generate
from taskgrasp_skill.exceptions import CorruptFileError, UnknownNameError
from taskgrasp_skill.features import TASKS, features_for
from taskgrasp_skill.hands import ROBOT_HAND_NAMES, get_hand
from taskgrasp_skill.envs.factory import make_imitation_env
from taskgrasp_skill.loop import run_episode
from taskgrasp_skill.model_files import default_models_dir, load_demos
from taskgrasp_skill.skill import TaskGraspSkill
from taskgrasp_skill.train import train_models
from taskgrasp_skill.train_klr import klr_path, train_klr_models

REFERENCE = Path(__file__).resolve().parents[1] / "scripts" / "reference" / "outcomes_seeds_1000_1019.json"
shipped = pytest.mark.skipif(not (default_models_dir() / "manifest.json").exists(), reason="no shipped models")


def _features(n: int, seed: int) -> dict[str, np.ndarray]:
    rng = np.random.default_rng(seed)
    return {"obcl": rng.choice(["bottle", "mug", "hammer"], n), "size": rng.normal(size=(n, 3)),
            "fvol": rng.uniform(size=n)}


def test_a_saved_klr_scores_as_the_fitted_one_and_a_broken_file_is_refused(tmp_path):
    feats = _features(120, 0)
    y = (feats["size"][:, 0] + (feats["obcl"] == "mug") > 0.3).astype(int)
    names = ("obcl", "size", "fvol")
    model = KernelLogisticRegression(eta=0.01, bandwidth=2.0, method="nystroem", n_components=30,
                                     random_state=0).fit(klr_matrix(feats, names), y)
    TaskKLR(names, model).save(tmp_path / "t.npz")
    loaded = TaskKLR.load(tmp_path / "t.npz")
    test = _features(10, 1)
    expected = model.predict_proba(klr_matrix(test, names))[:, 1]
    np.testing.assert_array_equal(loaded.model.predict_proba(klr_matrix(test, names))[:, 1], expected)
    got = [loaded.affords({k: v[i] for k, v in test.items()}) for i in range(10)]
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-12)  # one row at a time: BLAS rounds otherwise
    (tmp_path / "bad.npz").write_bytes(b"not an npz")
    with pytest.raises(CorruptFileError, match="bad.npz"):
        TaskKLR.load(tmp_path / "bad.npz")


def test_train_fits_a_klr_per_robot_task_that_ranks_its_own_training_labels(tmp_path):
    db = tmp_path / "db"
    generate(db, hands=["sdh"], trials=300, workers=1, progress=False)
    train_models(db, tmp_path / "m", hands=["sdh"], tasks=("handover", "tool_use"), progress=False)
    manifest = train_klr_models(db, tmp_path / "m", ["sdh"], tasks=("handover", "tool_use"), progress=False)
    assert set(manifest["hands"]["sdh"]["klr"]) == {"handover", "tool_use"}
    klr = KLRPolicy(tmp_path / "m").classifier("sdh", "tool_use")
    assert klr.names == tuple(f.name for f in features_for(get_hand("sdh").dof))
    assert klr_path(tmp_path / "m", "sdh", "tool_use").is_file()
    bal = balanced_dataset(load_table(db, "sdh", stable_only=True, labelled_only=True), "sdh", "tool_use", seed=0,
                           shortfall="subsample")
    feats = table_features(bal, "sdh", "tool_use")
    scores = [klr.affords({n: feats[n][i] for n in klr.names}) for i in range(len(bal))]
    assert roc_auc_score(feats["T"], scores) > 0.8  # the tutor's labels, ranked by sklearn's AUC


@shipped
def test_the_benchmark_knows_its_policies_and_refuses_others():
    assert isinstance(benchmark_policy("klr", default_models_dir()), KLRPolicy)
    assert benchmark_policy("oracle", default_models_dir()) is oracle
    for hand in ROBOT_HAND_NAMES:  # the klr policy's classifiers ship with the models
        for task in TASKS:
            names = KLRPolicy(default_models_dir()).classifier(hand, task).names
            assert names == tuple(f.name for f in features_for(get_hand(hand).dof))
    with pytest.raises(UnknownNameError, match="oracle"):
        benchmark_policy("greedy", default_models_dir())


@shipped
def test_the_oracle_finds_the_affording_grasp_bn_passed_over(tmp_path):
    """Armar, dev seed 1005: BN^R's rehearsed choice held but did not afford handover though two simulated grasps
    did (the recorded episode); the oracle executes one the tutor's rules accept."""
    recorded = json.loads(REFERENCE.read_text())["armar"][5]
    assert not recorded["success"] and recorded["affording_simulated"] > 0 and not recorded["chosen_affording"]
    env = make_imitation_env("armar", seed=1005, demos=load_demos(default_models_dir()))
    skill = TaskGraspSkill("armar", policy=oracle)
    skill.seed(1005)  # as the benchmark's runner seeds each episode
    row = run_episode(env, skill, 1005).to_dict()
    env.close()
    assert row["true_task"] == recorded["true_task"] and row["chosen_object"] == recorded["chosen_object"]
    assert row["success"]  # held, and the tutor's rules accept the executed grasp


@shipped
def test_ray_runs_the_same_episodes_as_the_process_pool(tmp_path):
    pytest.importorskip("ray")
    config = BenchmarkConfig(robots=("sdh",), policies=("bn",), split="dev", episodes=2)
    by_pool = run_benchmark(tmp_path / "p", config, workers=2, progress=False)
    by_ray = run_benchmark(tmp_path / "r", config, workers=2, progress=False, executor="ray")
    timings = ("wall_seconds", "seconds")
    assert len(by_pool) == len(by_ray) == 2
    for a, b in zip(by_pool, by_ray):
        assert {k: v for k, v in a.items() if k not in timings} == {k: v for k, v in b.items() if k not in timings}
