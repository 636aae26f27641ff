"""Practice and learning from it: the experience table survives a kill, reruns alike, and what the robot
learns online equals a training on the same grasps in one go."""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest

from taskgrasp_skill.database import generate
from taskgrasp_skill.envs import make_imitation_env
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError
from taskgrasp_skill.features import TASKS
from taskgrasp_skill.loop import episode_experience, run_episode
from taskgrasp_skill.model_files import HandModels, default_models_dir, load_demos
from taskgrasp_skill.practice import load_experience, run_practice
from taskgrasp_skill.practice.experience import experience_targets, table_experiences
from taskgrasp_skill.skill import LIFT_HELD, Experience, TaskGraspSkill, affords
from taskgrasp_skill.skill.experience import learn
from taskgrasp_skill.train import train_models

EPISODES, TRIES = 3, 3


def _cmd(out) -> list[str]:
    return [sys.executable, "-m", "taskgrasp_skill", "practice", "--robot", "sdh", "--episodes", str(EPISODES),
            "--tries", str(TRIES), "--workers", "2", "--out", str(out), "--quiet"]


@pytest.fixture(scope="module")
def practised(tmp_path_factory):
    """An uninterrupted in-process practice of the SDH-like hand (one worker)."""
    out = tmp_path_factory.mktemp("practice")
    run_practice(out, ("sdh",), EPISODES, workers=1, tries=TRIES, progress=False)
    return out


def test_practice_records_what_the_arm_did(practised):
    table = load_experience(practised, "sdh")
    df = table.to_pandas()
    assert set(df["seed"]) == {200_000, 200_001, 200_002} and (df.groupby("seed").size() <= TRIES).all()
    assert len(df) >= EPISODES  # every episode had a reachable, closed grasp to try
    # held is the physics' verdict: risen LIFT_HELD or more with the hand
    assert (df.loc[df["held"], "lifted"] >= LIFT_HELD).all()
    assert (df.loc[~df["held"], "lifted"] < LIFT_HELD).all() or not df["held"].all()
    touched = df["palm_offset"].notna()
    assert (df.loc[touched, "short"].abs() <= df.loc[touched, "palm_offset"] + 1e-12).all()  # a projection
    for t in TASKS:  # a grasp without contact has no verdict; a held one always has one
        assert df.loc[df["held"], f"task_{t}"].notna().all()
    # T of a task is 1 exactly where the grasp held and the tutor found it affording
    for t in TASKS:
        expected = (df["held"] & df[f"task_{t}"].fillna(False).astype(bool)).astype(int).to_numpy()
        np.testing.assert_array_equal(experience_targets(table, t), expected)


def test_killed_practice_resumes_and_equals_an_uninterrupted_one(practised, tmp_path, kill_when):
    out = tmp_path / "exp"
    env = {**os.environ, "MUJOCO_GL": "egl"}
    workers = kill_when(_cmd(out), lambda: list(out.glob("sdh/episode-*.parquet")), "an episode written", 120,
                        env=env, cwd=tmp_path)
    kept = {p.name: p.read_bytes() for p in (out / "sdh").glob("episode-*.parquet")}
    assert 1 <= len(kept) < EPISODES, "the kill must land between the first episode and the end"
    assert workers and not list((out / "sdh").glob("*.tmp*")), "a half-written file was left behind"
    result = subprocess.run(_cmd(out), capture_output=True, text=True, env=env, timeout=300, cwd=tmp_path)
    assert result.returncode == 0, result.stderr
    for name, data in kept.items():  # what was written before the kill is left as it was
        assert (out / "sdh" / name).read_bytes() == data
    resumed, reference = load_experience(out, "sdh"), load_experience(practised, "sdh")
    assert resumed.equals(reference)  # two workers, killed and resumed, give the one-worker run's rows


def test_a_damaged_or_foreign_experience_file_is_refused(practised, tmp_path):
    import shutil

    out = tmp_path / "copy"
    shutil.copytree(practised, out)
    path = sorted((out / "sdh").glob("episode-*.parquet"))[0]
    table = pq.read_table(path)
    pq.write_table(table.drop(["held"]).replace_schema_metadata(table.schema.metadata), path)
    with pytest.raises(CorruptFileError, match="wrong schema"):
        load_experience(out, "sdh")
    path.write_bytes(b"PAR1 not a parquet file")
    with pytest.raises(CorruptFileError, match=path.name):
        load_experience(out, "sdh")
    with pytest.raises(InvalidInputError, match="no practice of the armar hand"):
        load_experience(out, "armar")
    with pytest.raises(InvalidInputError, match="other settings"):
        run_practice(practised, ("sdh",), 1, tries=TRIES + 1, progress=False)


@pytest.fixture(scope="module")
def small_db(tmp_path_factory):
    out = tmp_path_factory.mktemp("db")
    generate(out, hands=["sdh"], trials=300, workers=1, progress=False)
    return out


def _cpts(models: HandModels, task: str) -> dict[str, np.ndarray]:
    net = models.networks[task]
    return {n: net.bn_.cpt(n).toarray() for n in net.variables_}


def test_learning_online_equals_training_on_the_experience_in_one_go(practised, small_db, tmp_path):
    manifest = train_models(small_db, tmp_path / "once", hands=["sdh"], progress=False, experience=practised)
    train_models(small_db, tmp_path / "online", hands=["sdh"], progress=False)
    table = load_experience(practised, "sdh")
    assert manifest["hands"]["sdh"]["experience"] == {"grasps": table.num_rows, "weight": 1.0}
    once = HandModels.load(tmp_path / "once" / "sdh" / "full", "sdh")
    online = HandModels.load(tmp_path / "online" / "sdh" / "full", "sdh")
    before = {t: _cpts(online, t) for t in TASKS}
    for experience in table_experiences(table, "sdh"):  # one executed grasp at a time, as the skill learns
        assert learn(online, experience) == TASKS
    for t in TASKS:
        for name, cpt in _cpts(once, t).items():
            np.testing.assert_allclose(_cpts(online, t)[name], cpt, rtol=0, atol=1e-12)
    assert any(not np.allclose(before[t]["T"], _cpts(online, t)["T"]) for t in TASKS)


def test_the_skill_learns_from_an_executed_grasp(practised):
    skill = TaskGraspSkill("sdh", seed=0)  # the shipped networks, with their counts
    features = table_experiences(load_experience(practised, "sdh"), "sdh")[0].features
    net = skill.robot_models.networks["pouring"]
    p0 = affords(net, features)
    works = bool(p0 < 0.5)  # teach it the opposite of what it expects
    for _ in range(50):
        assert skill.learn(Experience(features, held=True, labels={"pouring": works})) == ("pouring",)
    p1 = affords(skill.robot_models.networks["pouring"], features)
    assert (p1 > p0) if works else (p1 < p0)
    with pytest.raises(InvalidInputError, match="Experience"):
        skill.learn({"held": True})
    with pytest.raises(InvalidInputError, match="weight"):
        skill.learn(Experience(features, held=True, labels={"pouring": True}), weight=0.0)
    with pytest.raises(InvalidInputError, match="features"):
        skill.learn(Experience({"obcl": "mug"}, held=True, labels={"pouring": True}))


def test_an_episode_gives_the_skill_its_executed_grasp_to_learn_from():
    skill = TaskGraspSkill("sdh", policy="bn", seed=0)
    env = make_imitation_env("sdh", seed=1000, demos=load_demos(default_models_dir()))
    outcome = run_episode(env, skill, 0)
    env.close()
    experience = episode_experience(skill, outcome)
    assert experience.features is skill.plan.grasp.features  # what it perceived before acting
    assert experience.held == outcome.held and experience.labels == {outcome.true_task: outcome.task_satisfied}
    assert skill.learn(experience) == (outcome.true_task,)  # only the demonstrated task's verdict is known
    with pytest.raises(InvalidInputError, match="last plan"):
        episode_experience(skill, dataclasses.replace(outcome, chosen_object="teapot9"))
