"""``gcs-regulator replay``: flight logs back into answers (summary, plots, re-analysis,
re-streaming, export).  One streaming pass over the file; only the channels a question
needs are decoded, the rest are counted.
"""

from __future__ import annotations

import math
import os
import tomllib
from dataclasses import dataclass, field

import numpy as np

from .errors import LogError
from .log.reader import ReadStatus, read_messages
from .metrics import COLUMNS, TickArrays, last_above

DECODED = {"/regulator/tick", "/events", "/flight/summary"}


@dataclass
class FlightLog:
    """What one pass over a log gathered."""

    status: ReadStatus
    counts: dict = field(default_factory=dict)  # topic -> messages
    first_ns: dict = field(default_factory=dict)
    last_ns: dict = field(default_factory=dict)
    ticks: list = field(default_factory=list)  # full tick records, only with keep_ticks
    columns: dict = field(default_factory=lambda: {k: [] for k in COLUMNS})
    events: list = field(default_factory=list)
    summary: dict | None = None

    @property
    def ours(self) -> bool:
        return any(t == "/regulator/tick" for t in self.counts) or self.status.profile == "gcs_regulator"

    def tick_arrays(self) -> TickArrays:
        """The tick columns the metrics need (kept compact, whatever the log's length)."""
        return TickArrays.from_columns(self.columns)

    @property
    def has_ticks(self) -> bool:
        return bool(self.columns["phase"])

    @property
    def duration_s(self) -> float:
        if not self.first_ns:
            return 0.0
        return (max(self.last_ns.values()) - min(self.first_ns.values())) / 1e9

    def mission(self):
        """The flown mission, from the log's attachment (model frame)."""
        from .mission_file import mission_from_dict

        for name in ("mission_model_frame.toml", "mission.toml"):
            if name in self.status.attachments:
                data = tomllib.loads(self.status.attachments[name].decode())
                return mission_from_dict(data, source=f"{self.status.path}:{name}")
        raise LogError(f"{self.status.path}: no mission attachment (not a gcs_regulator flight log)")

    def check_report(self) -> dict | None:
        import json

        raw = self.status.attachments.get("check.json")
        return json.loads(raw) if raw else None


def load(path: str, keep_ticks: bool = False) -> FlightLog:
    """One pass: counts and times per channel, tick columns, events, the fly summary.

    Memory grows only by the compact tick columns (and the full ticks with ``keep_ticks``,
    which plots and re-analysis need)."""
    st = ReadStatus(path, 0)
    log = FlightLog(st)
    counts, first, last = log.counts, log.first_ns, log.last_ns
    cols = [log.columns[k] for k in COLUMNS]
    for topic, t_ns, msg in _iter(path, st, DECODED):
        c = counts.get(topic)
        if c is None:
            counts[topic] = 1
            first[topic] = t_ns
        else:
            counts[topic] = c + 1
        last[topic] = t_ns
        if msg is not None:
            if topic == "/regulator/tick":
                for col, k in zip(cols, COLUMNS):
                    col.append(msg.get(k))
                if keep_ticks:
                    log.ticks.append(msg)
            elif topic == "/events":
                log.events.append(msg)
            elif topic == "/flight/summary":
                log.summary = msg
    return log


def _iter(path, st, decode_topics):
    """Messages with only ``decode_topics`` decoded (others yield ``None``)."""
    from .log.reader import loads

    for topic, t_ns, data in read_messages(path, st, decode=False):
        yield topic, t_ns, (loads(data) if topic in decode_topics else None)


# ---------------------------------------------------------------------------- summary
def analyse(log: FlightLog) -> dict:
    """The replay summary as a dict (printed by :func:`format_summary`)."""
    from .metrics import flight_metrics

    out: dict = {"log": log.status.path, "complete": log.status.complete, "duration_s": log.duration_s,
                 "channels": {t: {"messages": n, "rate_hz": (n - 1) / ((log.last_ns[t] - log.first_ns[t]) / 1e9) if n > 1 and log.last_ns[t] > log.first_ns[t] else 0.0}
                              for t, n in sorted(log.counts.items())},
                 "metadata": log.status.metadata, "ours": log.ours}
    if not log.ours or not log.has_ticks:
        return out
    mission = log.mission()
    check = log.check_report()
    dwell = [s["dwell_time_exact_s"] for s in check["segments"]] if check else [0.0] * mission.n_segments
    bound = [s["dwell_time_bound_s"] for s in check["segments"]] if check else [math.nan] * mission.n_segments
    design = log.status.metadata.get("design", {})
    a = log.tick_arrays()
    rate = float(log.summary.get("loop_rate_hz") or 50.0) if log.summary else 50.0
    nominal = _nominal_rate(a)
    tj = mission.times_s  # the jump times of the hybrid exosystem
    m = flight_metrics(a, tj, dwell[0], mission.permissible_error_m, nominal or rate)
    from dataclasses import asdict

    out["metrics"] = asdict(m)
    eps = mission.permissible_error_m
    segs, flags = [], []
    t, pe = a.t_mission_s[a.mission], a.position_error_m[a.mission]
    for j in range(mission.n_segments):
        sel = (t >= tj[j]) & (t < tj[j + 1])
        if not np.any(sel):
            continue
        ee = pe[sel]
        last = last_above(t, pe, eps, tj[j], tj[j + 1])
        arrival = 0.0 if last is None else last - tj[j]
        seg = {"index": j + 1, "arrival_s": arrival, "predicted_exact_s": dwell[j], "predicted_bound_s": bound[j],
               "max_error_m": float(np.max(ee)), "rms_error_m": float(np.sqrt(np.mean(ee**2))),
               "waypoint_error_m": m.waypoint_errors_m[j] if j < len(m.waypoint_errors_m) else None}
        segs.append(seg)
        if math.isfinite(bound[j]) and arrival > bound[j] + 0.1:
            flags.append(f"segment {j + 1}: arrival at eps_s after {arrival:.2f} s, later than the rigorous bound {bound[j]:.2f} s the check predicted")
        if arrival > tj[j + 1] - tj[j]:
            flags.append(f"segment {j + 1}: never settled within eps_s = {eps:g} m in its {tj[j + 1] - tj[j]:g} s")
        if seg["waypoint_error_m"] is not None and seg["waypoint_error_m"] > eps:
            flags.append(f"waypoint {j + 2}: position error {seg['waypoint_error_m']:.4f} m exceeds eps_s = {eps:g} m")
    out.update(mission=mission.name, design={k: design.get(k) for k in ("plant", "gain", "alpha")}, segments=segs, flags=flags,
               events=[e for e in log.events], fly_summary=log.summary,
               vehicle={k: v for k, v in log.status.metadata.get("vehicle", {}).items() if k in ("mass_kg", "tilt_limit_rad", "rotor_limit_rad_s")})
    return out


def _nominal_rate(a) -> float | None:
    if a.period_ms.size < 3:
        return None
    return 1000.0 / float(np.median(a.period_ms[1:]))


def format_summary(r: dict) -> str:
    lines = [f"log {r['log']}: {'complete' if r['complete'] else 'RECOVERED (cut short)'}, {r['duration_s']:.1f} s, {sum(c['messages'] for c in r['channels'].values())} messages"]
    if "mission" in r:
        d = r["design"]
        lines.append(f"mission {r['mission']}; design {d.get('plant')}/{d.get('gain')}, alpha {float(d['alpha']):.4f}" if d.get("alpha") else f"mission {r['mission']}")
        if r.get("vehicle"):
            lines.append("vehicle " + ", ".join(f"{k} {v}" for k, v in r["vehicle"].items()))
    lines.append("channels:")
    for t, c in r["channels"].items():
        lines.append(f"  {t:45s} {c['messages']:8d}  {c['rate_hz']:8.1f} Hz")
    m = r.get("metrics")
    if m:
        lines.append(f"loop: {m['loop_rate_hz']:.1f} Hz (vehicle time), {m['ticks']} ticks, {m['deadline_misses']} deadline misses, {m['telemetry_gaps']} telemetry gaps, "
                     f"latency p50 {m['latency_p50_ms']:.2f} ms p99 {m['latency_p99_ms']:.2f} ms, jitter {m['jitter_ms']:.2f} ms")
        lines.append(f"tracking: waypoint errors [{', '.join(f'{e:.4f}' for e in m['waypoint_errors_m'])}] m; after the first dwell time "
                     f"max {m['max_error_after_dwell_m']:.4f} m, RMS {m['rms_error_after_dwell_m']:.4f} m")
        lines.append(f"{'seg':>4} {'arrival':>8} {'exact':>8} {'bound':>8} {'max err':>9} {'rms err':>9} {'wp err':>9}")
        for s in r["segments"]:
            lines.append(f"{s['index']:>4} {s['arrival_s']:>8.3f} {s['predicted_exact_s']:>8.3f} {s['predicted_bound_s']:>8.3f} {s['max_error_m']:>9.4f} {s['rms_error_m']:>9.4f} "
                         f"{(s['waypoint_error_m'] if s['waypoint_error_m'] is not None else float('nan')):>9.4f}")
        for e in r["events"]:
            if e["kind"] in ("failsafe", "refused", "forced", "hold", "land", "disarmed"):
                lines.append(f"event {e['kind']}: {e['text']}")
        for f in r["flags"]:
            lines.append(f"DISAGREES WITH THE CHECK: {f}")
        if not r["flags"]:
            lines.append("the flight agrees with the check")
    elif not r.get("ours"):
        lines.append("(not a gcs_regulator flight log: generic summary only)")
    return "\n".join(lines)


# ---------------------------------------------------------------------------- export
def export_csv(path: str, out_dir: str) -> list[str]:
    """One CSV per channel: log_time_ns and the JSON fields flattened (lists → name_i)."""
    import csv

    import orjson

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


def raw_vehicle_packets(path: str):
    """(log_time_ns, bytes) of every packet the vehicle sent (raw, as recorded)."""
    import base64

    import orjson

    for topic, t_ns, data in read_messages(path, decode=False, topics={"/mavlink/raw/in"}):
        yield t_ns, base64.b64decode(orjson.loads(data)["data_b64"])


def export_tlog(path: str, out_dir: str) -> str:
    """A MAVLink .tlog of the vehicle's messages: [8-byte big-endian µs][packet] per message."""
    import struct

    os.makedirs(out_dir, exist_ok=True)
    fn = os.path.join(out_dir, os.path.splitext(os.path.basename(path))[0] + ".tlog")
    with open(fn, "wb") as fh:
        for t_ns, buf in raw_vehicle_packets(path):
            fh.write(struct.pack(">Q", (t_ns // 1000) & ~3) + buf)
    return fn


def stream(path: str, url: str, speed: float = 1.0, say=print) -> int:
    """Re-send the vehicle's recorded packets to ``url`` at the recorded timing / ``speed``.

    A reader thread decodes the log ahead into a bounded queue (decompressing a chunk takes
    milliseconds, which must not delay a send); the GIL switch interval is shortened while
    streaming so the sender gets the interpreter back within ~0.5 ms.
    """
    import queue
    import sys
    import threading
    import time

    from .link.mavlink import connect

    conn = connect(url, 1, 1)
    q: queue.Queue = queue.Queue(maxsize=20000)
    done = object()

    def read():
        try:
            for item in raw_vehicle_packets(path):
                q.put(item)
        finally:
            q.put(done)

    import gc

    old = sys.getswitchinterval()
    sys.setswitchinterval(0.0005)
    reader = threading.Thread(target=read, daemon=True, name="replay-reader")
    reader.start()
    # let the reader get ahead (a full queue, or the whole log) before the clock starts
    deadline = time.monotonic() + 2.0
    while reader.is_alive() and not q.full() and time.monotonic() < deadline:
        time.sleep(0.01)
    gc_was = gc.isenabled()
    gc.disable()  # a collection pass mid-stream would delay sends by milliseconds
    n = 0
    t0_log = None
    t0 = time.monotonic()
    try:
        while (item := q.get()) is not done:
            t_ns, buf = item
            if t0_log is None:
                t0_log = t_ns
            due = t0 + (t_ns - t0_log) / 1e9 / speed
            delay = due - time.monotonic()
            if delay > 0:
                # a plain sleep (no spinning): a process that sleeps is woken promptly by the
                # scheduler, while one that spins gets preempted for many milliseconds
                time.sleep(delay)
            conn.write(buf)
            n += 1
    finally:
        sys.setswitchinterval(old)
        if gc_was:
            gc.enable()
        conn.close()
    say(f"replay: streamed {n} vehicle packets to {url} at {speed:g}x")
    return n


# ---------------------------------------------------------------------------- re-analysis
def reanalyse(log: FlightLog, plant: str | None, gain: str | None, poles) -> dict:
    """Check and simulate the log's mission from its own start state with another design."""
    from .check import run_check
    from .design import design
    from .plants import make_plant
    from .simulate import simulate

    mission = log.mission()
    mt = [t for t in log.ticks if t.get("phase") == "mission"]
    if not mt:
        raise LogError(f"{log.status.path}: no mission ticks to re-analyse")
    x0 = np.array(mt[0]["x"])
    d = design(make_plant(plant or "attitude", mission.vehicle), gain or "lqr", poles=poles)
    chk = run_check(mission, d, x0)
    rate = _nominal_rate(TickArrays.from_ticks(log.ticks)) or 50.0
    sim = simulate(mission, d, x0, dt=1e-3, control_rate_hz=rate)
    t = np.array([k["t_mission_s"] for k in mt])
    flown = np.array([k["position_error_m"] for k in mt])
    return {"design": {"plant": d.plant.name, "gain": d.gain, "alpha": d.alpha}, "check": chk, "sim": sim, "t": t, "flown": flown,
            "simulated": np.interp(t, sim.t_s, sim.position_error_norm), "mission": mission}


def format_reanalysis(r: dict) -> str:
    chk, sim = r["check"], r["sim"]
    lines = [f"re-analysis with design {r['design']['plant']}/{r['design']['gain']} (alpha {r['design']['alpha']:.4f}) from the flight's start state:",
             f"{'seg':>4} {'exact dwell':>11} {'bound':>8} {'sim arrival':>11} {'flown arrival':>13} {'sim wp err':>10}"]
    t, fl = r["t"], r["flown"]
    tj = r["mission"].times_s
    wps = sim.waypoint_errors()
    for j, s in enumerate(chk.segments):
        last = last_above(t, fl, r["mission"].permissible_error_m, tj[j], tj[j + 1])
        fa = 0.0 if last is None else last - tj[j]
        lines.append(f"{s.index:>4} {s.dwell_time_exact_s:>11.3f} {s.dwell_time_bound_s:>8.3f} {sim.arrival_time(r['mission'].permissible_error_m, j):>11.3f} {fa:>13.3f} {wps[j]:>10.4f}")
    rms = float(np.sqrt(np.mean((r["flown"] - r["simulated"]) ** 2)))
    lines.append(f"feasible by the check: {chk.feasible}; RMS difference flown vs simulated position error: {rms:.4f} m")
    return "\n".join(lines)
