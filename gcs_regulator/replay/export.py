"""Export a flight log: one CSV or Parquet file per channel, or a MAVLink telemetry log (``.tlog``)."""

from __future__ import annotations

import base64
import csv
import os
import struct

import orjson

from ..errors import InputError
from ..log.reader import ReadStatus, read_messages
from ..log.schemas import TICK_COMPONENTS


#: rows held per channel before a Parquet row group is written (bounded memory on any log)
PARQUET_ROWS = 10_000


def _records(path: str):
    """(channel, log_time_ns, flat record) of every message, array fields named by
    :data:`gcs_regulator.log.schemas.TICK_COMPONENTS` on the tick channel."""
    st = ReadStatus(path, 0)
    for topic, t_ns, data in read_messages(path, st, decode=False):
        try:
            rec = orjson.loads(data)
        except orjson.JSONDecodeError:
            rec = {"data_hex": bytes(data).hex()}
        names = TICK_COMPONENTS if topic == "/regulator/tick" else {}
        flat = _flatten(rec, names=names) if isinstance(rec, dict) else {"value": rec}
        yield topic, t_ns, {"log_time_ns": t_ns, **flat}


def _columns(path: str) -> dict:
    """Per channel, every field any of its records has (in the order first seen) and its type
    (bool, int, float or str; an int column that also holds floats is float)."""
    cols: dict = {}
    for topic, _, rec in _records(path):
        c = cols.setdefault(topic, {})
        for k, v in rec.items():
            c[k] = _merge(c.get(k), _kind(v))
    return cols


def _merge(was: str | None, kind: str | None) -> str | None:
    if kind is None or was == kind:
        return was if kind is None else kind
    if was is None:
        return kind
    return "float" if {was, kind} == {"int", "float"} else "str"


def _kind(v) -> str | None:
    if v is None:
        return None
    if isinstance(v, bool):
        return "bool"
    if isinstance(v, int):
        return "int" if -(2**63) <= v < 2**63 else "float"
    if isinstance(v, float):
        return "float"
    return "str"


def _file_name(out_dir: str, topic: str, ext: str) -> str:
    return os.path.join(out_dir, topic.strip("/").replace("/", "__") + ext)


def export_csv(path: str, out_dir: str) -> list[str]:
    """One CSV per channel: ``log_time_ns`` and every field any of its records has, arrays as
    ``field.entry`` (the tick's ``x.vx_m_s``, ``w.ref_x_m``; others ``field.0`` …) and nested
    objects as ``object.field``; a field a record lacks is empty."""
    os.makedirs(out_dir, exist_ok=True)
    cols = _columns(path)
    writers: dict = {}
    handles = []
    try:
        for topic, _, rec in _records(path):
            w = writers.get(topic)
            if w is None:
                fh = open(_file_name(out_dir, topic, ".csv"), "w", newline="")
                handles.append(fh)
                w = writers[topic] = csv.DictWriter(fh, fieldnames=list(cols[topic]))
                w.writeheader()
            w.writerow(rec)
    finally:
        for fh in handles:
            fh.close()
    return [_file_name(out_dir, t, ".csv") for t in writers]


def export_parquet(path: str, out_dir: str) -> list[str]:
    """One Parquet file per channel, its columns named and typed as :func:`export_csv`'s
    (written in row groups of :data:`PARQUET_ROWS`, so memory stays bounded)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    types = {
        "bool": pa.bool_(),
        "int": pa.int64(),
        "float": pa.float64(),
        "str": pa.string(),
        None: pa.string(),
    }
    os.makedirs(out_dir, exist_ok=True)
    cols = _columns(path)
    schemas = {t: pa.schema([(k, types[v]) for k, v in c.items()]) for t, c in cols.items()}
    writers: dict = {}
    buffers: dict = {}

    def flush(topic):
        rows = buffers.pop(topic, [])
        if rows:
            schema = schemas[topic]
            table = pa.Table.from_pylist([_typed(r, cols[topic]) for r in rows], schema=schema)
            if topic not in writers:
                writers[topic] = pq.ParquetWriter(_file_name(out_dir, topic, ".parquet"), schema)
            writers[topic].write_table(table)

    try:
        for topic, _, rec in _records(path):
            buffers.setdefault(topic, []).append(rec)
            if len(buffers[topic]) >= PARQUET_ROWS:
                flush(topic)
        for topic in list(buffers):
            flush(topic)
    finally:
        for w in writers.values():
            w.close()
    return [_file_name(out_dir, t, ".parquet") for t in writers]


def _typed(rec: dict, kinds: dict) -> dict:
    """``rec`` with each value as its column's type (an int in a float column, anything in a str one)."""
    out = {}
    for k, kind in kinds.items():
        v = rec.get(k)
        if v is None:
            out[k] = None
        elif kind == "float":
            out[k] = float(v)
        elif kind in ("str", None):
            out[k] = v if isinstance(v, str) else orjson.dumps(v).decode()
        else:
            out[k] = v
    return out


def _flatten(d: dict, prefix: str = "", names: dict | None = None) -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        elif isinstance(v, list) and all(not isinstance(x, (list, dict)) for x in v):
            entries = (names or {}).get(k)
            if entries is None or len(entries) != len(v):
                entries = [str(i) for i in range(len(v))]
            for name, x in zip(entries, v):
                out[f"{key}.{name}"] = x
        elif isinstance(v, list):
            out[key] = orjson.dumps(v).decode()
        else:
            out[key] = v
    return out


def raw_vehicle_packets(path: str, topics=("/mavlink/raw/in",)):
    """(log_time_ns, bytes) of every packet the vehicle sent (raw, as recorded); with
    ``topics`` also ``/mavlink/raw/out``, the ground station's own, in the order logged."""
    for topic, t_ns, data in read_messages(path, decode=False, topics=set(topics)):
        yield t_ns, base64.b64decode(orjson.loads(data)["data_b64"])


def export_tlog(path: str, out: str) -> str:
    """A MAVLink .tlog of both directions, as MAVProxy writes one: [8-byte big-endian µs][packet]
    per message, the vehicle's and the ground station's in the order they were logged.  ``out``
    is the ``.tlog`` to write, or a folder to write ``<log name>.tlog`` into."""
    if out.lower().endswith(".tlog"):
        fn = out
    else:
        os.makedirs(out, exist_ok=True)
        fn = os.path.join(out, os.path.splitext(os.path.basename(path))[0] + ".tlog")
    packets = 0
    with open(fn, "wb") as fh:
        for t_ns, buf in raw_vehicle_packets(path, ("/mavlink/raw/in", "/mavlink/raw/out")):
            fh.write(struct.pack(">Q", (t_ns // 1000) & ~3) + buf)
            packets += 1
    if not packets:
        os.remove(fn)
        raise InputError(
            f"{path}: no raw MAVLink packets (/mavlink/raw/in, /mavlink/raw/out) to write as a .tlog"
        )
    return fn
