"""Relabelling a database with another tutor, without simulating again: every stable trial's labels replaced.

A tutor's rules read what a trial recorded (contacts, fingertips, palm pose, features), so new task rules, or
a labels file, apply to a database as it stands. The hand's folder metadata takes the new tutor first; then
each chunk is read, its stable records labelled, and written back atomically with the new metadata. A chunk
that already carries the new metadata is skipped, so a killed relabel resumes where it stopped and loses
nothing; until it has finished, loading the database refuses the chunks still labelled by the old tutor.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import pyarrow.parquet as pq
from tqdm import tqdm

from taskgrasp_skill.database.executors import label_record
from taskgrasp_skill.database.generate import HandLock
from taskgrasp_skill.database.labelling import LabelOverride, check_tutor, resolve_tutor
from taskgrasp_skill.database.schema import table_to_records
from taskgrasp_skill.database.storage import (KEY_METADATA, database_hands, find_seed, fingerprint, hand_dir,
                                              list_chunks, read_chunk, read_metadata, write_chunk, write_metadata)
from taskgrasp_skill.exceptions import InvalidInputError, check_name

__all__ = ["RelabelReport", "relabel", "relabelled_metadata"]


@dataclass
class RelabelReport:
    """What a relabel did to one hand's database: chunks relabelled now, chunks found done, stable trials labelled."""

    hand: str
    relabelled: int
    already_done: int
    labelled: int


def relabelled_metadata(meta: dict, tutor: object) -> dict:
    """A database's metadata with another tutor (its tasks and description), fingerprinted anew."""
    new = dict(meta)
    new["tasks"] = list(check_tutor(tutor))
    new["tutor"] = dict(tutor.to_dict())
    new["seeds"] = dict(meta.get("seeds", {}), tutor=find_seed(new["tutor"]))
    new["fingerprint"] = fingerprint(new)
    return new


def _chunk_fingerprint(path: Path) -> str | None:
    """The fingerprint a chunk file was written with (None: unreadable; read_chunk then says why)."""
    try:
        kv = pq.ParquetFile(path).schema_arrow.metadata or {}
        return json.loads(kv[KEY_METADATA]).get("fingerprint")
    except Exception:  # noqa: BLE001 - any unreadable file is reported by read_chunk below
        return None


def relabel(db_dir: str | os.PathLike, tutor: object = None, hands: Sequence[str] | None = None,
            labels: str | os.PathLike | None = None, progress: bool = True) -> list[RelabelReport]:
    """Relabel the stable trials of each hand's database with `tutor`, chunk by chunk, resumably.

    Args:
        db_dir: the database folder (`taskgrasp generate --out`).
        tutor: a tutor object, a 'module:callable' name, or None: the default rules with the database's own
            tutor seed (so its label noise is drawn as when it was made).
        hands: the hands to relabel (None: every hand the folder holds).
        labels: a labels file whose entries replace the tutor's, grasp by grasp and task by task (`LabelOverride`).
        progress: show a progress bar.

    Raises:
        InvalidInputError: no database in the folder, or a tutor that does not label like one.
        UnknownNameError: a hand the folder does not hold.
        CorruptFileError: a chunk that cannot be read.
        DatabaseBusyError: another process is generating or relabelling the hand.
    """
    present = database_hands(db_dir)
    if not present:
        raise InvalidInputError(f"{db_dir} holds no grasp database (no <hand>/metadata.json)")
    hands = present if hands is None else list(dict.fromkeys(hands))
    for h in hands:
        check_name("hand in the database", h, present)
    reports = []
    for hand in hands:
        folder = hand_dir(db_dir, hand)
        lock = HandLock(folder)
        try:
            reports.append(_relabel_hand(folder, hand, tutor, labels, progress))
        finally:
            lock.release()
    return reports


def _relabel_hand(folder: Path, hand: str, tutor: object, labels: str | os.PathLike | None,
                  progress: bool) -> RelabelReport:
    """One hand's folder: the new metadata first, then every chunk not yet carrying it."""
    meta = read_metadata(folder)
    seed = (meta.get("seeds") or {}).get("tutor")
    resolved = resolve_tutor(tutor, seed=0 if seed is None else int(seed))
    if labels is not None:
        resolved = LabelOverride(resolved, labels)
    new = relabelled_metadata(meta, resolved)
    tasks = tuple(new["tasks"])
    write_metadata(folder, new)  # a resumed relabel knows its target from here
    chunks = list_chunks(folder)
    report = RelabelReport(hand, 0, 0, 0)
    for first, last, path in tqdm(chunks, desc=f"relabel {hand}", unit="chunk", disable=not progress):
        if _chunk_fingerprint(path) == new["fingerprint"]:
            report.already_done += 1
            continue
        records = table_to_records(read_chunk(path))
        for rec in records:
            if rec.stable:
                rec.labels = label_record(resolved, rec, tasks)
                report.labelled += 1
        write_chunk(path, records, new)
        report.relabelled += 1
    return report
