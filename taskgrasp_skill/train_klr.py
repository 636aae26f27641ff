"""The paper's KLR baseline for each robot hand and task, trained beside the networks for the `klr` grasp policy.

Each (robot hand, task) gets a `TaskKLR` over every Fig. 9 feature, fitted by Algorithm VI.2's cross-validated
grid (eta, bandwidth) on the same balanced set the hand's `select` network learns from, and saved as
`OUT/<hand>/klr/<task>.npz`; the manifest's hand entry records each one's chosen parameters as `klr`.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from tqdm import tqdm

from taskgrasp_skill.baselines.klr import KLRCV
from taskgrasp_skill.baselines.task_klr import TaskKLR, fitted_model, klr_matrix
from taskgrasp_skill.database import balanced_dataset, load_table, table_features
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, check_name
from taskgrasp_skill.features import TASKS, features_for
from taskgrasp_skill.hands import ROBOT_HAND_NAMES, get_hand
from taskgrasp_skill.io import atomic_write_text, check_output_dir
from taskgrasp_skill.model_files import MANIFEST
from taskgrasp_skill.train import TrainConfig

KLR_ETAS = (1e-3, 1e-2, 1e-1, 1.0)  # the experiments' grid (EvalConfig), so the policy's KLR is the paper's
KLR_BANDWIDTH_FACTORS = (0.5, 1.0, 2.0, 4.0)  # times sqrt(n_features): inputs are standardised
KLR_COMPONENTS = 100  # Nystroem landmarks, as in the experiments
KLR_CV = 5  # folds: each fold still holds dozens of the rarest task's positives


def klr_path(models_dir: str | Path, hand: str, task: str) -> Path:
    """Where a hand's KLR for a task is saved."""
    return Path(models_dir) / hand / "klr" / f"{task}.npz"


def fit_task_klr(features: dict[str, np.ndarray], names: Sequence[str], seed: int) -> tuple[TaskKLR, dict]:
    """A TaskKLR on the features' `names` and labels `T`, by the cross-validated grid; with its chosen parameters."""
    X, y = klr_matrix(features, names), np.asarray(features["T"], dtype=np.int64)
    folds = min(KLR_CV, int(np.bincount(y, minlength=2).min()))  # a small database's rare task: fewer folds
    if folds < 2:
        raise InvalidInputError(f"KLR needs at least 2 positives and 2 negatives of the task; got {np.bincount(y)}")
    bandwidths = tuple(float(f * np.sqrt(X.shape[1])) for f in KLR_BANDWIDTH_FACTORS)
    est = KLRCV(etas=KLR_ETAS, bandwidths=bandwidths, cv=folds, method="nystroem",
                n_components=min(KLR_COMPONENTS, len(y) // 2), random_state=seed).fit(X, y)
    return TaskKLR(names, fitted_model(est)), dict(est.best_params_)


def train_klr_models(db_dir: str | Path, out_dir: str | Path, hands: Sequence[str] = ROBOT_HAND_NAMES,
                     tasks: Sequence[str] = TASKS, seed: int = 0, progress: bool = True,
                     config: TrainConfig = TrainConfig()) -> dict:
    """Fit and save every (robot hand, task) KLR, and record them in the models folder's manifest.

    Raises:
        UnknownNameError: a hand that is not a robot hand.
        CorruptFileError: the models folder has no manifest (`train_models` writes it first).
    """
    for h in hands:
        check_name("robot hand", h, ROBOT_HAND_NAMES)
    out = check_output_dir(out_dir, "models folder")
    path = out / MANIFEST
    try:
        manifest = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CorruptFileError(f"cannot read {path} (train the networks first): {exc}") from exc
    bar = tqdm(total=len(hands) * len(tasks), desc="train klr", unit="task", disable=not progress)
    for hand in hands:
        if hand not in manifest.get("hands", {}):
            raise InvalidInputError(f"the models folder {out} has no {hand} networks: train them first")
        table = load_table(db_dir, hand, stable_only=True, labelled_only=True)
        names = [f.name for f in features_for(get_hand(hand).dof)]
        entry = {}
        for task in tasks:
            bal = balanced_dataset(table, hand, task, seed=seed, shortfall="subsample",
                                   same_class_negatives=config.robot_same_class_negatives)
            klr, params = fit_task_klr(table_features(bal, hand, task), names, seed)
            klr.save(klr_path(out, hand, task))
            entry[task] = {"n": int(len(bal)), **params}
            bar.update()
        manifest["hands"][hand]["klr"] = entry
    bar.close()
    atomic_write_text(path, json.dumps(manifest, indent=1))
    return manifest
