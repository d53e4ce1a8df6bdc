"""A MAVLink telemetry log (``.tlog``): what QGroundControl and MAVProxy record, and what
``replay --export tlog`` writes — every packet after an 8-byte big-endian µs time stamp, read
with pymavlink's own reader (``mavutil.mavlogfile``).

:func:`read_tlog` gathers one pass: the message counts per sender, the vehicle's modes and
arming from its HEARTBEATs, its STATUSTEXTs, and the series identify fits
(:func:`gcs_regulator.replay.sources.from_tlog`: ATTITUDE, LOCAL_POSITION_NED, and the attitude
setpoints a ground station sent — SET_ATTITUDE_TARGET — else the vehicle's ATTITUDE_TARGET).  :func:`summary` is
replay's account of it.  Times are the recording's (wall s from the first packet).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError
from ..theory import frames

#: MAVLink 1 and 2 start-of-frame bytes
_STX = (0xFE, 0xFD)
#: MAV_TYPE_GCS and MAV_AUTOPILOT_INVALID: a HEARTBEAT from a ground station, not a vehicle
_MAV_TYPE_GCS = 6
_MAV_AUTOPILOT_INVALID = 8
_MAV_MODE_FLAG_SAFETY_ARMED = 128


def is_tlog(path: str) -> bool:
    """True when ``path`` starts as a tlog does: a time stamp, then a whole MAVLink frame, then
    another time stamp and frame (or the file's end)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(2 * (8 + 280))
    except OSError:
        return False
    at = 0
    for _ in range(2):
        if at == len(head) and at > 0:
            return True
        if len(head) < at + 10 or head[at + 8] not in _STX:
            return False
        at += 8 + _frame_length(head[at + 8 :])
    return True


def _frame_length(frame: bytes) -> int:
    """The length of the MAVLink frame ``frame`` starts with (v1: 8 + payload; v2: 12 + payload,
    13 more when signed)."""
    if frame[0] == 0xFE:
        return 8 + frame[1]
    return 12 + frame[1] + (13 if len(frame) > 2 and frame[2] & 0x01 else 0)


@dataclass
class Tlog:
    """One pass over a tlog (times in s from its first packet)."""

    path: str
    start_unix_s: float = math.nan
    end_s: float = 0.0
    bad_bytes: int = 0
    #: (system, component, message type) → count
    counts: dict = field(default_factory=dict)
    vehicle_system: int | None = None
    #: (t_s, mode name, armed) at every change seen in the vehicle's HEARTBEATs
    modes: list = field(default_factory=list)
    statustext: list = field(default_factory=list)  # (t_s, severity, text)
    #: (t, vehicle time s, roll, pitch, yaw, p, q, r) FRD, rad
    attitude: list = field(default_factory=list)
    position: list = field(default_factory=list)  # (t, vehicle time s, x, y, z, vx, vy, vz) NED
    setpoint_sent: list = field(default_factory=list)  # (t, qw, qx, qy, qz, thrust)
    setpoint_target: list = field(default_factory=list)  # ATTITUDE_TARGET, as above


def read_tlog(path: str) -> Tlog:
    """Read ``path`` in one pass, or raise one InputError naming it."""
    from ..link.mavlink import mavutil

    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    if not is_tlog(path):
        raise InputError(f"{path}: not a MAVLink telemetry log (.tlog: 8-byte µs time stamp, then a packet)")
    out = Tlog(path)
    said = io.StringIO()  # pymavlink prints what it cannot parse: kept off stdout (--json)
    with contextlib.redirect_stdout(said):
        mlog = mavutil.mavlogfile(path, robust_parsing=True, notimestamps=False)
        try:
            while True:
                m = mlog.recv_msg()
                if m is None:
                    break
                _take(out, m, mavutil.mode_string_v10)
        finally:
            mlog.close()
    return out


def _take(out: Tlog, m, mode_name) -> None:
    kind = m.get_type()
    if kind == "BAD_DATA":
        out.bad_bytes += len(m.get_msgbuf() or b"")
        return
    t_unix = float(getattr(m, "_timestamp", 0.0) or 0.0)
    if math.isnan(out.start_unix_s):
        out.start_unix_s = t_unix
    t = t_unix - out.start_unix_s
    out.end_s = max(out.end_s, t)
    sysid, compid = m.get_srcSystem(), m.get_srcComponent()
    key = (sysid, compid, kind)
    out.counts[key] = out.counts.get(key, 0) + 1
    if kind == "HEARTBEAT":
        if out.vehicle_system is None and m.type != _MAV_TYPE_GCS and m.autopilot != _MAV_AUTOPILOT_INVALID:
            out.vehicle_system = sysid
        if sysid == out.vehicle_system:
            state = (mode_name(m), bool(m.base_mode & _MAV_MODE_FLAG_SAFETY_ARMED))
            if not out.modes or out.modes[-1][1:] != state:
                out.modes.append((t, *state))
        return
    if kind == "SET_ATTITUDE_TARGET":
        out.setpoint_sent.append((t, *m.q, m.thrust))
        return
    if sysid != out.vehicle_system:
        return
    if kind == "ATTITUDE":
        out.attitude.append(
            (t, m.time_boot_ms / 1e3, m.roll, m.pitch, m.yaw, m.rollspeed, m.pitchspeed, m.yawspeed)
        )
    elif kind == "LOCAL_POSITION_NED":
        out.position.append((t, m.time_boot_ms / 1e3, m.x, m.y, m.z, m.vx, m.vy, m.vz))
    elif kind == "ATTITUDE_TARGET":
        out.setpoint_target.append((t, *m.q, m.thrust))
    elif kind == "STATUSTEXT":
        out.statustext.append((t, int(m.severity), str(m.text)))


def summary(log: Tlog) -> dict:
    """replay's account of a tlog: messages per sender and type (rates over the recording's
    span), the vehicle's modes with their durations, the time armed, its STATUSTEXTs and the
    extent of the path its LOCAL_POSITION_NED drew (NWU)."""
    span = log.end_s
    channels = {
        f"{kind} from {sys_}/{comp}": {
            "messages": n,
            "rate_hz": n / span if span > 0 else 0.0,
        }
        for (sys_, comp, kind), n in sorted(log.counts.items())
    }
    modes = [
        {"mode": mode, "armed": armed, "start_s": t, "duration_s": (nxt[0] if nxt else span) - t}
        for (t, mode, armed), nxt in zip(log.modes, [*log.modes[1:], None])
    ]
    out: dict = {
        "log": log.path,
        "format": "tlog",
        "complete": True,
        "duration_s": span,
        "channels": channels,
        "ours": False,
        "vehicle_system": log.vehicle_system,
        "bad_bytes": log.bad_bytes,
        "modes": modes,
        "armed_s": sum(m["duration_s"] for m in modes if m["armed"]),
        "statustext": [{"t_s": t, "severity": s, "text": x} for t, s, x in log.statustext],
    }
    if log.position:
        p = frames.ned_to_nwu(np.array(log.position)[:, 2:5])
        v = np.array(log.position)[:, 5:8]
        out["path"] = {
            "samples": len(log.position),
            "min_m": p.min(axis=0).tolist(),
            "max_m": p.max(axis=0).tolist(),
            "climb_m": float(p[:, 2].max() - p[0, 2]),
            "max_speed_m_s": float(np.linalg.norm(v, axis=1).max()),
        }
    return out


def format_summary(r: dict) -> str:
    """The text of :func:`summary`."""
    lines = [
        f"tlog {r['log']}: {r['duration_s']:.1f} s recorded, {sum(c['messages'] for c in r['channels'].values())} messages"
        + (f", {r['bad_bytes']} unreadable bytes skipped" if r["bad_bytes"] else ""),
        f"vehicle: system {r['vehicle_system']}"
        if r["vehicle_system"] is not None
        else "vehicle: no HEARTBEAT from a vehicle",
        f"armed {r['armed_s']:.1f} s; modes:",
    ]
    lines += [
        f"  {m['start_s']:8.1f} s  {m['mode']:<14} {'armed' if m['armed'] else 'disarmed':<9} {m['duration_s']:7.1f} s"
        for m in r["modes"]
    ]
    p = r.get("path")
    if p:
        lo, hi = p["min_m"], p["max_m"]
        lines.append(
            f"path (LOCAL_POSITION_NED as NWU, {p['samples']} samples): x {lo[0]:.2f} … {hi[0]:.2f} m, "
            f"y {lo[1]:.2f} … {hi[1]:.2f} m, z {lo[2]:.2f} … {hi[2]:.2f} m; climbed {p['climb_m']:.2f} m, "
            f"fastest {p['max_speed_m_s']:.2f} m/s"
        )
    lines.append("messages (sender system/component; rates over the recording):")
    lines += [f"  {t:45s} {c['messages']:8d}  {c['rate_hz']:8.2f} Hz" for t, c in r["channels"].items()]
    lines += [f"statustext {s['t_s']:8.1f} s  [{s['severity']}] {s['text']}" for s in r["statustext"]]
    return "\n".join(lines)
