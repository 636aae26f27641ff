"""Reading and writing the grasp database: metadata, validated chunk files, convenience readers.

Layout of a database folder DIR:

    DIR/<hand>/metadata.json                    the hand's database metadata (see `build_metadata`)
    DIR/<hand>/chunk-<first>-<last>.parquet     rows of trials first..last (8-digit, zero-padded)
    DIR/<hand>/.lock                            held (flock) by the one `generate` writing the folder

Each chunk holds the trials of one fixed index range, is written to a temporary file and renamed
into place (never half-written), and repeats the metadata and the schema version in its Parquet
key-value metadata, so a chunk is checked against the folder it sits in. Pages carry CRC checksums
that are verified on reading: flipped bytes are refused, not read as wrong numbers.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq

from taskgrasp_skill.envs.objects import OBJECT_CLASSES
from taskgrasp_skill.exceptions import CorruptFileError, InvalidInputError, check_name
from taskgrasp_skill.features import EXTRA_FEATURES, extra_features, features_for
from taskgrasp_skill.hands import HAND_NAMES, get_hand
from taskgrasp_skill.io import atomic_write_bytes, atomic_write_text
from taskgrasp_skill.trials import STABILITY_PROTOCOLS, STATUSES, GraspRecord, TrialConfig
from taskgrasp_skill._version import __version__
from taskgrasp_skill.database.schema import (
    FORMAT,
    SCHEMA_VERSION,
    TASK_PREFIX,
    check_tasks,
    grasp_schema,
    records_to_table,
    stability_of,
    table_to_records,
    task_column,
)

__all__ = [
    "METADATA_FILE",
    "build_metadata",
    "chunk_name",
    "database_hands",
    "feature_variables",
    "fingerprint",
    "hand_dir",
    "list_chunks",
    "load_dataframe",
    "load_features",
    "load_records",
    "load_table",
    "metadata_differences",
    "parse_chunk_name",
    "read_chunk",
    "read_metadata",
    "resolve_chunks",
    "table_features",
    "table_metadata",
    "write_chunk",
    "write_metadata",
]

METADATA_FILE = "metadata.json"
KEY_VERSION = b"taskgrasp.schema_version"
KEY_METADATA = b"taskgrasp.metadata"
KEY_CHUNK = b"taskgrasp.chunk"
_CHUNK = re.compile(r"^chunk-(\d+)-(\d+)\.parquet$")
# Keys that identify how a database's rows were made; a chunk or a resumed run must agree on all of them.
IDENTITY_KEYS = ("format", "schema_version", "hand", "dof", "features", "tasks", "chunk_size", "trial_config",
                 "tutor", "package_version")


def _plain(value: object) -> object:
    """JSON round trip: tuples become lists, so stored and freshly built metadata compare equal."""
    return json.loads(json.dumps(value, sort_keys=True))


def find_seed(d: object) -> object:
    """The first 'seed' entry in a nested description (a tutor's seed may sit in its noise model)."""
    if isinstance(d, Mapping):
        if "seed" in d:
            return d["seed"]
        for v in d.values():
            found = find_seed(v)
            if found is not None:
                return found
    return None


def build_metadata(hand: str, tasks: Sequence[str], config: TrialConfig, tutor: Mapping, chunk_size: int) -> dict:
    """The metadata record of `hand`'s database (also stored in every chunk)."""

    check_name("hand", hand, HAND_NAMES)
    dof = get_hand(hand).dof
    cfg = config.to_dict()
    meta = {
        "format": FORMAT,
        "schema_version": SCHEMA_VERSION,
        "hand": hand,
        "dof": dof,
        "features": [{"name": f.name, "group": f.group, "dim": f.dim} for f in features_for(dof)],
        "tasks": list(check_tasks(tasks)),
        "chunk_size": int(chunk_size),
        "trial_config": cfg,
        "seeds": {"base_seed": config.base_seed, "tutor": find_seed(tutor)},
        "physics": cfg["physics"],
        "tutor": dict(tutor),
        "package_version": __version__,
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
    }
    meta = _plain(meta)
    meta["fingerprint"] = fingerprint(meta)
    return meta


def fingerprint(meta: Mapping) -> str:
    """SHA-256 of the identity part of a metadata record (everything but times)."""
    ident = {k: meta.get(k) for k in IDENTITY_KEYS}
    return hashlib.sha256(json.dumps(ident, sort_keys=True).encode()).hexdigest()


def metadata_differences(old: Mapping, new: Mapping, limit: int = 6) -> list[str]:
    """Human-readable differences of the identity keys of two metadata records ('a.b: old != new')."""
    out: list[str] = []

    def walk(a: object, b: object, path: str) -> None:
        if len(out) >= limit or a == b:
            return
        if isinstance(a, dict) and isinstance(b, dict):
            for k in sorted(set(a) | set(b)):
                walk(a.get(k), b.get(k), f"{path}.{k}")
        else:
            out.append(f"{path}: {a!r} != {b!r}")

    for k in IDENTITY_KEYS:
        walk(old.get(k), new.get(k), k)
    return out


def hand_dir(db_dir: str | os.PathLike, hand: str) -> Path:
    """The folder of `hand`'s database inside `db_dir`."""
    check_name("hand", hand, HAND_NAMES)
    return Path(db_dir) / hand


def write_metadata(folder: str | os.PathLike, meta: Mapping) -> None:
    """Write metadata.json atomically."""
    atomic_write_text(Path(folder) / METADATA_FILE, json.dumps(meta, indent=2, sort_keys=True) + "\n")


def _check_metadata(meta: object, where: str) -> dict:
    """Refuse a metadata record of another format or version, or one lacking identity keys."""
    if not isinstance(meta, dict):
        raise CorruptFileError(f"{where}: the metadata is not a JSON object")
    if meta.get("format") != FORMAT:
        raise CorruptFileError(f"{where}: format {meta.get('format')!r} is not {FORMAT!r}")
    if meta.get("schema_version") != SCHEMA_VERSION:
        raise CorruptFileError(
            f"{where}: schema version {meta.get('schema_version')!r}; this package reads version {SCHEMA_VERSION}"
        )
    missing = [k for k in IDENTITY_KEYS + ("fingerprint",) if k not in meta]
    if missing:
        raise CorruptFileError(f"{where}: the metadata lacks {missing}")
    if meta["hand"] not in HAND_NAMES:
        raise CorruptFileError(f"{where}: unknown hand {meta['hand']!r}")
    try:
        check_tasks(meta["tasks"])
    except InvalidInputError as exc:
        raise CorruptFileError(f"{where}: {exc}") from exc
    if set(stability_of(meta)) - set(STABILITY_PROTOCOLS):
        raise CorruptFileError(f"{where}: trial_config names stability protocols {stability_of(meta)}; this package "
                               f"knows {STABILITY_PROTOCOLS}")
    if fingerprint(meta) != meta["fingerprint"]:
        raise CorruptFileError(f"{where}: the metadata fingerprint does not match its contents (edited by hand?)")
    return meta


def read_metadata(folder: str | os.PathLike) -> dict:
    """The validated metadata.json of a hand's database folder."""
    path = Path(folder) / METADATA_FILE
    if not path.is_file():
        raise CorruptFileError(f"{path}: missing (not a grasp database folder)")
    try:
        meta = json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CorruptFileError(f"{path}: not valid JSON ({exc})") from exc
    return _check_metadata(meta, str(path))


def chunk_name(first: int, last: int) -> str:
    """File name of the chunk holding trials first..last."""
    return f"chunk-{first:08d}-{last:08d}.parquet"


def parse_chunk_name(name: str) -> tuple[int, int] | None:
    """(first, last) of a chunk file name, None if the name is not a chunk's."""
    m = _CHUNK.match(name)
    if not m:
        return None
    first, last = int(m.group(1)), int(m.group(2))
    return (first, last) if last >= first else None


def write_chunk(path: str | os.PathLike, records: Sequence[GraspRecord], meta: Mapping) -> None:
    """Write the records of one chunk (trials first..last of the file name, in order) atomically."""
    path = Path(path)
    span = parse_chunk_name(path.name)
    if span is None:
        raise InvalidInputError(f"{path.name!r} is not a chunk file name (chunk-<first>-<last>.parquet)")
    first, last = span
    trials = [r.trial for r in records]
    if trials != list(range(first, last + 1)):
        raise InvalidInputError(f"{path.name} must hold trials {first}..{last} in order")
    table = records_to_table(list(records), meta["hand"], tuple(meta["tasks"]), stability_of(meta))
    table = table.replace_schema_metadata({
        KEY_VERSION: str(SCHEMA_VERSION).encode(),
        KEY_METADATA: json.dumps(meta, sort_keys=True).encode(),
        KEY_CHUNK: json.dumps({"first": first, "last": last}).encode(),
    })
    buf = io.BytesIO()
    pq.write_table(table, buf, compression="zstd", write_page_checksum=True)
    atomic_write_bytes(path, buf.getvalue())


def _schema_problems(actual: pa.Schema, expected: pa.Schema) -> list[str]:
    """What differs between a file's schema and the expected one (names, order, types, nullability)."""
    names, want = actual.names, expected.names
    problems = []
    missing = [n for n in want if n not in names]
    extra = [n for n in names if n not in want]
    if missing:
        problems.append(f"missing columns {missing}")
    if extra:
        problems.append(f"unexpected columns {extra}")
    for f in expected:
        if f.name in names:
            g = actual.field(f.name)
            if not g.type.equals(f.type):
                problems.append(f"column {f.name!r} has type {g.type}, expected {f.type}")
            elif g.nullable != f.nullable:
                problems.append(f"column {f.name!r} nullable={g.nullable}, expected {f.nullable}")
    if not problems and names != want:
        problems.append("columns are out of order")
    return problems


def read_chunk(path: str | os.PathLike, meta: Mapping | None = None) -> pa.Table:
    """Read and validate one chunk file; `meta` (the folder's metadata) must match the chunk's own."""
    path = Path(path)
    span = parse_chunk_name(path.name)
    if span is None:
        raise CorruptFileError(f"{path}: not a chunk file name (chunk-<first>-<last>.parquet)")
    first, last = span
    try:
        pf = pq.ParquetFile(path, page_checksum_verification=True)
        kv = pf.schema_arrow.metadata or {}
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise CorruptFileError(f"{path}: not a readable Parquet file ({exc})") from exc
    if KEY_VERSION not in kv or KEY_METADATA not in kv:
        raise CorruptFileError(f"{path}: no taskgrasp schema version in its metadata (not a grasp-database chunk)")
    if kv[KEY_VERSION] != str(SCHEMA_VERSION).encode():
        raise CorruptFileError(
            f"{path}: schema version {kv[KEY_VERSION].decode(errors='replace')}; "
            f"this package reads version {SCHEMA_VERSION}"
        )
    try:
        own = json.loads(kv[KEY_METADATA])
        chunk = json.loads(kv.get(KEY_CHUNK, b"null"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise CorruptFileError(f"{path}: unreadable metadata ({exc})") from exc
    own = _check_metadata(own, str(path))
    if meta is not None and own["fingerprint"] != meta["fingerprint"]:
        diff = "; ".join(metadata_differences(meta, own)) or "fingerprint"
        raise CorruptFileError(f"{path}: written with other settings than its database ({diff})")
    if chunk != {"first": first, "last": last}:
        raise CorruptFileError(f"{path}: its metadata says trials {chunk}, its name {first}..{last}")
    expected = grasp_schema(own["hand"], tuple(own["tasks"]), stability_of(own))
    problems = _schema_problems(pf.schema_arrow, expected)
    if problems:
        raise CorruptFileError(f"{path}: wrong schema: {'; '.join(problems)}")
    try:
        table = pf.read()
    except (pa.ArrowException, OSError, ValueError) as exc:
        raise CorruptFileError(f"{path}: damaged data ({exc})") from exc
    _check_content(table, own["hand"], first, last, expected, str(path))
    return table


def _check_content(table: pa.Table, hand: str, first: int, last: int, schema: pa.Schema, where: str) -> None:
    """Rows of a chunk: exactly trials first..last, consistent ids, known statuses, no nulls where forbidden."""
    if table.num_rows != last - first + 1:
        raise CorruptFileError(f"{where}: {table.num_rows} rows, expected {last - first + 1} (trials {first}..{last})")
    trials = table.column("trial").to_numpy()
    if not np.array_equal(trials, np.arange(first, last + 1)):
        raise CorruptFileError(f"{where}: the trial column is not {first}..{last} in order")
    for f in schema:
        if not f.nullable and table.column(f.name).null_count:
            raise CorruptFileError(f"{where}: column {f.name!r} has missing values")
    ids = table.column("grasp_id").to_pylist()
    if ids != [f"{hand}-{t:08d}" for t in trials]:
        raise CorruptFileError(f"{where}: grasp ids do not match hand and trial")
    if set(table.column("hand").to_pylist()) != {hand}:
        raise CorruptFileError(f"{where}: rows of another hand than {hand!r}")
    bad = set(table.column("status").to_pylist()) - set(STATUSES)
    if bad:
        raise CorruptFileError(f"{where}: unknown statuses {sorted(bad)}")


def list_chunks(folder: str | os.PathLike) -> list[tuple[int, int, Path]]:
    """(first, last, path) of every chunk file in a hand's folder, by first trial."""
    folder = Path(folder)
    if not folder.is_dir():
        return []
    out = []
    for p in folder.iterdir():
        span = parse_chunk_name(p.name)
        if span is not None and p.is_file():
            out.append((span[0], span[1], p))
    return sorted(out, key=lambda c: (c[0], -c[1]))


def resolve_chunks(chunks: Sequence[tuple[int, int, Path]], chunk_size: int,
                   where: str) -> tuple[list[tuple[int, int, Path]], list[tuple[int, int, Path]]]:
    """(kept, superseded): a chunk inside another (an old short last chunk after a longer run) is superseded."""
    kept: list[tuple[int, int, Path]] = []
    superseded = []
    for c in sorted(chunks, key=lambda c: (c[0], -c[1])):
        first, last, path = c
        if first % chunk_size or last - first + 1 > chunk_size:
            raise CorruptFileError(f"{path}: trials {first}..{last} do not fit the chunk size {chunk_size}")
        if kept and first <= kept[-1][1]:
            if last <= kept[-1][1]:
                superseded.append(c)  # same trials, same records (trials are deterministic): drop the copy
                continue
            raise CorruptFileError(f"{where}: chunks {kept[-1][2].name} and {path.name} overlap")
        kept.append(c)
    return kept, superseded


def database_hands(db_dir: str | os.PathLike) -> list[str]:
    """The hands that have a database (a metadata.json) in `db_dir`, in HAND_NAMES order."""
    return [h for h in HAND_NAMES if (Path(db_dir) / h / METADATA_FILE).is_file()]


def _stable_labelled_mask(table: pa.Table, stable_only: bool, labelled_only: bool) -> pa.Array | None:
    mask = None
    if stable_only or labelled_only:
        mask = pc.equal(table.column("status"), "stable")
    if labelled_only:
        tasks = [c for c in table.column_names if c.startswith(TASK_PREFIX)]
        # Paper, Sec. VI-A: only grasps the tutor labelled with at least one afforded task are kept.
        any_task = pa.array(np.zeros(table.num_rows, dtype=bool))
        for c in tasks:
            any_task = pc.or_(any_task, pc.fill_null(table.column(c), False))
        mask = pc.and_(mask, any_task)
    return mask


def load_table(
    db_dir: str | os.PathLike,
    hand: str,
    stable_only: bool = True,
    labelled_only: bool = False,
    columns: Sequence[str] | None = None,
) -> pa.Table:
    """All validated chunks of `hand` as one Arrow table sorted by trial (metadata attached)."""
    folder = hand_dir(db_dir, hand)
    meta = read_metadata(folder)
    if meta["hand"] != hand:
        raise CorruptFileError(f"{folder / METADATA_FILE}: describes hand {meta['hand']!r}, not {hand!r}")
    kept, _ = resolve_chunks(list_chunks(folder), meta["chunk_size"], str(folder))
    schema = grasp_schema(hand, tuple(meta["tasks"]), stability_of(meta))
    tables = [read_chunk(p, meta).replace_schema_metadata(None) for _, _, p in kept]
    table = pa.concat_tables(tables) if tables else schema.empty_table()
    mask = _stable_labelled_mask(table, stable_only, labelled_only)
    if mask is not None:
        table = table.filter(mask)
    if columns is not None:
        for c in columns:
            check_name("column", c, table.column_names)
        table = table.select(list(columns))
    return table.replace_schema_metadata({KEY_METADATA: json.dumps(meta, sort_keys=True).encode()})


def table_metadata(table: pa.Table) -> dict | None:
    """The database metadata attached to a table by `load_table`, if any."""
    kv = table.schema.metadata or {}
    return json.loads(kv[KEY_METADATA]) if KEY_METADATA in kv else None


def load_dataframe(db_dir: str | os.PathLike, hand: str, stable_only: bool = True, labelled_only: bool = False,
                   columns: Sequence[str] | None = None):
    """`load_table` as a pandas DataFrame (vectors become numpy arrays per cell)."""
    return load_table(db_dir, hand, stable_only, labelled_only, columns).to_pandas()


def load_records(db_dir: str | os.PathLike, hand: str, stable_only: bool = False) -> list[GraspRecord]:
    """The database rows of `hand` as GraspRecords (all statuses by default)."""
    return table_to_records(load_table(db_dir, hand, stable_only=stable_only))


def _matrix(column: pa.ChunkedArray, dim: int, name: str) -> np.ndarray:
    arr = column.combine_chunks()
    if arr.null_count:
        raise InvalidInputError(f"column {name!r} has rows without features; select stable grasps")
    if dim == 1:
        return arr.to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, 1)
    return arr.flatten().to_numpy(zero_copy_only=False).astype(np.float64).reshape(-1, dim)


def table_features(table: pa.Table, hand: str, task: str | None = None, target: str = "T",
                   extra: bool = False) -> dict[str, np.ndarray]:
    """Fig. 9 feature columns of a database table in `TaskNetwork.fit` form (+ `target` 0/1 if `task`).

    obcl is an (N,) array of class names; every continuous feature an (N, dim) float64 array. With `extra`,
    also the EXTRA_FEATURES, derived from the stored contacts and fingertips (so any database has them).
    """
    check_name("hand", hand, HAND_NAMES)
    out: dict[str, np.ndarray] = {}
    for f in features_for(get_hand(hand).dof):
        check_name("column", f.name, table.column_names)
        col = table.column(f.name)
        if f.discrete:
            if col.null_count:
                raise InvalidInputError(f"column {f.name!r} has rows without features; select stable grasps")
            out[f.name] = np.asarray(col.to_pylist(), dtype=str)
        else:
            out[f.name] = _matrix(col, f.dim, f.name)
    if extra:
        for name in ("contacts", "fingertips"):
            check_name("column", name, table.column_names)
        rows = [extra_features(size, [c["pos"] for c in contacts or ()], tips or ()) for size, contacts, tips in
                zip(out["size"], table.column("contacts").to_pylist(), table.column("fingertips").to_pylist())]
        for f in EXTRA_FEATURES:
            out[f.name] = np.array([r[f.name] for r in rows], dtype=np.float64).reshape(len(rows), f.dim)
    if task is not None:
        if target in out:
            raise InvalidInputError(f"target name {target!r} collides with a feature")
        out[target] = task_labels(table, task)
    return out


def task_labels(table: pa.Table, task: str) -> np.ndarray:
    """The 0/1 labels of `task` for every row of a database table (InvalidInputError on unlabelled rows)."""
    name = task_column(task)
    check_name("task", task, [c[len(TASK_PREFIX):] for c in table.column_names if c.startswith(TASK_PREFIX)])
    col = table.column(name)
    if col.null_count:
        raise InvalidInputError(f"column {name!r} has unlabelled rows; select stable labelled grasps")
    return np.asarray(col.to_pylist(), dtype=np.int64)


def load_features(db_dir: str | os.PathLike, hand: str, task: str | None = None, target: str = "T",
                  labelled_only: bool = True) -> dict[str, np.ndarray]:
    """Features of `hand`'s stable (by default: labelled) grasps in `TaskNetwork.fit` form; see table_features."""
    return table_features(load_table(db_dir, hand, stable_only=True, labelled_only=labelled_only), hand, task,
                          target)


def feature_variables(hand: str, target: str | None = "T", extra: Sequence[str] = (),
                      label_states: Sequence[str] = ()) -> list:
    """The `bn.Variable`s of `hand`'s Fig. 9 features (then the EXTRA_FEATURES named in `extra`, in that order;
    + a binary target (0, 1) named `target`). The extra features named in `label_states` get states cut where
    the target changes (`LabelBinsDiscretizer`, 1-D features only); the others the default discretisers."""
    from taskgrasp_skill.bn import Variable
    from taskgrasp_skill.discretize.label_bins import LabelBinsDiscretizer

    for what, names in (("extra", extra), ("label_states", label_states)):
        if isinstance(names, str):
            raise InvalidInputError(f"{what} must be a sequence of feature names; got the string {names!r}")
    for name in extra:
        check_name("extra feature", name, [f.name for f in EXTRA_FEATURES])
    for name in label_states:
        check_name("extra feature with label-aware states", name,
                   [f.name for f in EXTRA_FEATURES if f.name in extra and f.dim == 1])
    out = []
    for f in features_for(get_hand(hand).dof) + tuple(f for name in extra for f in EXTRA_FEATURES if f.name == name):
        if f.discrete:
            out.append(Variable.discrete(f.name, OBJECT_CLASSES))
        else:
            out.append(Variable.continuous(f.name, f.dim,
                                           discretizer=LabelBinsDiscretizer if f.name in label_states else None))
    if target is not None:
        out.append(Variable.discrete(target, (0, 1)))
    return out
