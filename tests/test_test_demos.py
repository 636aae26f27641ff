"""The benchmark's demonstrations: human trials past the training database, drawn by the tutor's rules."""

from __future__ import annotations

import json

import pyarrow as pa
import pytest

from taskgrasp_skill.benchmark.demos import (DEMO_TRIALS, FIRST_UNSEEN, demonstrates, demonstration_counts,
                                             select_demonstrations, write_demonstrations)
from taskgrasp_skill.database import load_table
from taskgrasp_skill.database.generate import DEFAULT_TRIALS, generate
from taskgrasp_skill.database.schema import row_to_record
from taskgrasp_skill.exceptions import InvalidInputError
from taskgrasp_skill.model_files import default_models_dir, read_demos
from taskgrasp_skill.trials import run_trials
from taskgrasp_skill.tutor import AFFORDING_CLASSES, DEFAULT_RULES, Tutor


@pytest.fixture(scope="module")
def unseen_db(tmp_path_factory):
    out = tmp_path_factory.mktemp("unseen")
    generate(out, hands=["human"], trials=200, workers=1, progress=False, first_trial=FIRST_UNSEEN)
    return out


def test_a_database_from_a_first_trial_holds_exactly_those_trials(unseen_db, tmp_path):
    table = load_table(unseen_db, "human", stable_only=False)
    assert sorted(table.column("trial").to_pylist()) == list(range(FIRST_UNSEEN, FIRST_UNSEEN + 200))
    assert FIRST_UNSEEN == DEFAULT_TRIALS["human"]  # past every trial of the default (training) database
    # the same trials as run on their own, outside the database machinery
    direct = {r.grasp_id: r for r in run_trials("human", range(FIRST_UNSEEN, FIRST_UNSEEN + 25))}
    for row in table.filter(pa.compute.less(table.column("trial"), FIRST_UNSEEN + 25)).to_pylist():
        rec = direct[row["grasp_id"]]
        assert row["status"] == rec.status and row["object_class"] == rec.object_class
        assert row["object_T_palm"] == pytest.approx(list(rec.object_T_palm.ravel()), abs=0)
    with pytest.raises(InvalidInputError, match="multiple of the chunk size"):
        generate(tmp_path / "odd", hands=["human"], trials=100, workers=1, progress=False, first_trial=150)
    with pytest.raises(InvalidInputError, match="non-negative"):
        generate(tmp_path / "neg", hands=["human"], trials=100, workers=1, progress=False, first_trial=-100)


def test_demonstrations_show_their_task_by_the_rules_and_share_only_handover(unseen_db, tmp_path):
    assert demonstrates({"pouring": True, "handover": True, "dish_washing": False}, "pouring")
    assert not demonstrates({"pouring": True, "handover": True}, "handover")
    assert not demonstrates({"pouring": True, "dish_washing": True}, "pouring")
    tasks = ("handover", "tool_use")  # the tasks 200 trials are sure to hold
    entries = select_demonstrations(unseen_db, per_task=6, tasks=tasks)
    rows = {r["grasp_id"]: r for r in load_table(unseen_db, "human", stable_only=True).to_pylist()}
    exact = Tutor({t: DEFAULT_RULES[t] for t in tasks}, noise=None)  # the tasks the draw knows of
    for e in entries:
        row = rows[e["grasp_id"]]
        assert row["trial"] >= FIRST_UNSEEN and row["status"] == "stable"
        labels = exact(row_to_record(row))
        assert labels[e["task"]] and all(t == "handover" for t, on in labels.items() if on and t != e["task"])
        assert e["object_class"] in AFFORDING_CLASSES[e["task"]]
    counts = demonstration_counts(entries)
    assert set(counts) == set(tasks) and all(sum(c.values()) <= 6 for c in counts.values())
    path = tmp_path / "demos.json"
    write_demonstrations(path, entries)
    assert [d.grasp_id for d in read_demos(path)] == [e["grasp_id"] for e in entries]
    assert select_demonstrations(unseen_db, per_task=6, tasks=tasks) == entries  # seeded


def test_the_training_database_and_the_other_split_cannot_give_demonstrations(unseen_db, tmp_path):
    generate(tmp_path / "seen", hands=["human"], trials=100, workers=1, progress=False)
    with pytest.raises(InvalidInputError, match="--first-trial 15000"):
        select_demonstrations(tmp_path / "seen")
    with pytest.raises(InvalidInputError, match="--first-trial 30000"):
        select_demonstrations(unseen_db, split="dev", tasks=("handover",))  # the test split's trials
    assert DEMO_TRIALS["test"].stop == DEMO_TRIALS["dev"].start and DEMO_TRIALS["test"].start == FIRST_UNSEEN


@pytest.mark.parametrize("split", ["test", "dev"])
def test_the_shipped_demonstrations_are_unseen_and_cover_every_affording_class(split):
    entries = json.loads((default_models_dir() / f"demos_{split}.json").read_text())
    held_out = {e["grasp_id"] for e in json.loads((default_models_dir() / "demos.json").read_text())}
    assert not held_out & {e["grasp_id"] for e in entries}
    assert all(int(e["grasp_id"].split("-")[1]) in DEMO_TRIALS[split] for e in entries)
    counts = demonstration_counts(entries)
    for task, classes in AFFORDING_CLASSES.items():
        assert sum(counts[task].values()) >= 50, task
        assert set(counts[task]) == set(classes), task
