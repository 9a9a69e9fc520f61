"""TensorBoard event files read back for the tests, with tensorboardX's own protobuf classes (so
the check does not share code with ``mjxwalk.log_cut``'s reader)."""

from __future__ import annotations

import struct
from pathlib import Path


def file_scalars(path: Path) -> list[tuple[int, str, float]]:
    """``(step, tag, value)`` of every scalar in one event file (TFRecord framing: length, crc,
    data, crc)."""
    from tensorboardX.proto import event_pb2

    out, data, offset = [], path.read_bytes(), 0
    while offset < len(data):
        (length,) = struct.unpack("<Q", data[offset : offset + 8])
        event = event_pb2.Event()
        event.ParseFromString(data[offset + 12 : offset + 12 + length])
        offset += 12 + length + 4
        out += [(event.step, v.tag, v.simple_value) for v in event.summary.value]
    return out


def folder_scalars(directory: Path) -> list[tuple[int, str, float]]:
    """``file_scalars`` of every event file in ``directory``, file after file by name."""
    out = []
    for path in sorted(directory.glob("events.out.tfevents.*")):
        out += file_scalars(path)
    return out
