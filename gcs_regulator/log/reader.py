"""Reading flight logs: streaming, linear in size, robust to a file cut short.

:func:`read_messages` walks the file with mcap's *non-seeking* reader (it needs no summary
or footer), decodes JSON messages on request, and stops cleanly at a truncation, recording
how much it recovered.  Memory stays flat: nothing is kept but the current record.
"""

from __future__ import annotations

import os

import orjson
from dataclasses import dataclass, field
from typing import Iterator

from mcap.exceptions import McapError
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader

from ..errors import LogError

MAGIC = b"\x89MCAP0\r\n"


@dataclass
class ReadStatus:
    """What a pass over a log found: complete or cut, and how far it got."""

    path: str
    size_bytes: int
    complete: bool = False
    bytes_recovered: int = 0
    messages: int = 0
    error: str = ""
    channels: dict = field(default_factory=dict)  # id -> (topic, message_encoding, schema name)
    metadata: dict = field(default_factory=dict)
    attachments: dict = field(default_factory=dict)  # name -> bytes
    profile: str = ""

    def warning(self) -> str | None:
        if self.complete:
            return None
        pct = 100.0 * self.bytes_recovered / max(self.size_bytes, 1)
        return (f"{self.path}: the log is cut short ({self.error}); recovered {self.messages} messages "
                f"from the first {self.bytes_recovered} of {self.size_bytes} bytes ({pct:.1f} %)")


def loads(data: bytes):
    """JSON → Python (orjson; the stdlib for NaN/Infinity literals other writers use)."""
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        import json

        return json.loads(data)


class _Counting:
    """A file wrapper that counts the bytes handed to the reader."""

    def __init__(self, fh) -> None:
        self.fh = fh
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        b = self.fh.read(n)
        self.pos += len(b)
        return b


def open_log(path: str):
    """Open and validate the magic; clear errors for missing, empty and non-MCAP files."""
    try:
        fh = open(path, "rb")
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a directory, expected an MCAP file") from None
    head = fh.read(len(MAGIC))
    if len(head) == 0:
        fh.close()
        raise LogError(f"{path}: empty file, not an MCAP log")
    if head != MAGIC:
        fh.close()
        raise LogError(f"{path}: not an MCAP file (bad magic bytes)")
    fh.seek(0)
    return fh


def read_messages(path: str, status: ReadStatus | None = None, decode: bool = True, topics: set | None = None) -> Iterator[tuple[str, int, object]]:
    """Yield ``(topic, log_time_ns, message)`` for every message, in file order.

    ``message`` is the decoded JSON object (``decode=True`` and a JSON channel) or the raw
    bytes.  ``status`` (optional) is filled with channels, metadata, attachments and whether
    the file was complete.  A truncated file ends the iteration without raising.
    """
    st = status if status is not None else ReadStatus(path, os.path.getsize(path))
    st.size_bytes = os.path.getsize(path)
    fh = open_log(path)
    counting = _Counting(fh)
    schemas: dict[int, str] = {}
    topic_of: dict[int, str] = {}
    json_ch: set[int] = set()
    try:
        reader = StreamReader(counting, skip_magic=False, emit_chunks=False)
        for rec in reader.records:
            if isinstance(rec, Message):
                st.messages += 1
                topic = topic_of.get(rec.channel_id, "?")
                if topics is not None and topic not in topics:
                    continue
                data = rec.data
                if decode and rec.channel_id in json_ch:
                    data = loads(data)
                yield topic, rec.log_time, data
            elif isinstance(rec, Channel):
                topic_of[rec.id] = rec.topic
                st.channels[rec.id] = (rec.topic, rec.message_encoding, schemas.get(rec.schema_id, ""))
                if rec.message_encoding == "json":
                    json_ch.add(rec.id)
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec.name
            elif type(rec).__name__ == "Metadata":
                st.metadata[rec.name] = dict(rec.metadata)
            elif type(rec).__name__ == "Attachment":
                st.attachments[rec.name] = rec.data
            elif type(rec).__name__ == "Header":
                st.profile = rec.profile
            elif type(rec).__name__ == "Footer":
                st.complete = True
        st.bytes_recovered = counting.pos
    except (McapError, EOFError, ValueError, KeyError, IndexError, OSError, Exception) as exc:  # noqa: BLE001 - a cut file may fail anywhere
        st.error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        st.bytes_recovered = counting.pos
        st.complete = False
    finally:
        fh.close()
