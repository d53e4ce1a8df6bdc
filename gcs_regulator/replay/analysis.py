"""Flight logs back into answers: one streaming pass over an MCAP file (:func:`load`), the
summary compared with the pre-flight check (:func:`analyse`), and a re-analysis of the flight
with another design (:func:`reanalyse`).  Only the channels a question needs are decoded,
the rest are counted.
"""

from __future__ import annotations

import json
import math
import tomllib
from dataclasses import asdict, dataclass, field

import numpy as np

from ..verdict.check import run_check
from ..verdict.check_report import finite_or_none
from ..theory.design import design
from ..errors import LogError
from ..log.reader import ReadStatus, loads, read_messages
from ..verdict.metrics import COLUMNS, TickArrays, flight_metrics, last_above
from ..mission.toml_file import mission_from_dict
from ..theory.plants import make_plant
from ..verdict.simulate import simulate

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
    velocity_bias: list = field(default_factory=list)  # velocity_bias_m_s of the mission and hover ticks
    attitude_age: list = field(default_factory=list)  # attitude_age_ms of the mission and hover ticks
    d_hat: list = field(default_factory=list)  # (vehicle time s, d_hat_m_s2) of the mission and hover ticks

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
        for name in ("mission_model_frame.toml", "mission.toml"):
            if name in self.status.attachments:
                data = tomllib.loads(self.status.attachments[name].decode())
                return mission_from_dict(data, source=f"{self.status.path}:{name}")
        raise LogError(f"{self.status.path}: no mission attachment (not a gcs_regulator flight log)")

    def check_report(self) -> dict | None:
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
                if msg.get("phase") in ("mission", "hover"):
                    if msg.get("velocity_bias_m_s") is not None:
                        log.velocity_bias.append(msg["velocity_bias_m_s"])
                    if msg.get("attitude_age_ms") is not None:
                        log.attitude_age.append(msg["attitude_age_ms"])
                    if msg.get("d_hat_m_s2") is not None and msg.get("time_boot_ms") is not None:
                        log.d_hat.append((msg["time_boot_ms"] / 1000.0, msg["d_hat_m_s2"]))
                if keep_ticks:
                    log.ticks.append(msg)
            elif topic == "/events":
                log.events.append(msg)
            elif topic == "/flight/summary":
                log.summary = msg
    return log


def _iter(path, st, decode_topics):
    """Messages with only ``decode_topics`` decoded (others yield ``None``)."""
    for topic, t_ns, data in read_messages(path, st, decode=False):
        yield topic, t_ns, (loads(data) if topic in decode_topics else None)


# ---------------------------------------------------------------------------- summary
def _segment_row(j, tj, predicted, period_s, flown: dict | None) -> dict:
    """Segment ``j``'s row: its predictions (``predicted``: the dwell, bound, robust, robust
    bound and verdict times of every segment) and what the flight measured in it — ``flown``
    (arrival, errors), or None when the flight never reached it."""
    dwell, bound, robust, robust_bound, verdict = (v[j] for v in predicted)
    row = {
        "index": j + 1,
        "reached": flown is not None,
        "duration_s": float(tj[j + 1] - tj[j]),
        "period_s": period_s,
        "arrival_s": None,
        "predicted_exact_s": dwell,
        "predicted_bound_s": bound,
        "predicted_robust_s": finite_or_none(robust),
        "predicted_robust_bound_s": finite_or_none(robust_bound),
        "predicted_s": finite_or_none(verdict),  # the verdict's time
        "prediction_error_s": None,
        "max_error_m": None,
        "rms_error_m": None,
        "waypoint_error_m": None,
    }
    if flown is not None:
        row.update(flown)
        row["prediction_error_s"] = flown["arrival_s"] - verdict if math.isfinite(verdict) else None
    return row


def analyse(log: FlightLog) -> dict:
    """The replay summary as a dict (rendered by :func:`gcs_regulator.report.format_replay`)."""
    # long: the replay summary's sections in order: channels, metrics, per-segment verdict, flags
    out: dict = {
        "log": log.status.path,
        "complete": log.status.complete,
        "duration_s": log.duration_s,
        # every channel's rate over the flight's whole span (a burst of 7 PARAM_VALUEs is 0.1 Hz
        # of a 64 s flight, not the 2 kHz of its own few milliseconds)
        "channels": {
            t: {"messages": n, "rate_hz": n / log.duration_s if log.duration_s > 0 else 0.0}
            for t, n in sorted(log.counts.items())
        },
        "metadata": log.status.metadata,
        "ours": log.ours,
    }
    if not log.ours or not log.has_ticks:
        return out
    if not any(n in log.status.attachments for n in ("mission_model_frame.toml", "mission.toml")):
        out["note"] = "no mission attachment (a log trimmed to its channels?): no per-segment summary"
        return out
    mission = log.mission()
    check = log.check_report()
    dwell = [s["dwell_time_exact_s"] for s in check["segments"]] if check else [0.0] * mission.n_segments
    bound = [s["dwell_time_bound_s"] for s in check["segments"]] if check else [math.nan] * mission.n_segments
    # a check with a disturbance box predicts for every constant disturbance in it: the flight
    # is compared with those (robust) times; a null robust time (never settles) is infinite
    robust = (
        [_or_inf(s.get("dwell_time_robust_s", s["dwell_time_exact_s"])) for s in check["segments"]]
        if check
        else dwell
    )
    robust_bound = (
        [_or_inf(s.get("dwell_time_robust_bound_s", s["dwell_time_bound_s"])) for s in check["segments"]]
        if check
        else bound
    )
    # the verdict's own time: the probable answer's on that basis, else the loop as flown's
    # robust dwell time where the check computed it
    verdict = (
        [
            _or_inf(s["dwell_time_probable_s"])
            if str(s.get("verdict_basis", "")).startswith("probable")
            else _or_inf(s["dwell_time_robust_sampled_s"])
            if "dwell_time_robust_sampled_s" in s
            else r
            for s, r in zip(check["segments"], robust)
        ]
        if check
        else robust
    )
    probable = bool(check) and str(check.get("verdict_basis", "")).startswith("probable")
    design = log.status.metadata.get("design", {})
    a = log.tick_arrays()
    rate = float(log.summary.get("loop_rate_hz") or 50.0) if log.summary else 50.0
    nominal = _nominal_rate(a)
    tj = mission.times_s  # the jump times of the hybrid exosystem
    m = flight_metrics(a, tj, dwell[0], mission.permissible_error_m, nominal or rate, verdict)
    out["metrics"] = asdict(m)
    period_s = 1.0 / (nominal or rate)
    eps = mission.permissible_error_m
    segs, flags = [], []
    predicted = (dwell, bound, robust, robust_bound, verdict)
    t, pe = a.t_mission_s[a.mission], a.position_error_m[a.mission]
    for j in range(mission.n_segments):
        sel = (t >= tj[j]) & (t < tj[j + 1])
        if not np.any(sel):  # the flight ended before this segment: never reached, never agrees
            segs.append(_segment_row(j, tj, predicted, period_s, None))
            flags.append(f"segment {j + 1} (waypoint {j + 2}): never reached, the flight ended before it")
            continue
        ee = pe[sel]
        last = last_above(t, pe, eps, tj[j], tj[j + 1])
        arrival = 0.0 if last is None else last - tj[j]
        flown = {
            "arrival_s": arrival,
            "max_error_m": float(np.max(ee)),
            "rms_error_m": float(np.sqrt(np.mean(ee**2))),
            "waypoint_error_m": m.waypoint_errors_m[j] if j < len(m.waypoint_errors_m) else None,
        }
        seg = _segment_row(j, tj, predicted, period_s, flown)
        segs.append(seg)
        # the probable answer promises each segment settled in its own time (its dwell time is a
        # per-sample quantile, not a promise): on that basis only the line below judges arrival
        if not probable and arrival > verdict[j] + period_s + 1e-9:
            flags.append(
                f"segment {j + 1}: arrival at eps_s after {arrival:.2f} s, later than the verdict's {verdict[j]:.2f} s "
                f"(+ one period, {period_s * 1e3:.0f} ms)"
            )
        if arrival > tj[j + 1] - tj[j]:
            flags.append(
                f"segment {j + 1}: never settled within eps_s = {eps:g} m in its {tj[j + 1] - tj[j]:g} s"
            )
        if seg["waypoint_error_m"] is not None and seg["waypoint_error_m"] > eps:
            flags.append(
                f"waypoint {j + 2}: position error {seg['waypoint_error_m']:.4f} m exceeds eps_s = {eps:g} m"
            )
    out["disturbance_outside_box_s"] = _outside_box_s(log.d_hat, check)
    if out["disturbance_outside_box_s"]:
        flags.append(
            f"the disturbance estimate was outside the certified box for {out['disturbance_outside_box_s']:.1f} s: "
            "the verdict was not for this disturbance"
        )
    out["agrees"] = not flags
    out["min_permissible_error_m"] = check.get("min_permissible_error_m") if check else None
    for key in ("worst_case_min_permissible_error_m", "p_meet", "verdict_basis", "worst_case_verdict"):
        out[key] = check.get(key) if check else None
    out["velocity_bias"] = _velocity_bias(log.velocity_bias, design.get("velocity_bias_bandwidth_rad_s"))
    age = np.asarray(log.attitude_age, float)
    out["attitude_age_ms"] = (
        {"median": float(np.median(age)), "max": float(np.max(np.abs(age)))} if age.size else None
    )
    out.update(
        mission=mission.name,
        design={k: design.get(k) for k in ("plant", "gain", "alpha")},
        segments=segs,
        flags=flags,
        events=[e for e in log.events],
        fly_summary=log.summary,
        vehicle={  # the log's metadata holds repr()s: numbers again
            k: _number_or_text(v)
            for k, v in log.status.metadata.get("vehicle", {}).items()
            if k in ("mass_kg", "tilt_limit_rad", "rotor_limit_rad_s")
        },
    )
    return out


def _velocity_bias(samples: list, bandwidth) -> dict | None:
    """What the velocity-bias estimate removed in the air (docs/theory.md §7): its mean and std
    per axis (NWU, m/s) — how far the autopilot's velocity is from its position's rate, and how
    much that wanders (below the estimate's bandwidth, in the log's design metadata)."""
    b = np.asarray(samples, float)
    if b.ndim != 2 or b.shape[0] < 2 or not np.any(b):
        return None
    return {
        "mean_m_s": b.mean(axis=0).tolist(),
        "std_m_s": b.std(axis=0).tolist(),
        "bandwidth_rad_s": float(bandwidth) if bandwidth is not None else None,
    }


def _outside_box_s(d_hat: list, check: dict | None) -> float:
    """Vehicle seconds the disturbance estimate spent outside the certified box (the constant
    box plus the gusts: |d̂_i| > a_i + g_i on some axis); 0 without a check or a box."""
    if not check or len(d_hat) < 2:
        return 0.0
    box = np.asarray(check.get("disturbance_m_s2") or [0.0, 0.0, 0.0], float)
    box = box + np.asarray(check.get("gust_m_s2") or [0.0, 0.0, 0.0], float)
    if not np.any(box > 0):
        return 0.0
    t = np.array([s for s, _ in d_hat])
    d = np.array([v for _, v in d_hat], float)
    dt = np.diff(t, append=t[-1])
    return float(np.sum(np.where(np.any(np.abs(d) > box, axis=1), np.clip(dt, 0.0, 1.0), 0.0)))


def _or_inf(v) -> float:
    return math.inf if v is None else float(v)


def _nominal_rate(a) -> float | None:
    if a.period_ms.size < 3:
        return None
    return 1000.0 / float(np.median(a.period_ms[1:]))


# ---------------------------------------------------------------------------- re-analysis
def _number_or_text(v: str):
    try:
        x = float(v)
    except (TypeError, ValueError):
        return v
    return x if math.isfinite(x) else None


def reanalyse(log: FlightLog, plant: str | None, gain: str | None, poles) -> dict:
    """Check and simulate the log's mission from its own start state with another design."""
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
    simulated = np.interp(t, sim.t_s, sim.position_error_norm)
    tj, eps = mission.times_s, mission.permissible_error_m
    wps = sim.waypoint_errors()
    rows = []
    for j in range(mission.n_segments):
        last = last_above(t, flown, eps, tj[j], tj[j + 1])
        rows.append(
            {
                "index": j + 1,
                "sim_arrival_s": sim.arrival_time(eps, j),
                "flown_arrival_s": 0.0 if last is None else last - tj[j],
                "sim_waypoint_error_m": float(wps[j]),
            }
        )
    return {
        "design": {"plant": d.plant.name, "gain": d.gain, "alpha": d.alpha},
        "check": chk,
        "sim": sim,
        "t": t,
        "flown": flown,
        "simulated": simulated,
        "mission": mission,
        "segments": rows,
        "rms_difference_m": float(np.sqrt(np.mean((flown - simulated) ** 2))),
    }
