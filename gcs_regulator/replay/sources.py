"""Flight data for :mod:`gcs_regulator.identify.fit` from the logs pilots have: this project's MCAP
flight log, an ArduPilot dataflash log (``.BIN``, pymavlink's DFReader), a PX4 ULog
(``pyulog``) or a ground station's telemetry log (``.tlog``, :mod:`.tlog`).  Every source is converted to the model frame (NWU / FLU) by :mod:`..frames`.
"""

from __future__ import annotations

import contextlib
import io
import json

import math
import os

import numpy as np

from ..theory import frames
from ..theory.disturbance import VelocityBiasEstimator
from ..errors import InputError
from ..identify.fit import FlightData
from ..identify.manoeuvre import IDENT_SUFFIX, manoeuvre_quiet
from ..log.reader import MAGIC, ReadStatus, read_messages
from .tlog import is_tlog, read_tlog

#: the first bytes of a dataflash log (HEAD1 0xA3, HEAD2 0x95, FMT 128) and of a ULog
DATAFLASH_MAGIC = b"\xa3\x95\x80"
ULOG_MAGIC = b"ULog\x01\x12\x35"
#: samples more than this far above the height the vehicle started at count as flown (m)
AIRBORNE_M = 0.3


def load_flight_data(path: str) -> FlightData:
    """The flight data of ``path``, whichever of the three kinds it is (by its first bytes)."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except (OSError, ValueError) as exc:
        raise InputError(f"{path!r}: {getattr(exc, 'strerror', None) or exc}") from None
    if head.startswith(MAGIC[:5]):
        return from_mcap(path)
    if head.startswith(DATAFLASH_MAGIC):
        return from_dataflash(path)
    if head.startswith(ULOG_MAGIC[:4]):
        return from_ulog(path)
    if is_tlog(path):
        return from_tlog(path)
    raise InputError(
        f"{path}: neither an MCAP flight log, an ArduPilot dataflash log (.BIN), a PX4 ULog nor a MAVLink telemetry log (.tlog)"
    )


#: bandwidth (rad/s) of the bias removed from an onboard log's velocity before identification:
#: its slow bias only, so that the fits (below 1 Hz) see the estimate's own velocity.  Against
#: PX4 SIH's SIH_KDV of 1.0 the drag came out 0.70 raw, 1.03 at 0.5 rad/s, 0.70 at 2 and 0.61
#: at 5 (fly's default, where the velocity below it is the position's rate)
ONBOARD_VELOCITY_BIAS_BANDWIDTH_RAD_S = 0.5


def _slow_bias_removed(t_s, pos_nwu, vel_nwu) -> np.ndarray:
    """The velocities with their slow bias removed by the velocity-bias estimate
    (:class:`~gcs_regulator.theory.disturbance.VelocityBiasEstimator`) at
    :data:`ONBOARD_VELOCITY_BIAS_BANDWIDTH_RAD_S`.  PX4 SIH's estimated velocity is 1.5× its
    position's rate in manoeuvres (docs/autopilots.md): raw, the drag came out 0.70 for its
    SIH_KDV of 1.0; so corrected, 1.03."""
    est = VelocityBiasEstimator(ONBOARD_VELOCITY_BIAS_BANDWIDTH_RAD_S)
    out = np.empty_like(np.asarray(vel_nwu, float))
    x = np.zeros(12)
    for k, (t, p, v) in enumerate(zip(t_s, pos_nwu, vel_nwu)):
        x[[0, 2, 4]], x[[1, 3, 5]] = p, v
        out[k] = est.correct(float(t), x)[[1, 3, 5]]
    return out


def _airborne(z: np.ndarray) -> np.ndarray:
    return z > (z[0] if z.size else 0.0) + AIRBORNE_M


def from_mcap(path: str) -> FlightData:
    """This project's ticks: the state the loop measured, the setpoint it sent, the thrust."""
    rows = [
        m
        for _, _, m in read_messages(path, topics={"/regulator/tick"})
        if m.get("phase") in ("takeoff", "mission", "hover") and m.get("setpoints", "attitude") == "attitude"
    ]
    if not rows:
        raise InputError(f"{path}: no attitude-setpoint ticks (/regulator/tick) to identify from")
    x = np.array([r["x"] for r in rows])
    sel = _airborne(x[:, 4])
    if sel.sum() < 100:
        raise InputError(f"{path}: only {int(sel.sum())} airborne ticks: too short a flight to identify from")
    u = np.array([r["u"] for r in rows])
    st = ReadStatus(path, 0)
    for _ in read_messages(path, st, decode=False, topics=set()):
        pass
    bw = st.metadata.get("design", {}).get("estimator_bandwidth_rad_s")
    # d̂ where the observer ran over the mission (not frozen): the gusts' evidence, from the
    # manoeuvres the verdict is for (the hover's stop after a mission that ends moving is harder
    # than any of them: on the ArduCopter SITL, calm, its 0.8 m/s² doubled the y excursion); NaN elsewhere
    d_hat = np.array(
        [
            (r.get("d_hat_m_s2") or [np.nan] * 3)
            if r.get("phase") == "mission" and not r.get("estimator_frozen")
            else [np.nan] * 3
            for r in rows
        ],
        float,
    )
    # the angles as the ATTITUDE sampled them, with its rates (the loop carried them to the
    # position's time, not the rates): one instant's attitude, its stream's phase in the delay
    age = np.array([r.get("attitude_age_ms", 0.0) for r in rows]) / 1000.0
    angles = x[:, [6, 8, 10]] - age[:, None] * x[:, [7, 9, 11]]
    return FlightData(
        np.array([r["time_boot_ms"] for r in rows])[sel] / 1000.0,
        angles[sel],
        x[sel][:, [7, 9, 11]],
        u[sel][:, 1:4],
        np.array([r["thrust"] for r in rows])[sel],
        x[sel][:, [1, 3, 5]],
        "mcap",
        position_m=x[sel][:, [0, 2, 4]],
        d_hat_m_s2=d_hat[sel] if any(r.get("d_hat_m_s2") is not None for r in rows) else None,
        observer_bandwidth_rad_s=tuple(json.loads(bw)) if bw else (2.0, 2.0, 2.0),
        quiet=_quiet(rows, st.metadata)[sel],
        **_flown_drag(st.metadata),
    )


def _flown_drag(metadata: dict) -> dict:
    """The drag per kg of the model the flight flew (its log's vehicle), as FlightData's fields."""
    v = metadata.get("vehicle") or {}
    try:
        mass = float(v["mass_kg"])
        lin = tuple(float(v[f"drag_{a}_n_s_m"]) / mass for a in "xyz")
        quad = float(v.get("drag_quadratic_n_s2_m2", 0.0)) / mass
    except (KeyError, ValueError, ZeroDivisionError):
        return {}
    return {"flown_drag_per_kg": lin, "flown_drag_quadratic_per_kg": quad}


def _quiet(rows: list, metadata: dict) -> np.ndarray:
    """The ticks the floors are measured on: all but an identification flight's take-off climb,
    doublets and their settling (:func:`gcs_regulator.identify.manoeuvre.manoeuvre_quiet`)."""
    if not str(metadata.get("mission", {}).get("name", "")).endswith(IDENT_SUFFIX):
        return np.ones(len(rows), bool)
    t = np.array([r.get("t_mission_s", 0.0) for r in rows], float)
    phase = np.array([r.get("phase") for r in rows])
    return (phase == "hover") | ((phase == "mission") & manoeuvre_quiet(t))


def open_dataflash(path: str):
    """pymavlink's reader of an ArduPilot dataflash log (``.BIN``), or one InputError naming it."""
    from ..link.mavlink import mavutil

    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    try:
        return mavutil.mavlink_connection(path)
    except Exception as exc:  # DFReader raises whatever its parser meets in a broken file
        raise InputError(f"{path}: not a readable dataflash log ({exc})") from None


def dataflash_series(
    log, kind: str, fields: tuple[str, ...], instance: tuple[str, int] | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Every ``kind`` message's ``fields`` and times (s); ``instance`` = (field, value) keeps one
    of the interleaved instances (XKF1's EKF core ``C``, IMU's ``I``)."""
    t, vals = [], []
    log.rewind()
    while True:
        m = log.recv_match(type=kind)
        if m is None:
            break
        if instance is not None and getattr(m, instance[0]) != instance[1]:
            continue
        t.append(m.TimeUS / 1e6)
        vals.append([getattr(m, f) for f in fields])
    return np.array(t), np.array(vals, float)


def from_dataflash(path: str) -> FlightData:
    """ArduCopter's own log: the GUIDED attitude targets as received (GUIA: Roll, Pitch, Yaw in
    deg and Thrust, at the rate they came — ATT.Des* is the target after ArduCopter's input
    shaping, not what was sent), the body rates the controller uses (RATE: R, P, Y in deg/s at the
    loop rate — the telemetry's ATTITUDE rates; IMU interleaves every IMU's gyro at 10 Hz), the
    attitude (ANG at the loop rate where ``LOG_BITMASK`` has fast attitude, else ATT at 10 Hz; deg)
    and the first EKF core's velocity (XKF1 C = 0, NED, its slow bias against its position removed:
    :func:`_slow_bias_removed`), on GUIA's times."""
    log = open_dataflash(path)
    t_sp, sp = dataflash_series(log, "GUIA", ("Roll", "Pitch", "Yaw", "Thrust"))
    t_att, att = dataflash_series(log, "ANG", ("Roll", "Pitch", "Yaw"))
    if t_att.size < 50:
        t_att, att = dataflash_series(log, "ATT", ("Roll", "Pitch", "Yaw"))
    t_rate, gyr = dataflash_series(log, "RATE", ("R", "P", "Y"))
    t_kf, vel = dataflash_series(log, "XKF1", ("VN", "VE", "VD", "PN", "PE", "PD"), instance=("C", 0))
    for name, tt in (
        ("GUIA (GUIDED attitude targets)", t_sp),
        ("ATT / ANG", t_att),
        ("RATE", t_rate),
        ("XKF1", t_kf),
    ):
        if tt.size < 50:
            raise InputError(
                f"{path}: {tt.size} {name} messages: a log of a GUIDED flight with attitude targets is needed"
            )
    t = t_sp

    def at(ts, v):
        return np.column_stack([np.interp(t, ts, v[:, k]) for k in range(v.shape[1])])

    d2r = math.pi / 180.0
    a = at(t_att, np.column_stack([att[:, 0], att[:, 1], np.unwrap(att[:, 2] * d2r) / d2r])) * d2r
    eul = np.column_stack(frames.frd_euler_to_flu(a[:, 0], a[:, 1], a[:, 2]))
    s = sp[:, :3] * d2r
    eul_sp = np.column_stack(frames.frd_euler_to_flu(s[:, 0], s[:, 1], s[:, 2]))
    g = at(t_rate, gyr) * d2r
    rates = np.column_stack(frames.frd_euler_to_flu(g[:, 0], g[:, 1], g[:, 2]))
    v = at(t_kf, vel)
    sel = _airborne(-v[:, 5])
    if sel.sum() < 100:
        raise InputError(f"{path}: only {int(sel.sum())} airborne GUIDED samples in the dataflash log")
    position = frames.ned_to_nwu(v[:, 3:6])
    velocity = _slow_bias_removed(t, position, frames.ned_to_nwu(v[:, :3]))
    truth = _dataflash_truth(log, t)
    return FlightData(
        t[sel],
        eul[sel],
        rates[sel],
        eul_sp[sel],
        sp[sel, 3],
        velocity[sel],
        "dataflash",
        position_m=position[sel],
        truth_position_m=truth[sel] if truth is not None else None,
    )


def _dataflash_truth(log, t: np.ndarray) -> np.ndarray | None:
    """A SITL's simulated position (SIM: Lat, Lng, Alt) about the EKF origin (ORGN type 0) at
    times ``t``, NWU; None for a real vehicle's log."""
    from ..mission.geodesy import geodetic_to_nwu

    ts, geo = dataflash_series(log, "SIM", ("Lat", "Lng", "Alt"))
    _, orgn = dataflash_series(log, "ORGN", ("Lat", "Lng", "Alt"), instance=("Type", 0))
    if ts.size < 2 or not orgn.size:
        return None
    p = geodetic_to_nwu(geo[:, 0], geo[:, 1], geo[:, 2], orgn[0])
    return np.column_stack([np.interp(t, ts, p[:, k]) for k in range(3)])


def from_ulog(path: str) -> FlightData:
    """PX4's vehicle_attitude (q), vehicle_attitude_setpoint (q_d), vehicle_angular_velocity,
    vehicle_thrust_setpoint and vehicle_local_position (NED velocity, its slow bias against its
    position removed: :func:`_slow_bias_removed`), resampled onto the attitude's times."""
    try:
        from pyulog import ULog
    except ImportError:  # pragma: no cover - pyulog is a dependency
        raise InputError("identify: reading a PX4 ULog needs pyulog (pip install pyulog)") from None
    need = (
        "vehicle_attitude",
        "vehicle_attitude_setpoint",
        "vehicle_angular_velocity",
        "vehicle_thrust_setpoint",
        "vehicle_local_position",
    )
    said = (
        io.StringIO()
    )  # pyulog prints what it finds wrong on stdout: kept off ours (--json), and told in the error
    try:
        with contextlib.redirect_stdout(said):
            ulog = ULog(path, list(need) + ["vehicle_local_position_groundtruth"])
    except Exception as exc:  # pyulog raises whatever its parser meets in a broken file
        raise InputError(f"{path}: not a readable ULog ({exc})") from None
    topics = {d.name: d.data for d in ulog.data_list}
    missing = [n for n in need if n not in topics]
    if missing:
        why = " ".join(said.getvalue().split())
        raise InputError(
            f"{path}: the ULog lacks {', '.join(missing)}"
            + (f" (pyulog: {why} — a log cut short?)" if why else "")
        )
    att, sp, av, th, lp = (topics[n] for n in need)
    t = att["timestamp"] / 1e6

    def at(d, key):
        return np.interp(t, d["timestamp"] / 1e6, d[key])

    def euler(q0, q1, q2, q3):
        e = [frames.quaternion_to_euler((a, b, c, dd)) for a, b, c, dd in zip(q0, q1, q2, q3)]
        return np.array([frames.frd_euler_to_flu(*x) for x in e])

    eul = euler(att["q[0]"], att["q[1]"], att["q[2]"], att["q[3]"])
    eul_sp = euler(*(at(sp, f"q_d[{k}]") for k in range(4)))
    rates = np.column_stack(frames.frd_euler_to_flu(at(av, "xyz[0]"), at(av, "xyz[1]"), at(av, "xyz[2]")))
    thrust = -at(th, "xyz[2]")  # body z up: the collective thrust, normalised
    vel = _slow_bias_removed(
        t,
        frames.ned_to_nwu(np.column_stack([at(lp, "x"), at(lp, "y"), at(lp, "z")])),
        frames.ned_to_nwu(np.column_stack([at(lp, "vx"), at(lp, "vy"), at(lp, "vz")])),
    )
    sel = _airborne(-at(lp, "z"))
    if sel.sum() < 100:
        raise InputError(f"{path}: only {int(sel.sum())} airborne samples in the ULog")
    position = frames.ned_to_nwu(np.column_stack([at(lp, "x"), at(lp, "y"), at(lp, "z")]))
    gt = topics.get("vehicle_local_position_groundtruth")
    tp = tv = None
    if gt is not None and len(gt["timestamp"]) > 1:
        tp = frames.ned_to_nwu(np.column_stack([at(gt, "x"), at(gt, "y"), at(gt, "z")]))[sel]
        tv = frames.ned_to_nwu(np.column_stack([at(gt, "vx"), at(gt, "vy"), at(gt, "vz")]))[sel]
    return FlightData(
        t[sel],
        eul[sel],
        rates[sel],
        eul_sp[sel],
        thrust[sel],
        vel[sel],
        "ulog",
        position_m=position[sel],
        truth_position_m=tp,
        truth_velocity_m_s=tv,
    )


def from_tlog(path: str) -> FlightData:
    """The :class:`gcs_regulator.identify.fit.FlightData` of a tlog, in the vehicle's time
    (ATTITUDE's time_boot_ms, whatever the simulator's time factor): the attitude and body rates
    (FRD → FLU), the setpoint sent (SET_ATTITUDE_TARGET, else the vehicle's ATTITUDE_TARGET) and
    its thrust, carried from the recording's clock to the vehicle's along ATTITUDE's (time
    stamp, time_boot_ms) pairs, and LOCAL_POSITION_NED's velocity and position (NED → NWU);
    only the samples above :data:`AIRBORNE_M` of the start height."""
    log = read_tlog(path)
    sp = log.setpoint_sent or log.setpoint_target
    for name, rows in (
        ("ATTITUDE", log.attitude),
        ("LOCAL_POSITION_NED", log.position),
        ("SET_ATTITUDE_TARGET or ATTITUDE_TARGET", sp),
    ):
        if len(rows) < 50:
            raise InputError(
                f"{log.path}: {len(rows)} {name} messages: a tlog of a flight flown with attitude setpoints is needed"
            )
    att, pos, sp = np.array(log.attitude), np.array(log.position), np.array(sp)
    t = att[:, 1]  # the vehicle's own clock
    t_sp = np.interp(sp[:, 0], att[:, 0], t)  # each setpoint when it was recorded, on that clock

    def at(times, values):
        return np.column_stack([np.interp(t, times, values[:, k]) for k in range(values.shape[1])])

    eul = np.column_stack(frames.frd_euler_to_flu(att[:, 2], att[:, 3], np.unwrap(att[:, 4])))
    rates = np.column_stack(frames.frd_euler_to_flu(att[:, 5], att[:, 6], att[:, 7]))
    e_sp = np.array([frames.quaternion_to_euler(q) for q in sp[:, 1:5]])
    e_sp[:, 2] = np.unwrap(e_sp[:, 2])
    e_sp = at(t_sp, e_sp)
    eul_sp = np.column_stack(frames.frd_euler_to_flu(e_sp[:, 0], e_sp[:, 1], e_sp[:, 2]))
    thrust = np.interp(t, t_sp, sp[:, 5])
    position = frames.ned_to_nwu(at(pos[:, 1], pos[:, 2:5]))
    velocity = frames.ned_to_nwu(at(pos[:, 1], pos[:, 5:8]))
    sel = _airborne(position[:, 2])
    if sel.sum() < 100:
        raise InputError(f"{log.path}: only {int(sel.sum())} airborne samples in the tlog")
    return FlightData(
        t[sel],
        eul[sel],
        rates[sel],
        eul_sp[sel],
        thrust[sel],
        velocity[sel],
        "tlog",
        position_m=position[sel],
    )
