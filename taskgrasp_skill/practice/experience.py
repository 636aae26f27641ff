"""The experience table: every grasp the robot executed in practice, one Parquet file per episode.

Columns, in order:

identity   hand (str), seed (int64: the practice episode), task (str: the task practised), rank (int64: the
           grasp's place in the ranking), object_class (str), object_seed (int64), object_params (str: JSON),
           hypothesis (str: JSON of `GraspHypothesis.to_dict()`)
perceived  sim_stable (bool), sim_quality (float64): the check's simulated close and lift; then the grasp's
           features as the skill perceived them before acting, under their own names: the Fig. 9 features
           (`features.features_for(dof)`) and every EXTRA_FEATURE, typed as in the grasp database
outcome    held (bool: lifted `LIFT_HELD` or more, still in the hand), lifted (float64, metres), short (float64:
           how far the palm stopped short of the planned grasp along the approach, metres), palm_offset
           (float64: the executed palm's distance from the planned one, object frame, metres), palm_turn
           (float64: the angle between them, degrees); the last three NaN without contact
labels     task_<name> (bool) per task: the tutor's rules (no noise) on the grasp as executed; null without contact

Files: OUT/<hand>/metadata.json (the practice settings; a rerun with other settings is refused) and
OUT/<hand>/episode-<seed>.parquet, each written atomically with the metadata in its key-value metadata, so a
killed run loses only the episodes in flight, and a rerun runs only the missing ones.
"""

from __future__ import annotations

import io
import json
import os
import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, check_name
from taskgrasp_skill.features import EXTRA_FEATURES, TASKS, features_for
from taskgrasp_skill.hands import ROBOT_HAND_NAMES, get_hand
from taskgrasp_skill.io import atomic_write_bytes, atomic_write_text
from taskgrasp_skill.skill.experience import Experience

__all__ = ["FORMAT", "VERSION", "episode_file", "experience_features", "experience_schema", "experience_targets",
           "load_experience", "read_episode", "read_settings", "table_experiences", "write_episode", "write_settings"]

FORMAT = "taskgrasp-skill/experience"
VERSION = 1
KEY = b"taskgrasp_experience"
METADATA = "metadata.json"
_EPISODE = re.compile(r"^episode-(\d+)\.parquet$")
IDENTITY = (("hand", pa.string()), ("seed", pa.int64()), ("task", pa.string()), ("rank", pa.int64()),
            ("object_class", pa.string()), ("object_seed", pa.int64()), ("object_params", pa.string()),
            ("hypothesis", pa.string()), ("sim_stable", pa.bool_()), ("sim_quality", pa.float64()))
OUTCOME = ("held", "lifted", "short", "palm_offset", "palm_turn")


def _feature_fields(hand: str) -> list[pa.Field]:
    out = []
    for f in features_for(get_hand(hand).dof) + EXTRA_FEATURES:
        kind = pa.string() if f.discrete else pa.float64() if f.dim == 1 else pa.list_(pa.float64(), f.dim)
        out.append(pa.field(f.name, kind, nullable=False))
    return out


def experience_schema(hand: str) -> pa.Schema:
    """The experience table's schema for a robot hand (see the module doc)."""
    check_name("robot hand", hand, ROBOT_HAND_NAMES)
    fields = [pa.field(n, t, nullable=False) for n, t in IDENTITY] + _feature_fields(hand)
    fields += [pa.field("held", pa.bool_(), nullable=False)]
    fields += [pa.field(n, pa.float64(), nullable=False) for n in OUTCOME[1:]]
    fields += [pa.field(f"task_{t}", pa.bool_(), nullable=True) for t in TASKS]
    return pa.schema(fields)


def episode_file(out: str | os.PathLike, hand: str, seed: int) -> Path:
    """Where one practice episode's grasps are written."""
    return Path(out) / hand / f"episode-{int(seed):06d}.parquet"


def _column(rows: Sequence[Mapping], field: pa.Field) -> pa.Array:
    values = [r[field.name] for r in rows]
    if pa.types.is_fixed_size_list(field.type):
        values = [np.asarray(v, dtype=float).reshape(-1).tolist() for v in values]
    elif pa.types.is_floating(field.type):
        values = [float(np.asarray(v, dtype=float).reshape(-1)[0]) for v in values]
    return pa.array(values, type=field.type)


def write_episode(out: str | os.PathLike, hand: str, seed: int, rows: Sequence[Mapping], settings: Mapping) -> Path:
    """Write one episode's grasps (possibly none) atomically; the settings go into the file's metadata."""
    schema = experience_schema(hand)
    try:
        table = pa.table([_column(rows, f) for f in schema], schema=schema)
    except (KeyError, TypeError, ValueError, pa.ArrowException) as exc:
        raise InvalidInputError(f"an experience row does not fit the table's schema: {exc}") from exc
    table = table.replace_schema_metadata({KEY: json.dumps(dict(settings), sort_keys=True).encode()})
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd", write_page_checksum=True)
    path = episode_file(out, hand, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_bytes(path, buf.getvalue())
    return path


def read_episode(path: str | os.PathLike, settings: Mapping | None = None) -> pa.Table:
    """One episode file, checked: readable, of this format and schema, and (if given) of these settings."""
    path = Path(path)
    try:
        pf = pq.ParquetFile(path, page_checksum_verification=True)
        own = json.loads((pf.schema_arrow.metadata or {})[KEY])
        table = pf.read()
    except KeyError as exc:
        raise CorruptFileError(f"{path.name}: not an experience file (no practice settings in its metadata)") from exc
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise CorruptFileError(f"{path.name}: not a readable experience file ({exc})") from exc
    if own.get("format") != FORMAT or own.get("version") != VERSION:
        raise CorruptFileError(f"{path.name}: not a {FORMAT} v{VERSION} file")
    if settings is not None and own != dict(settings):
        raise CorruptFileError(f"{path.name}: written with other practice settings than its folder's")
    expected = experience_schema(own["hand"])
    if not table.schema.remove_metadata().equals(expected):
        raise CorruptFileError(f"{path.name}: wrong schema for the {own['hand']} experience table")
    return table


def write_settings(out: str | os.PathLike, hand: str, settings: Mapping) -> None:
    """Record a hand's practice settings, refusing a folder that holds practice made with others."""
    path = Path(out) / hand / METADATA
    if path.exists():
        old = read_settings(out, hand)
        if old != dict(settings):
            diff = sorted(k for k in set(old) | set(settings) if old.get(k) != settings.get(k))
            raise InvalidInputError(f"{path.parent} holds practice made with other settings ({', '.join(diff)}): "
                                    f"use another --out")
        return
    path.parent.mkdir(parents=True, exist_ok=True)
    atomic_write_text(path, json.dumps(dict(settings), indent=1, sort_keys=True))


def read_settings(out: str | os.PathLike, hand: str) -> dict:
    """A hand's practice settings in an experience folder."""
    path = Path(out) / hand / METADATA
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise CorruptFileError(f"{path}: cannot read the practice settings ({exc})") from exc


def load_experience(out: str | os.PathLike, hand: str) -> pa.Table:
    """Every grasp of a hand's practice in an experience folder, episodes in seed order (each file checked).

    Raises:
        InvalidInputError: the folder holds no practice of the hand.
        CorruptFileError: a file that is unreadable, of another schema, or of other settings.
    """
    check_name("robot hand", hand, ROBOT_HAND_NAMES)
    folder = Path(out) / hand
    if not (folder / METADATA).exists():
        raise InvalidInputError(f"{Path(out)} holds no practice of the {hand} hand (`taskgrasp practice`)")
    settings = read_settings(out, hand)
    files = sorted((int(m.group(1)), folder / name) for name in os.listdir(folder) if (m := _EPISODE.match(name)))
    tables = [read_episode(p, settings) for _, p in files]
    if not tables:
        return experience_schema(hand).empty_table()
    return pa.concat_tables([t.replace_schema_metadata(None) for t in tables])


def experience_targets(table: pa.Table, task: str) -> np.ndarray:
    """T of `task` for every grasp of an experience table: 1 where it held and the tutor found it affording."""
    check_name("task", task, TASKS)
    labels = np.array([bool(v) for v in table.column(f"task_{task}").fill_null(False).to_pylist()])
    return (np.asarray(table.column("held").to_pylist(), dtype=bool) & labels).astype(np.int64)


def experience_features(table: pa.Table, hand: str) -> dict[str, np.ndarray]:
    """The perceived features of every grasp in an experience table, in `TaskNetwork.fit` form (Fig. 9 + extras)."""
    out: dict[str, np.ndarray] = {}
    for f in features_for(get_hand(hand).dof) + EXTRA_FEATURES:
        values = table.column(f.name).to_pylist()
        out[f.name] = (np.asarray(values, dtype=str) if f.discrete else
                       np.asarray(values, dtype=np.float64).reshape(len(values), f.dim))
    return out


def table_experiences(table: pa.Table, hand: str) -> list[Experience]:
    """The grasps of an experience table as `Experience`s, in row order (for `TaskGraspSkill.learn`)."""
    feats = experience_features(table, hand)
    held = table.column("held").to_pylist()
    labels = {t: table.column(f"task_{t}").to_pylist() for t in TASKS}
    out = []
    for i in range(table.num_rows):
        known = {t: bool(v[i]) for t, v in labels.items() if v[i] is not None}
        out.append(Experience({n: v[i] for n, v in feats.items()}, bool(held[i]),
                              known if known else dict.fromkeys(TASKS, False)))
    return out
