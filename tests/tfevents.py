"""A reader of TensorBoard event files for the tests, independent of the writer: the
TFRecord framing parsed by hand (little-endian length, masked CRC-32C of the length,
the record, masked CRC-32C of the record; the CRCs checked with google-crc32c), each
record an ``Event`` protobuf message (decoded with the message classes tensorboardX
ships, generated from TensorBoard's event.proto).

``scalars(folder)`` replays a folder's event files in the order they were written and
applies TensorBoard's purge rule: a ``SessionLog.START`` event at step s drops the
events read so far with step >= s.
"""

from __future__ import annotations

import glob
import os
import re
import struct

import google_crc32c
from tensorboardX.proto.event_pb2 import Event, SessionLog


def _masked_crc(data: bytes) -> int:
    crc = google_crc32c.value(data)
    return (((crc >> 15) | (crc << 17)) + 0xA282EAD8) & 0xFFFFFFFF


def events(path: str) -> list:
    """The Event messages of one event file, in order."""
    raw = open(path, "rb").read()
    out, i = [], 0
    while i < len(raw):
        header = raw[i:i + 8]
        (length,) = struct.unpack("<Q", header)
        (header_crc,) = struct.unpack("<I", raw[i + 8:i + 12])
        assert header_crc == _masked_crc(header), f"{path}: bad length CRC at byte {i}"
        data = raw[i + 12:i + 12 + length]
        (data_crc,) = struct.unpack("<I", raw[i + 12 + length:i + 16 + length])
        assert data_crc == _masked_crc(data), f"{path}: bad record CRC at byte {i}"
        out.append(Event.FromString(data))
        i += 16 + length
    return out


def files(folder: str) -> list[str]:
    """A folder's event files in the order they were written: by the wall-clock second
    in their name, then by the first episode in their suffix."""
    def key(path):
        m = re.search(r"tfevents\.(\d+)\..*?(?:\.episode(\d+))?$", os.path.basename(path))
        return int(m.group(1)), int(m.group(2) or 0)
    return sorted(glob.glob(os.path.join(folder, "*tfevents*")), key=key)


def scalars(folder: str) -> dict[str, dict[int, float]]:
    """{tag: {step: value}} of a folder after the purge rule (see the module doc)."""
    out: dict = {}
    for path in files(folder):
        for ev in events(path):
            if ev.HasField("session_log") and ev.session_log.status == SessionLog.START:
                for steps in out.values():
                    for step in [s for s in steps if s >= ev.step]:
                        del steps[step]
            for value in ev.summary.value:
                out.setdefault(value.tag, {})[ev.step] = value.simple_value
    return out
