"""Cutting a run's logs back to the checkpoint that ``--resume`` restores.

A run writes a chunk's ``metrics.jsonl`` row, its ``episodes.jsonl`` rows and its TensorBoard
events before it saves the chunk's checkpoint, and it may save only every few chunks. A run that is
killed (kill -9, a lost machine) has therefore logged updates past its last checkpoint; the resumed
run trains them again and would log them twice, and the plots would draw the rewind. So before a
resumed run writes anything, ``cut_logs`` moves every logged row and event of an update after the
restored one out of the logs:

* ``metrics.jsonl`` and ``episodes.jsonl``: the rows whose ``update`` is later, and lines that are
  not a JSON object with an integer ``update`` (a line a killed process left half-written), go to
  ``<name>.cut-<YYYYmmdd-HHMMSS>`` beside the file, in their original order and bytes;
* ``tb/``: from each event file, the events of a later step, and a record a killed process left
  half-written, go to a file of the same name in the folder ``tb.cut-<YYYYmmdd-HHMMSS>`` beside
  ``tb/``. A folder of its own, because TensorBoard reads every file with ``tfevents`` in its name
  in ``tb/`` and would draw the cut events again.

Nothing is deleted. The moved-aside copy is written and synced before the log is replaced (through
a temporary file, ``os.replace``), so a crash in between leaves the rows in both places, never in
neither. A log with nothing to cut is not touched.

The splitting itself is pure (``split_jsonl``, ``split_records``); ``cut_logs`` does the file work.
Event files are read without tensorboardX or TensorBoard (TFRecord framing and the ``step`` field
of the ``Event`` message), so cutting works whether the optional tensorboardX is installed or not.
"""

from __future__ import annotations

import datetime
import json
import os
import struct
from pathlib import Path

from mjxwalk.errors import UserError
from mjxwalk.rundir import RunDir, free_name

_STAMP = "%Y%m%d-%H%M%S"
_TB_TMP = ".cut-in-progress"  # no "tfevents" in it: TensorBoard must not read a half-made file


def split_jsonl(data: bytes, update: int) -> tuple[bytes, bytes]:
    """Splits JSON-lines data into the rows to keep and the rows to cut.

    A row is kept when it is a JSON object whose ``update`` is an integer no later than
    ``update``; every other non-blank line is cut. Blank lines hold nothing and are dropped.

    Args:
        data: The file's bytes.
        update: The restored update count.

    Returns:
        ``(kept, cut)``: the lines of each kind, in file order, each ending with a newline.
    """
    kept, cut = [], []
    for line in data.splitlines():
        if not line.strip():
            continue
        (kept if _row_update(line, update) else cut).append(line + b"\n")
    return b"".join(kept), b"".join(cut)


def _row_update(line: bytes, update: int) -> bool:
    """Whether a JSON-lines row belongs to an update no later than ``update``."""
    try:
        record = json.loads(line)
    except (json.JSONDecodeError, UnicodeDecodeError):
        return False
    if not isinstance(record, dict):
        return False
    row_update = record.get("update")
    # bool is an int to Python; no row of ours logs one as its update
    if not isinstance(row_update, int) or isinstance(row_update, bool):
        return False
    return row_update <= update


def split_records(data: bytes, update: int) -> tuple[bytes, bytes]:
    """Splits a TensorBoard event file into the records to keep and the records to cut.

    The file is a sequence of TFRecords (an 8-byte little-endian length, a 4-byte CRC of it, the
    data, a 4-byte CRC of the data), each holding one ``Event``. A record is kept when its event's
    step is no later than ``update`` (the file-version record has step 0). A record whose event
    cannot be read is cut, and so is everything from an incomplete record on: a killed writer
    leaves at most its last record half-written, and without the CRCs (which need a CRC-32C
    implementation this module does without) a garbled length cannot be told from a short one.

    Args:
        data: The file's bytes.
        update: The restored update count.

    Returns:
        ``(kept, cut)``: the records of each kind, byte for byte, in file order.
    """
    kept, cut = [], []
    offset = 0
    while offset < len(data):
        if len(data) - offset < 12:
            break
        (length,) = struct.unpack_from("<Q", data, offset)
        end = offset + 12 + length + 4
        if end > len(data):
            break
        step = event_step(data[offset + 12 : offset + 12 + length])
        record = data[offset:end]
        (kept if step is not None and step <= update else cut).append(record)
        offset = end
    cut.append(data[offset:])  # the incomplete tail, if any (empty bytes otherwise)
    return b"".join(kept), b"".join(cut)


def event_step(message: bytes) -> int | None:
    """The ``step`` of a serialised TensorBoard ``Event`` (0 when the message has none), or None
    when the bytes are not a well-formed protocol-buffer message.

    ``Event`` keeps ``step`` in field 2 as a varint; every other field is skipped by its wire type.
    """
    step, offset = 0, 0
    try:
        while offset < len(message):
            key, offset = _varint(message, offset)
            field, wire = key >> 3, key & 7
            if wire == 0:
                value, offset = _varint(message, offset)
                if field == 2:
                    # int64 on the wire is two's complement in 64 bits
                    step = value - (1 << 64) if value >= 1 << 63 else value
            elif wire == 1:
                offset += 8
            elif wire == 2:
                length, offset = _varint(message, offset)
                offset += length
            elif wire == 5:
                offset += 4
            else:  # groups (3, 4) are not used by Event; 6 and 7 do not exist
                return None
            if offset > len(message):
                return None
    except IndexError:
        return None
    return step


def _varint(data: bytes, offset: int) -> tuple[int, int]:
    """A protocol-buffer varint at ``offset``: its value and the offset after it.

    Raises:
        IndexError: The data ends inside the varint, or it is longer than 10 bytes.
    """
    value = shift = 0
    for _ in range(10):
        byte = data[offset]
        offset += 1
        value |= (byte & 0x7F) << shift
        if not byte & 0x80:
            return value, offset
        shift += 7
    raise IndexError("varint longer than 10 bytes")


def cut_logs(run: RunDir, update: int, now: datetime.datetime | None = None) -> list[str]:
    """Cuts ``metrics.jsonl``, ``episodes.jsonl`` and ``tb/`` back to ``update`` (see the module
    docstring for where the cut rows go).

    Args:
        run: The run folder.
        update: The update count of the restored checkpoint (0 when the resumed run starts from
            the beginning).
        now: The time for the names of the moved-aside copies; the current local time when None.

    Returns:
        One line for each log that was cut, saying how much went where, for the user.

    Raises:
        UserError: A log cannot be read or written (a read-only folder, a full disk).
    """
    stamp = (now if now is not None else datetime.datetime.now()).strftime(_STAMP)
    try:
        return _cut(run, update, stamp)
    except OSError as err:
        raise UserError(
            f"cannot cut the logs of {run.root} back to update {update}: {err}"
        ) from err


def _cut(run: RunDir, update: int, stamp: str) -> list[str]:
    notes = []
    for path in (run.metrics_path, run.episodes_path):
        if not path.is_file():
            continue
        kept, cut = split_jsonl(path.read_bytes(), update)
        if not cut:
            continue
        aside = free_name(path.with_name(f"{path.name}.cut-{stamp}"))
        _write_synced(aside, cut)
        _replace(path, kept, path.with_name(path.name + ".tmp"))
        rows = cut.count(b"\n")
        notes.append(f"moved {rows} row(s) after update {update} from {path} to {aside}")

    events = sorted(p for p in run.tb_dir.glob("*tfevents*") if p.is_file())
    aside_dir = None
    moved = 0
    for path in events:
        kept, cut = split_records(path.read_bytes(), update)
        if not cut:
            continue
        if aside_dir is None:
            aside_dir = free_name(run.tb_dir.with_name(f"{run.tb_dir.name}.cut-{stamp}"))
            aside_dir.mkdir()
        _write_synced(aside_dir / path.name, cut)
        _replace(path, kept, run.tb_dir / _TB_TMP)
        moved += 1
    if aside_dir is not None:
        notes.append(
            f"moved the TensorBoard events after update {update} of {moved} file(s) in "
            f"{run.tb_dir} to {aside_dir}"
        )
    return notes


def _write_synced(path: Path, data: bytes) -> None:
    """Writes a new file and syncs it, so that it is on disk before the log it came from is
    shortened. ``x`` mode: an existing file is never overwritten."""
    with path.open("xb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())


def _replace(path: Path, data: bytes, tmp: Path) -> None:
    """Replaces ``path``'s content by ``data`` in one step, through ``tmp`` and ``os.replace``, so
    that a crash leaves the old or the new file, never half of one."""
    with tmp.open("wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)
