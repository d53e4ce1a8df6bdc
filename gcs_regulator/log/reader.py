"""Reading flight logs: streaming, linear in size, robust to a file cut short.

:func:`read_messages` walks the file with mcap's *non-seeking* reader (it needs no summary
or footer), decodes JSON messages on request, and stops cleanly at a truncation, recording
how much it recovered.  Memory stays flat: nothing is kept but the current record.
"""

from __future__ import annotations

import io
import os
import struct
import zlib
from dataclasses import dataclass, field
from typing import Iterator

import orjson
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.records import Attachment, Channel, Header, Metadata, Schema

from ..errors import LogError

#: what a cut or corrupt MCAP file raises while it is parsed (a bug raises something else)
CORRUPT = (
    struct.error,
    zstandard.ZstdError,
    zlib.error,
    McapError,
    EOFError,
    ValueError,
    IndexError,
    KeyError,
)

MAGIC = b"\x89MCAP0\r\n"
#: no chunk this project writes comes near this (4 MiB chunks); a larger claim is corruption
MAX_CHUNK_BYTES = 1 << 30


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
        return (
            f"{self.path}: the log is cut short ({self.error}); recovered {self.messages} messages "
            f"from the first {self.bytes_recovered} of {self.size_bytes} bytes ({pct:.1f} %)"
        )


def loads(data: bytes):
    """JSON → Python (orjson; the stdlib for NaN/Infinity literals other writers use)."""
    try:
        return orjson.loads(data)
    except orjson.JSONDecodeError:
        import json

        return json.loads(data)


def open_log(path: str):
    """Open and validate the magic; clear errors for missing, empty and non-MCAP files."""
    try:
        fh = open(path, "rb")
    except FileNotFoundError:
        raise LogError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise LogError(f"{path}: is a directory, expected an MCAP file") from None
    except (OSError, ValueError) as exc:
        raise LogError(f"{path!r}: cannot be read ({exc})") from None
    head = fh.read(len(MAGIC))
    if len(head) == 0:
        fh.close()
        raise LogError(f"{path}: empty file, not an MCAP log")
    if head != MAGIC:
        fh.close()
        raise LogError(f"{path}: not an MCAP file (bad magic bytes)")
    fh.seek(0)
    return fh


_MSG = struct.Struct("<HIQQ")
_LEN = struct.Struct("<Q")
_CHUNK_HEAD = struct.Struct("<QQQI")


def _record(cls, body) -> object:
    return cls.read(ReadDataStream(io.BytesIO(bytes(body))))


def read_messages(
    path: str, status: ReadStatus | None = None, decode: bool = True, topics: set | None = None
) -> Iterator[tuple[str, int, object]]:
    """Yield ``(topic, log_time_ns, message)`` for every message, in file order.

    ``message`` is the decoded JSON object (``decode=True`` and a JSON channel) or the raw
    bytes.  ``status`` (optional) is filled with channels, metadata, attachments and whether
    the file was complete.  A truncated or corrupt file ends the iteration at the last
    complete record (chunk) without raising.

    This is mcap's non-seeking read specialised for speed: records are framed with
    ``struct`` and chunks decompressed directly; message records are sliced in place and
    message-index records skipped, while every other record is parsed by mcap's own record
    classes.  (mcap's ``StreamReader`` parses ~160 000 messages/s here; this ~5× more.)
    """
    # long: one streaming pass over the MCAP records with the recovery of a file cut short
    st = status if status is not None else ReadStatus(path, 0)
    fh = open_log(path)  # a missing file or a folder: one LogError naming it
    st.size_bytes = os.fstat(fh.fileno()).st_size
    schemas: dict[int, str] = {}
    topic_of: dict[int, str] = {}
    json_ch: set[int] = set()
    wanted: dict[int, bool] = {}
    pos = 0

    def handle(op: int, body):
        if op == Opcode.CHANNEL:
            ch = _record(Channel, body)
            topic_of[ch.id] = ch.topic
            st.channels[ch.id] = (ch.topic, ch.message_encoding, schemas.get(ch.schema_id, ""))
            if ch.message_encoding == "json":
                json_ch.add(ch.id)
            wanted[ch.id] = topics is None or ch.topic in topics
        elif op == Opcode.SCHEMA:
            sc = _record(Schema, body)
            schemas[sc.id] = sc.name
        elif op == Opcode.METADATA:
            md = _record(Metadata, body)
            st.metadata[md.name] = dict(md.metadata)
        elif op == Opcode.ATTACHMENT:
            at = _record(Attachment, body)
            st.attachments[at.name] = at.data
        elif op == Opcode.HEADER:
            st.profile = _record(Header, body).profile

    try:
        if fh.read(len(MAGIC)) != MAGIC:
            raise LogError(f"{path}: not an MCAP file (bad magic bytes)")
        pos = len(MAGIC)
        size = os.fstat(fh.fileno()).st_size
        while True:
            head = fh.read(9)
            if len(head) < 9:
                raise EOFError("file ends inside a record header" if head else "file ends without a footer")
            op = head[0]
            (length,) = _LEN.unpack_from(head, 1)
            if pos + 9 + length > size:  # a cut file, or a corrupt length: never allocate it
                raise EOFError(
                    f"record {op:#04x} at byte {pos} claims {length} bytes beyond the end of the file"
                )
            body = fh.read(length)
            if len(body) < length:
                raise EOFError(f"record {op:#04x} at byte {pos} is cut short")
            if op == Opcode.CHUNK:
                _, _, usize, crc = _CHUNK_HEAD.unpack_from(body, 0)
                (clen,) = struct.unpack_from("<I", body, 28)
                compression = bytes(body[32 : 32 + clen]).decode()
                o = 32 + clen
                (dlen,) = _LEN.unpack_from(body, o)
                data = body[o + 8 : o + 8 + dlen]
                if usize > MAX_CHUNK_BYTES:
                    raise ValueError(f"chunk at byte {pos} claims {usize} uncompressed bytes")
                if compression == "zstd":
                    data = zstandard.ZstdDecompressor().decompress(data, max_output_size=usize)
                elif compression == "lz4":
                    import lz4.frame

                    data = lz4.frame.decompress(data)
                elif compression:
                    raise McapError(f"unsupported chunk compression {compression!r}")
                if crc and zlib.crc32(data) != crc:
                    raise McapError(f"chunk at byte {pos} fails its CRC")
                mv = memoryview(data)
                i, n = 0, len(data)
                out = []
                while i < n:
                    iop = data[i]
                    (ilen,) = _LEN.unpack_from(data, i + 1)
                    if iop == Opcode.MESSAGE:
                        cid, _, log_time, _ = _MSG.unpack_from(data, i + 9)
                        if wanted.get(cid, topics is None):
                            out.append((cid, log_time, mv[i + 31 : i + 9 + ilen]))
                        else:
                            st.messages += 1
                    else:
                        handle(iop, mv[i + 9 : i + 9 + ilen])
                    i += 9 + ilen
                pos += 9 + length
                st.bytes_recovered = pos
                for cid, log_time, payload in out:
                    st.messages += 1
                    if decode and cid in json_ch:
                        yield topic_of.get(cid, "?"), log_time, loads(payload)
                    else:
                        yield topic_of.get(cid, "?"), log_time, payload
                continue
            if op == Opcode.MESSAGE:
                cid, _, log_time, _ = _MSG.unpack_from(body, 0)
                st.messages += 1
                if wanted.get(cid, topics is None):
                    payload = body[22:]
                    yield (
                        topic_of.get(cid, "?"),
                        log_time,
                        (loads(payload) if decode and cid in json_ch else payload),
                    )
            elif op == Opcode.FOOTER:
                st.complete = True
                pos += 9 + length
                st.bytes_recovered = pos
                return
            elif op != Opcode.MESSAGE_INDEX:
                handle(op, body)
            pos += 9 + length
            if op != Opcode.DATA_END:
                st.bytes_recovered = pos
    except LogError:
        raise
    except CORRUPT as exc:  # a cut or corrupt file: keep what came before
        st.error = f"{exc}" if str(exc) else type(exc).__name__
        st.complete = False
    finally:
        fh.close()
