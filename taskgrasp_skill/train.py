"""Training the hand-specific task networks from a grasp database (the paper's Algorithm VI.1 + Section IV-B).

For each (hand, task): the per-task balanced dataset (Table I; a robot hand's negatives partly from the
classes that afford the task, `TrainConfig.robot_same_class_negatives`); every continuous feature
soft-discretised (SOM for the multivariate ones, 1-D GMM bins for the scalars) and hardened to states;
HITON-MB plus the SVM backward wrapper pick the task's features on those states; a `TaskNetwork` over the
picked features and the binary task variable T is learned (Chow-Liu start, BIC hill climbing, BDeu parameters).

A fixed share of the human hand's labelled grasps (by a hash of their id) is held out of training:
those are the demonstrations of the imitation loop. `train_models` writes

    OUT/manifest.json                 seeds, database fingerprint, library versions, settings, selected
                                      features, sizes
    OUT/<hand>/select/<task>/         the task's network over its selected features (Fig. 8, experiments)
    OUT/<hand>/full/<task>/           the task's network over all Fig. 9 features (the skill: goal
                                      inference, p(o | t) and p(a | o, t) need variables that feature
                                      selection may have pruned); a robot hand's also over the
                                      EXTRA_FEATURES its `TrainConfig.robot_extra_features` entry names
    OUT/demos.json                    held-out human grasps per task, for the imitation environment

What is trained with which setting is a `TrainConfig`; the measurements behind its defaults are in
docs/results.md (sections named beside each field).
"""

from __future__ import annotations

import json
import zlib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pyarrow as pa
from tqdm import tqdm

from taskgrasp_skill.bn import TaskNetwork, Variable
from taskgrasp_skill.database import balanced_dataset, feature_variables, load_table, table_features
from taskgrasp_skill.database.schema import row_to_record, task_column
from taskgrasp_skill.database.storage import hand_dir, read_metadata, task_labels
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, check_name
from taskgrasp_skill.features import EXTRA_FEATURE_NAMES, EXTRA_FEATURES, TASKS
from taskgrasp_skill.hands import HAND_NAMES, ROBOT_HAND_NAMES
from taskgrasp_skill.io import atomic_write_text, check_output_dir, check_output_file
from taskgrasp_skill.model_files import DEMOS, MANIFEST, HandModels, demo_entry
from taskgrasp_skill.practice.experience import experience_features, experience_targets, load_experience
from taskgrasp_skill.selection import select_features
from taskgrasp_skill.validation import check_positive, check_share

# Each robot hand's default extra features (`TrainConfig.robot_extra_features`; a bare hand name there means these).
_DEFAULT_EXTRA_FEATURES: dict[str, tuple[str, ...]] = {"sdh": ("rcoc", "zspan", "hcoc"),
                                                       "armar": ("rcoc", "zspan", "hcoc", "wreach", "oaxis")}


def extra_arcs(extra: Sequence[str], target: str = "T") -> list[tuple[str, str]]:
    """The mandatory arcs of a network with the extra features `extra`: target -> f and obcl -> f for each."""
    return [(p, f) for f in extra for p in (target, "obcl")]


def _names_by_hand(by_hand: Mapping[str, Sequence[str]], what: str, kind: str,
                   allowed: Sequence[str]) -> dict[str, tuple[str, ...]]:
    """{robot hand: names}, checked: robot hand names mapped to sequences of names from `allowed` (`kind` in
    the error), each sequence without repeats; `what` names the argument in errors."""
    out = {}
    for h, names in by_hand.items():
        check_name("robot hand", h, ROBOT_HAND_NAMES)
        if isinstance(names, str) or not all(isinstance(n, str) for n in names):
            raise InvalidInputError(f"{what}[{h!r}] must be a sequence of feature names; got {names!r}")
        for n in names:
            check_name(kind, n, allowed)
        out[h] = tuple(dict.fromkeys(names))
    return out


def _robot_hands(hands: Sequence[str], what: str) -> tuple[str, ...]:
    """`hands` as a tuple of robot hand names, checked (`what` names the argument in errors)."""
    if isinstance(hands, str) or not all(isinstance(h, str) for h in hands):
        raise InvalidInputError(f"{what} must be a sequence of robot hand names; got {hands!r}")
    for h in hands:
        check_name("robot hand", h, ROBOT_HAND_NAMES)
    return tuple(dict.fromkeys(hands))


def _label_state_names(robot_label_states: Mapping[str, Sequence[str]]) -> dict[str, tuple[str, ...]]:
    """{robot hand: 1-D extra feature names}, checked (the names of `TrainConfig.robot_label_states`)."""
    if not isinstance(robot_label_states, Mapping):
        raise InvalidInputError(f"robot_label_states must map robot hands to feature names; got {robot_label_states!r}")
    one_d = sorted(f.name for f in EXTRA_FEATURES if f.dim == 1)
    return _names_by_hand(robot_label_states, "robot_label_states", "extra feature with label-aware states (1-D)",
                          one_d)


def label_states_by_hand(robot_label_states: Mapping[str, Sequence[str]],
                         extras: Mapping[str, Sequence[str]]) -> dict[str, tuple[str, ...]]:
    """{robot hand: its extra features with label-aware states}, checked: a mapping of robot hands to 1-D extra
    feature names; names not among that hand's extras (`extras`) are dropped."""
    named = _label_state_names(robot_label_states)
    return {h: tuple(n for n in names if n in extras.get(h, ())) for h, names in named.items()}


def extra_features_by_hand(robot_extra_features: Mapping[str, Sequence[str]] | Sequence[str]) -> dict:
    """{robot hand: extra feature names} from a mapping, or from robot hand names (each with its default extras)."""
    if isinstance(robot_extra_features, str):
        raise InvalidInputError(f"robot_extra_features must be robot hand names or a mapping of them to feature "
                                f"names; got the string {robot_extra_features!r}")
    if not isinstance(robot_extra_features, Mapping):
        hands = _robot_hands(robot_extra_features, "robot_extra_features")
        robot_extra_features = {h: _DEFAULT_EXTRA_FEATURES[h] for h in hands}
    return _names_by_hand(robot_extra_features, "robot_extra_features", "extra feature", EXTRA_FEATURE_NAMES)


def _count(value: object, name: str) -> int:
    """`value` as an int >= 1, or an InvalidInputError naming `name`."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise InvalidInputError(f"{name} must be an integer >= 1; got {value!r}")
    return int(value)


@dataclass(frozen=True)
class TrainConfig:
    """How `train_models` builds each hand's training sets, networks and demonstrations.

    Built once and checked then: a bad value raises at construction, never halfway through a training. Robot
    hand names become tuples without repeats, and a sequence of robot hands given as `robot_extra_features`
    becomes a mapping of each to its default extras. The defaults are the settings the shipped models were
    trained with; the measurements behind them are in docs/results.md, in the section named beside each field.
    Change one setting with `dataclasses.replace(config, robot_all_grasps=())`.

    Attributes:
        holdout_fraction: share of the human hand's labelled grasps held out of training (by a hash of their
            id); they are the imitation loop's demonstrations. In (0, 1).
        max_demos_per_task: demonstrations kept per task, at most.
        min_clear_demos: a task keeps only demonstrations that the tutor's noiseless rules mark for it alone
            when at least this many are; otherwise those its labels mark for it alone (all its positives when
            fewer than 10 are).
        robot_same_class_negatives: share of a robot hand's negatives drawn from the classes that afford the
            task (`balanced_dataset(same_class_negatives=)`); the human hand's are drawn uniformly. In [0, 1].
        robot_extra_features: {robot hand: the `features.EXTRA_FEATURES` its full networks also see, each a
            child of T and of the class}, or a sequence of robot hands (each with its defaults); a hand left
            out stays on Fig. 9.
        robot_label_states: {robot hand: which of its 1-D extra features get states cut where the task label
            changes}; names not among the hand's extra features are ignored (`label_states`).
        robot_all_grasps: the robot hands whose full networks learn from all their stable labelled grasps; the
            others' and every `select` network learn from the balanced per-task sets.
        experience_weight: how many database grasps one grasp of the robot's practice counts as, in the full
            networks' counts (`train_models(experience=)`). Positive.

    Raises:
        InvalidInputError: a share or count outside its range, or names not given as a sequence or mapping.
        UnknownNameError: a hand that is not a robot hand, or a feature that is not an extra feature (for
            `robot_label_states`, not a 1-D one).

    Example:
        >>> import dataclasses
        >>> config = dataclasses.replace(TrainConfig(), robot_extra_features={"sdh": ["hcoc"]})
        >>> config.extra_features("sdh"), config.label_states("sdh"), config.extra_features("armar")
        (('hcoc',), ('hcoc',), ())
    """

    # the loop's demonstrations come from grasps BN^H never saw; a fifth leaves most for training
    holdout_fraction: float = 0.2
    # enough demonstrations per task for hundreds of distinct episodes, few enough for a small demos.json
    max_demos_per_task: int = 80
    # below this many rule-clear demonstrations a task keeps its label-clear ones rather than too few
    min_clear_demos: int = 3
    # BN^R must tell grasps of one object apart (docs/results.md, "Same-class negatives")
    robot_same_class_negatives: float = 0.5
    # where the hand is on the object, which no Fig. 9 feature records (docs/results.md, "Extra features")
    robot_extra_features: Mapping[str, Sequence[str]] | Sequence[str] = field(
        default_factory=lambda: dict(_DEFAULT_EXTRA_FEATURES))
    # states split where the tutor's rules split, not inside a state (docs/results.md, "Label-aware states")
    robot_label_states: Mapping[str, Sequence[str]] = field(
        default_factory=lambda: {"sdh": ("hcoc",), "armar": ("hcoc", "wreach", "oaxis")})
    # a rare task's own-class negatives, too few in its balanced set (docs/results.md, "Every grasp")
    robot_all_grasps: Sequence[str] = ("armar",)
    # one executed grasp is one more sample of the same task variable, until measured otherwise
    experience_weight: float = 1.0

    def __post_init__(self) -> None:
        extras = extra_features_by_hand(self.robot_extra_features)
        checked = {"robot_extra_features": extras,
                   "robot_label_states": _label_state_names(self.robot_label_states),
                   "robot_same_class_negatives": check_share(self.robot_same_class_negatives,
                                                             "robot_same_class_negatives"),
                   "robot_all_grasps": _robot_hands(self.robot_all_grasps, "robot_all_grasps"),
                   "holdout_fraction": check_share(self.holdout_fraction, "holdout_fraction"),
                   "max_demos_per_task": _count(self.max_demos_per_task, "max_demos_per_task"),
                   "min_clear_demos": _count(self.min_clear_demos, "min_clear_demos"),
                   "experience_weight": check_positive(self.experience_weight, "experience_weight")}
        if not 0.0 < checked["holdout_fraction"] < 1.0:
            raise InvalidInputError(f"holdout_fraction must be in (0, 1); got {self.holdout_fraction!r}")
        for name, value in checked.items():
            object.__setattr__(self, name, value)

    def extra_features(self, hand: str) -> tuple[str, ...]:
        """The extra features `hand`'s full networks see (none for the human hand or a hand left out)."""
        return tuple(self.robot_extra_features.get(hand, ()))

    def label_states(self, hand: str) -> tuple[str, ...]:
        """Those of `hand`'s extra features that get label-aware states."""
        extras = self.extra_features(hand)
        return tuple(n for n in self.robot_label_states.get(hand, ()) if n in extras)

    def manifest_settings(self, seed: int, libraries: Mapping[str, str]) -> dict:
        """The `settings` a manifest records for a training with `seed` under `libraries` (plain data).

        The demonstrations' two counts appear only when they differ from the defaults, so a manifest trained
        with the defaults reads as before they were settings.
        """
        out = {"seed": seed, "holdout_fraction": self.holdout_fraction, "libraries": dict(libraries),
               "robot_same_class_negatives": self.robot_same_class_negatives,
               "robot_extra_features": {h: list(f) for h, f in sorted(self.robot_extra_features.items())},
               "robot_label_states": {h: list(self.label_states(h)) for h in sorted(self.robot_label_states)},
               "robot_all_grasps": list(self.robot_all_grasps)}
        defaults = {f.name: f.default for f in fields(self)}
        for name in ("max_demos_per_task", "min_clear_demos", "experience_weight"):
            if getattr(self, name) != defaults[name]:
                out[name] = getattr(self, name)
        return out


# The libraries whose numerics decide a trained model, recorded in the manifest: contact simulation amplifies
# rounding, so a database regenerated under other versions can differ trial by trial, and with it the
# networks and the demonstrations drawn from it.
LIBRARIES = ("mujoco", "numpy", "scipy", "pyAgrum", "scikit-learn", "MiniSom")


def library_versions() -> dict[str, str]:
    """The installed versions of LIBRARIES."""
    from importlib.metadata import PackageNotFoundError, version

    out = {}
    for name in LIBRARIES:
        try:
            out[name] = version(name)
        except PackageNotFoundError:
            out[name] = "absent"
    return out


def held_out(grasp_ids: Sequence[str], fraction: float = TrainConfig.holdout_fraction, seed: int = 0) -> np.ndarray:
    """Boolean mask of the grasps held out of training, by a seeded hash of the id (stable across runs)."""
    return np.array([(zlib.crc32(f"{seed}:{g}".encode()) % 10_000) < fraction * 10_000 for g in grasp_ids])


def _codes(features: dict[str, np.ndarray], variables: Sequence[Variable], seed: int) -> dict[str, np.ndarray]:
    """Every feature as integer states: classes by index, continuous ones by their discretiser's argmax."""
    from taskgrasp_skill.bn import default_discretizer

    out = {}
    for i, v in enumerate(variables):
        col = features[v.name]
        if v.kind == "discrete":
            out[v.name] = np.array([v.states.index(x) for x in col.tolist()])
        else:
            disc = default_discretizer(v.dim, random_state=seed + i).fit(np.asarray(col, dtype=float))
            out[v.name] = disc.predict(np.asarray(col, dtype=float))
    return out


def select_task_features(features: dict[str, np.ndarray], hand: str, seed: int = 0) -> list[str]:
    """Algorithm VI.1 step 1: HITON-MB + SVM backward wrapper on the discretised features."""
    import pandas as pd

    variables = feature_variables(hand, target="T")
    codes = _codes(features, variables, seed)
    table = pd.DataFrame(codes)
    picked = select_features(table, "T", random_state=seed)
    if not picked:  # HITON found no dependence at all: keep the single most informative feature
        from sklearn.metrics import mutual_info_score

        mi = {c: mutual_info_score(table["T"], table[c]) for c in table.columns if c != "T"}
        picked = [max(mi, key=mi.get)]
    return [v.name for v in variables if v.name in picked]  # Fig. 9 order


def train_task_network(features: dict[str, np.ndarray], hand: str, selected: Sequence[str] | None = None,
                       seed: int = 0, extra: Sequence[str] = (), label_states: Sequence[str] = ()) -> TaskNetwork:
    """A TaskNetwork over the selected features (all of Fig. 9 if None; and the EXTRA_FEATURES named in `extra`,
    children of T and the class, those in `label_states` with states cut where T changes) and the binary task T."""
    variables = feature_variables(hand, target="T", extra=extra, label_states=label_states)
    keep = set(selected) if selected is not None else {v.name for v in variables}
    chosen = [v for v in variables if v.name in keep or v.name == "T"]
    table = {v.name: features[v.name] for v in chosen}
    return TaskNetwork(chosen, "T", random_state=seed, mandatory=extra_arcs(extra)).fit(table)


def _demo_entries(table: pa.Table, tasks: Sequence[str], seed: int, exact=None,
                  config: TrainConfig = TrainConfig()) -> list[dict]:
    """Held-out human grasps, up to `config.max_demos_per_task` per task, as plain data.

    A grasp the tutor marked for several tasks shows no single intention (the paper's conclusion notes
    this ambiguity of static grasps), so demonstrations are drawn from grasps that afford their task
    only; a task with fewer than 10 such grasps falls back to all of its positives. With `exact` (the
    database's rule tutor without its label noise), a demonstration must also be single-task by the
    rules themselves (if at least `config.min_clear_demos` are): a label flipped by the tutor's noise is a fine
    training sample but not a clear demonstration of an intention.
    """
    rng = np.random.default_rng(seed)
    rows = table.to_pylist()
    out = []
    for task in tasks:
        pos = [r for r in rows if r[task_column(task)]]
        only = [r for r in pos if not any(r[task_column(t)] for t in tasks if t != task)]
        if exact is not None:
            clear = []  # labelled for the task, and for it only by the noiseless rules
            for r in pos:
                labels = exact(row_to_record(r))
                if labels.get(task) and not any(labels.get(t) for t in tasks if t != task):
                    clear.append(r)
        pos = only if len(only) >= 10 else pos
        if exact is not None and len(clear) >= config.min_clear_demos:
            pos = clear
        for k in rng.permutation(len(pos))[:config.max_demos_per_task]:
            out.append(demo_entry(pos[int(k)], task))
    return out


def _exact_tutor(db_dir: str | Path, hand: str, tasks: Sequence[str]):
    """The package's rule tutor without noise, if the database was labelled by it (else None)."""
    from taskgrasp_skill.tutor import DEFAULT_RULES, Tutor

    tutor = read_metadata(hand_dir(db_dir, hand)).get("tutor", {})
    rules = {t: f"{r.__module__}:{r.__qualname__}" for t, r in DEFAULT_RULES.items() if t in tasks}
    if tutor.get("kind") != "rules" or tutor.get("rules") != rules:
        return None
    return Tutor({t: DEFAULT_RULES[t] for t in rules}, noise=None)


def train_models(db_dir: str | Path, out_dir: str | Path, hands: Sequence[str] = HAND_NAMES,
                 tasks: Sequence[str] = TASKS, seed: int = 0, progress: bool = True,
                 config: TrainConfig = TrainConfig(), experience: str | Path | None = None) -> dict:
    """Train every (hand, task) network from the database and write them with a manifest.

    Training into a folder that holds other hands' models keeps them and their manifest entries.

    Args:
        db_dir: the grasp database folder (`taskgrasp generate`).
        out_dir: the models folder to write (created if missing).
        hands: the hands to train.
        tasks: the tasks to train a network for, per hand.
        seed: the seed of the held-out split, the balanced sets, the discretisers and the feature selection.
        progress: show a progress bar.
        config: the training settings (`TrainConfig`), recorded in the manifest.
        experience: a practice folder (`taskgrasp practice`): each robot hand's full networks, once learnt from
            the database, also learn the parameters from its executed grasps (`TaskNetwork.partial_fit`, each
            grasp weighted `config.experience_weight`), as `TaskGraspSkill.learn` would one by one.

    Returns:
        The manifest written to `out_dir`/manifest.json: the settings, and per hand its sizes, the selected
        features and arcs of each task's networks, and the settings it was trained with.

    Raises:
        UnknownNameError: a hand that is not one of HAND_NAMES.
        InvalidInputError: `config` is not a TrainConfig, or `out_dir` cannot be written (checked first).
        CorruptFileError: the folder's existing manifest cannot be read.

    Example:
        >>> import dataclasses
        >>> config = dataclasses.replace(TrainConfig(), robot_all_grasps=())  # every robot hand on balanced sets
        >>> manifest = train_models("taskgrasp_db", "models", hands=["sdh"], config=config)  # doctest: +SKIP
    """
    if not isinstance(config, TrainConfig):
        raise InvalidInputError(f"config must be a TrainConfig; got {type(config).__name__}")
    for h in hands:
        check_name("hand", h, HAND_NAMES)
    out_dir = _check_models_dir(out_dir, hands, tasks)
    practice = {h: load_experience(experience, h) for h in hands if h in ROBOT_HAND_NAMES} if experience else {}
    settings = config.manifest_settings(seed, library_versions())
    manifest: dict = {**settings, "hands": _kept_hands(out_dir, hands)}
    bar = tqdm(total=len(hands) * len(tasks), desc="train", unit="net", disable=not progress)
    for hand in hands:
        table = load_table(db_dir, hand, stable_only=True, labelled_only=True)
        ids = table.column("grasp_id").to_pylist()
        hold = held_out(ids, config.holdout_fraction, seed=seed) if hand == "human" else np.zeros(len(ids), bool)
        train_table = table.filter(pa.array(~hold))
        entry = {"database": table.schema.metadata.get(b"taskgrasp_fingerprint", b"").decode()
                 if table.schema.metadata else "", "n_labelled": len(ids), "n_train": int((~hold).sum()),
                 "tasks": {}}
        models, full = HandModels(hand), HandModels(hand)
        extra, every = config.extra_features(hand), hand in config.robot_all_grasps
        # every grasp's features, derived once for all tasks (only the label differs; robot_all_grasps)
        all_feats = table_features(train_table, hand, extra=bool(extra)) if every else None
        # the practice's perceived features, read once for all tasks (only T differs)
        practised = practice.get(hand)
        learnt = None
        if practised is not None and practised.num_rows:
            learnt = practised, experience_features(practised, hand)
        for task in tasks:
            models.networks[task], full.networks[task], entry["tasks"][task] = _train_task(
                train_table, all_feats, hand, task, seed, config, learnt)
            bar.update()
        models.save(out_dir / hand / "select")
        full.save(out_dir / hand / "full")
        if hand == "human":
            demos = _demo_entries(table.filter(pa.array(hold)), tasks, seed, _exact_tutor(db_dir, hand, tasks), config)
            atomic_write_text(out_dir / DEMOS, json.dumps(demos))
            entry["n_demos"] = len(demos)
        entry["extra_features"] = list(extra)
        entry["label_states"] = list(config.label_states(hand))
        entry["full_data"] = "all" if every else "balanced"
        if hand in practice:
            entry["experience"] = {"grasps": practice[hand].num_rows, "weight": config.experience_weight}
        manifest["hands"][hand] = entry | {"settings": settings}
    bar.close()
    atomic_write_text(out_dir / MANIFEST, json.dumps(manifest, indent=1))
    return manifest


def _train_task(train_table: pa.Table, all_feats: dict | None, hand: str, task: str, seed: int, config: TrainConfig,
                learnt: tuple[pa.Table, dict] | None) -> tuple[TaskNetwork, TaskNetwork, dict]:
    """One (hand, task): its select and full networks (the full one also learnt from practice) and manifest entry."""
    extra = config.extra_features(hand)
    bal = balanced_dataset(train_table, hand, task, seed=seed, shortfall="subsample",
                           same_class_negatives=0.0 if hand == "human" else config.robot_same_class_negatives)
    feats = table_features(bal, hand, task, extra=bool(extra))
    selected = select_task_features(feats, hand, seed=seed)
    select = train_task_network(feats, hand, selected, seed=seed)
    full_table, full_feats = bal, feats
    if all_feats is not None:  # every grasp, not the balanced set (robot_all_grasps)
        full_table, full_feats = train_table, all_feats | {"T": task_labels(train_table, task)}
    full = train_task_network(full_feats, hand, None, seed=seed, extra=extra, label_states=config.label_states(hand))
    if learnt is not None:
        _learn_practice(full, *learnt, task, config.experience_weight)
    entry = {"n": int(len(bal)), "n_full": int(len(full_table)), "selected": selected,
             "arcs": [list(a) for a in select.arcs], "full_arcs": [list(a) for a in full.arcs]}
    return select, full, entry


def _learn_practice(net: TaskNetwork, table: pa.Table, feats: dict, task: str, weight: float) -> None:
    """Add a hand's practice to a full network's counts: perceived features, T = held and afforded the task."""
    rows = {name: feats[name] for name in net.variables_ if name != net.target}
    net.partial_fit(rows | {net.target: experience_targets(table, task)}, sample_weight=np.full(table.num_rows, weight))


def _check_models_dir(out_dir: str | Path, hands: Sequence[str], tasks: Sequence[str]) -> Path:
    """The models folder, checked before training: it and every network folder and file can be written."""
    out_dir = check_output_dir(out_dir, "models folder")
    for name in (MANIFEST, DEMOS):
        check_output_file(out_dir / name, "models file")
    for hand in hands:
        for kind in ("select", "full"):
            for task in tasks:
                check_output_dir(out_dir / hand / kind / task, "models folder")
    return out_dir


def _kept_hands(out_dir: Path, hands: Sequence[str]) -> dict:
    """The manifest entries of the hands a models folder holds and this training leaves alone, each with the
    settings it was trained with (so a folder can mix, say, retrained robot networks with earlier human ones)."""
    path = out_dir / MANIFEST
    if not path.exists():
        return {}
    try:
        old = json.loads(path.read_text())
        entries = old["hands"]
    except (ValueError, KeyError, TypeError) as exc:
        raise CorruptFileError(f"{path.name} in the models folder cannot be read: {exc}") from exc
    top = {k: v for k, v in old.items() if k != "hands"}
    return {h: {"settings": top} | e for h, e in entries.items() if h not in hands}
