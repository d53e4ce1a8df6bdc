"""Repair a flight log cut short (a killed ``fly``): every whole record into a new, complete,
indexed MCAP that every reader opens (python ``mcap.make_reader``, ``@mcap/core``'s indexed
reader, Foxglove) — what the stream readers already recover, written out with a summary.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

from mcap.records import Attachment, Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import Writer

from ..errors import InputError
from .reader import CORRUPT


@dataclass(frozen=True)
class RepairResult:
    messages: int
    channels: int
    attachments: int
    metadata: int
    source_complete: bool  # the source already ended with its footer
    error: str  # where the source was cut ("" when complete)


def repair(src: str, dst: str) -> RepairResult:
    """Copy every whole schema, channel, message, attachment and metadata record of ``src``
    into ``dst``, a complete MCAP (chunked, indexed, with a summary); stop at the first record
    the cut or corruption spoiled."""
    if os.path.abspath(src) == os.path.abspath(dst):
        raise InputError(f"--repair: write the repaired log to another file than {src}")
    schemas: dict[int, int] = {}
    channels: dict[int, int] = {}
    n = {"messages": 0, "attachments": 0, "metadata": 0}
    complete, error = False, ""
    with open(src, "rb") as fh, open(dst, "wb") as out:
        w = Writer(out)
        started = False
        try:
            for rec in StreamReader(fh, validate_crcs=True).records:
                if isinstance(rec, Header):
                    w.start(rec.profile, rec.library)
                    started = True
                    continue
                if not started:
                    w.start()
                    started = True
                if isinstance(rec, Schema):
                    schemas[rec.id] = w.register_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    channels[rec.id] = w.register_channel(
                        rec.topic, rec.message_encoding, schemas.get(rec.schema_id, 0), dict(rec.metadata)
                    )
                elif isinstance(rec, Message) and rec.channel_id in channels:
                    w.add_message(
                        channels[rec.channel_id], rec.log_time, rec.data, rec.publish_time, rec.sequence
                    )
                    n["messages"] += 1
                elif isinstance(rec, Attachment):
                    w.add_attachment(rec.create_time, rec.log_time, rec.name, rec.media_type, rec.data)
                    n["attachments"] += 1
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, dict(rec.metadata))
                    n["metadata"] += 1
            complete = True
        except CORRUPT as exc:
            error = f"{type(exc).__name__}: {exc}" if str(exc) else type(exc).__name__
        if not started:
            raise InputError(f"{src}: not an MCAP file (no header)")
        w.finish()
    return RepairResult(n["messages"], len(channels), n["attachments"], n["metadata"], complete, error)
