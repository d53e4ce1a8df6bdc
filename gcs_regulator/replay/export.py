"""Export a flight log: one CSV per channel, or a MAVLink telemetry log (``.tlog``)."""

from __future__ import annotations

import base64
import csv
import os
import struct

import orjson

from ..log.reader import ReadStatus, read_messages


def export_csv(path: str, out_dir: str) -> list[str]:
    """One CSV per channel: log_time_ns and the JSON fields flattened (lists → name_i)."""
    os.makedirs(out_dir, exist_ok=True)
    writers: dict = {}
    files = []
    handles = []
    st = ReadStatus(path, 0)
    try:
        for topic, t_ns, data in read_messages(path, st, decode=False):
            try:
                rec = orjson.loads(data)
            except orjson.JSONDecodeError:
                rec = {"data_hex": bytes(data).hex()}
            flat = _flatten(rec) if isinstance(rec, dict) else {"value": rec}
            w = writers.get(topic)
            if w is None:
                fn = os.path.join(out_dir, topic.strip("/").replace("/", "__") + ".csv")
                fh = open(fn, "w", newline="")
                handles.append(fh)
                w = csv.DictWriter(fh, fieldnames=["log_time_ns", *flat.keys()], extrasaction="ignore")
                w.writeheader()
                writers[topic] = w
                files.append(fn)
            flat["log_time_ns"] = t_ns
            w.writerow(flat)
    finally:
        for fh in handles:
            fh.close()
    return files


def _flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(_flatten(v, key + "."))
        elif isinstance(v, list) and all(not isinstance(x, (list, dict)) for x in v):
            for i, x in enumerate(v):
                out[f"{key}_{i}"] = x
        else:
            out[key] = v
    return out


def raw_vehicle_packets(path: str, topics=("/mavlink/raw/in",)):
    """(log_time_ns, bytes) of every packet the vehicle sent (raw, as recorded); with
    ``topics`` also ``/mavlink/raw/out``, the ground station's own, in the order logged."""
    for topic, t_ns, data in read_messages(path, decode=False, topics=set(topics)):
        yield t_ns, base64.b64decode(orjson.loads(data)["data_b64"])


def export_tlog(path: str, out_dir: str) -> str:
    """A MAVLink .tlog of both directions, as MAVProxy writes one: [8-byte big-endian µs][packet]
    per message, the vehicle's and the ground station's in the order they were logged."""
    os.makedirs(out_dir, exist_ok=True)
    fn = os.path.join(out_dir, os.path.splitext(os.path.basename(path))[0] + ".tlog")
    with open(fn, "wb") as fh:
        for t_ns, buf in raw_vehicle_packets(path, ("/mavlink/raw/in", "/mavlink/raw/out")):
            fh.write(struct.pack(">Q", (t_ns // 1000) & ~3) + buf)
    return fn
