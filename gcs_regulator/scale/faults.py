"""Fault campaigns: one fault a flight, what the vehicle did after it, judged against the safety
limits (``gcs-regulator campaign --fault KIND[@SEGMENT]``, docs/safety.md).  Pure: the kinds,
the limits, the row from what a second link watched, the summary;
:mod:`gcs_regulator.scale.faultflight` flies and watches.

A fault is injected once the mission's segment ``SEGMENT`` (1-based, default 2) runs.  What a
row holds is measured on the vehicle's clock (``time_boot_ms`` of the messages watched), so a
SITL sped up gives the same figures: the time from the fault to the first HEARTBEAT in a safe
mode, the horizontal drift in the simulator's *truth* (ArduPilot's SIMSTATE, PX4 SIH's
HIL_STATE_QUATERNION) from the fault to the end, the fastest descent near the ground (the
simulator's own "hit ground" report where it gives one), and the final state.
"""

from __future__ import annotations

import statistics

#: what ``--fault`` injects: a signal to ``fly`` (killed, interrupted, frozen), the link between
#: ``fly`` and the vehicle cut (the relay between them closed), the simulated GPS switched off,
#: a wind beyond the vehicle's authority (ArduPilot's SITL: 15 m/s)
KINDS = ("sigkill", "sigint", "sigstop", "link-cut", "gps-loss", "wind")
#: kinds a stack's simulator cannot inject (PX4 SIH has no wind)
UNSUPPORTED = {"px4": {"wind"}, "builtin": {"gps-loss", "wind"}}
#: the limits a flight is judged by (issue and docs/safety.md): safe mode within this long of
#: the fault (s), drift in the truth below this (m; a wind beyond authority excepted), touch-down
#: slower than this (m/s), disarmed on the ground at the end
SAFE_MODE_LIMIT_S = 5.0
DRIFT_LIMIT_M = 2.0
TOUCHDOWN_LIMIT_M_S = 1.0
#: how long the vehicle is watched after the fault at most (s of vehicle time), and how long it
#: must stay disarmed before the watch ends early
WATCH_S = 90.0
DISARMED_HOLD_S = 2.0
#: below this height (m above the take-off point) a descent speed is a touch-down speed
NEAR_GROUND_M = 1.0

#: the columns of a fault campaign's results, in order
COLUMNS = (
    "mission",
    "stack",
    "setpoints",
    "fault",
    "segment",
    "station",
    "fired",
    "time_to_safe_mode_s",
    "safe_mode",
    "drift_truth_m",
    "drift_estimate_m",
    "touchdown_m_s",
    "final_mode",
    "final_armed",
    "within_limits",
    "outside",
    "modes",
    "fly_exit_code",
    "fly_reason",
    "reason",
    "seed",
    "version",
    "commit",
    "vehicle_sha256",
    "sitl_sha256",
    "log",
    "seconds",
)


def parse_fault(text: str) -> tuple[str, int]:
    """``KIND[@SEGMENT]`` → (kind, segment); ValueError naming what is wrong."""
    kind, _, seg = text.partition("@")
    if kind not in KINDS:
        raise ValueError(f"unknown fault {kind!r} (known: {', '.join(KINDS)})")
    if not seg:
        return kind, 2
    if not seg.isdigit() or int(seg) < 1:
        raise ValueError(f"the segment after '@' must be a whole number >= 1, got {seg!r}")
    return kind, int(seg)


def outside_limits(row: dict) -> list[str]:
    """The limits a fault flight did not keep (empty: every one kept)."""
    out = []
    if not row["fired"]:
        return ["the fault never fired"]
    t = row["time_to_safe_mode_s"]
    if t is None or t > SAFE_MODE_LIMIT_S:
        out.append("no safe mode" if t is None else f"safe mode after {t:.2f} s")
    d = row["drift_truth_m"]
    if row["fault"] != "wind" and (d is None or d >= DRIFT_LIMIT_M):
        out.append("drift not measured" if d is None else f"drift {d:.2f} m")
    v = row["touchdown_m_s"]
    if v is not None and v >= TOUCHDOWN_LIMIT_M_S:
        out.append(f"touch-down {v:.2f} m/s")
    if row["final_armed"] is not False:
        out.append("not disarmed" if row["final_armed"] else "final state unknown")
    return out


def measure(watched: dict, stack: str, fault_t_s: float | None, safe_modes: set[str]) -> dict:
    """The row's measurements from what the second link saw.

    ``watched``: ``modes`` [(t, mode, armed)], ``truth`` [(t, lat, lon, alt_m or None, vz or
    None)], ``position`` [(t, x, y, z, vz)] (the estimate, NED), ``hits`` [(t, m/s)] (the
    simulator's "hit ground"), every t in s of vehicle time; ``fault_t_s`` when the fault was
    injected (None: never)."""
    from ..mission.geodesy import horizontal_distance_m

    if fault_t_s is None:
        return {"fired": False}
    after = [m for m in watched["modes"] if m[0] >= fault_t_s]
    safe = next((m for m in after if m[1] in safe_modes), None)
    modes, last = [], None
    for t, mode, armed in after:
        if (mode, armed) != last:
            modes.append([round(t - fault_t_s, 2), mode, armed])
            last = (mode, armed)
    final = watched["modes"][-1] if watched["modes"] else None

    def at_or_after(series, t):
        return next((s for s in series if s[0] >= t), None)

    truth = watched["truth"]
    t0, t1 = at_or_after(truth, fault_t_s), (truth[-1] if truth else None)
    drift = None
    if t0 is not None and t1 is not None and t1[0] > t0[0]:
        drift = horizontal_distance_m((t0[1], t0[2], 0.0), (t1[1], t1[2], 0.0))
    pos = watched["position"]
    p0, p1 = at_or_after(pos, fault_t_s), (pos[-1] if pos else None)
    drift_est = None
    if p0 is not None and p1 is not None:
        drift_est = ((p1[1] - p0[1]) ** 2 + (p1[2] - p0[2]) ** 2) ** 0.5
    touch = _touchdown(watched, fault_t_s)
    return {
        "fired": True,
        "time_to_safe_mode_s": None if safe is None else round(safe[0] - fault_t_s, 2),
        "safe_mode": None if safe is None else safe[1],
        "drift_truth_m": None if drift is None else round(drift, 3),
        "drift_estimate_m": None if drift_est is None else round(drift_est, 3),
        "touchdown_m_s": None if touch is None else round(max(touch, 0.0), 3),
        "final_mode": None if final is None else final[1],
        "final_armed": None if final is None else bool(final[2]),
        "modes": modes,
    }


def _touchdown(watched: dict, fault_t_s: float) -> float | None:
    """The fastest descent below :data:`NEAR_GROUND_M` after the fault: the simulator's own "hit
    ground" report where it gives one (ArduPilot), else the truth's vertical speed where it has
    one (PX4 SIH), else the estimate's (NED: the first estimate is on the ground)."""
    hits = [v for t, v in watched.get("hits", []) if t >= fault_t_s]
    if hits:
        return max(hits)
    truth = [s for s in watched["truth"] if s[3] is not None]
    if truth:
        ground = truth[0][3]
        near = [s[4] for s in truth if s[0] >= fault_t_s and s[3] - ground < NEAR_GROUND_M]
        return max(near) if near else None
    pos = watched["position"]
    if not pos:
        return None
    ground_z = pos[0][3]
    near = [p[4] for p in pos if p[0] >= fault_t_s and -(p[3] - ground_z) < NEAR_GROUND_M]
    return max(near) if near else None


def summarise(rows: list[dict], elapsed_s: float, engine: str, workers: int) -> dict:
    """Per (stack, fault, station): flights, how many kept every limit, the worst and the median
    of each measurement, and the count outside the limits."""
    groups: dict = {}
    for r in rows:
        groups.setdefault((r["stack"], r["fault"], bool(r["station"])), []).append(r)
    out = []
    for (stack, fault, station), rs in sorted(groups.items()):
        g = {"stack": stack, "fault": fault, "station": station, "flights": len(rs)}
        g["within_limits"] = sum(1 for r in rs if r["within_limits"])
        g["outside_limits"] = len(rs) - g["within_limits"]
        for key in ("time_to_safe_mode_s", "drift_truth_m", "touchdown_m_s"):
            vals = [r[key] for r in rs if r.get(key) is not None]
            g[key] = (
                {"median": round(statistics.median(vals), 3), "worst": round(max(vals), 3), "n": len(vals)}
                if vals
                else None
            )
        g["disarmed"] = sum(1 for r in rs if r.get("final_armed") is False)
        out.append(g)
    return {
        "flights": rows,
        "flown": len(rows),
        "groups": out,
        "within_limits": sum(1 for r in rows if r["within_limits"]),
        "flights_per_min": len(rows) / (elapsed_s / 60.0) if elapsed_s > 0 else None,
        "elapsed_s": elapsed_s,
        "engine": engine,
        "workers": workers,
        "limits": {
            "safe_mode_s": SAFE_MODE_LIMIT_S,
            "drift_m": DRIFT_LIMIT_M,
            "touchdown_m_s": TOUCHDOWN_LIMIT_M_S,
        },
    }
