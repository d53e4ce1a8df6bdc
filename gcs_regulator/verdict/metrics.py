"""Flight metrics from loop ticks (pure): the one definition ``fly`` prints and ``replay`` re-reads.

The ticks are kept as columns (:data:`COLUMNS`), not as records: a long flight then costs a
few float lists, and the garbage collector has almost nothing to traverse mid-flight.

A tick is the per-loop record of the flight log (``/regulator/tick``); only ticks of the
``mission`` phase count for tracking, ``mission`` and ``hover`` for loop timing.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


COLUMNS = (
    "t_mission_s",
    "time_boot_ms",
    "position_error_m",
    "latency_ms",
    "period_ms",
    "deadline_miss",
    "telemetry_gap",
    "phase",
)


def new_columns() -> dict:
    return {k: [] for k in COLUMNS}


def append_tick(cols: dict, rec: dict) -> None:
    for k in COLUMNS:
        cols[k].append(rec[k])


@dataclass(frozen=True)
class TickArrays:
    """The columns of the ticks the metrics need (vehicle time in ms, errors in m)."""

    t_mission_s: np.ndarray
    time_boot_ms: np.ndarray
    position_error_m: np.ndarray
    latency_ms: np.ndarray
    period_ms: np.ndarray
    deadline_miss: np.ndarray
    telemetry_gap: np.ndarray
    mission: np.ndarray  # bool: phase == "mission"

    @classmethod
    def from_columns(cls, c: dict) -> "TickArrays":
        """From column lists keyed like the tick records (``phase`` included)."""
        keep = np.array([p in ("mission", "hover") for p in c["phase"]], bool)
        arr = lambda k, dt=float: np.array(c[k], dtype=dt)[keep]  # noqa: E731
        gap = np.array([bool(g) for g in c.get("telemetry_gap", [False] * len(c["phase"]))], bool)[keep]
        return cls(
            arr("t_mission_s"),
            arr("time_boot_ms", np.int64),
            arr("position_error_m"),
            arr("latency_ms"),
            arr("period_ms"),
            arr("deadline_miss", bool),
            gap,
            np.array([p == "mission" for p in c["phase"]], bool)[keep],
        )

    @classmethod
    def from_ticks(cls, ticks) -> "TickArrays":
        """From tick records (dicts as logged)."""
        return cls.from_columns({k: [t.get(k, False) for t in ticks] for k in COLUMNS})


def last_above(
    t: np.ndarray, err: np.ndarray, eps_s: float, t_from: float = -np.inf, t_to: float = np.inf
) -> float | None:
    """The last sample time in [t_from, t_to) at which ``err`` ≥ ε_s, or None if there is none."""
    sel = (t >= t_from) & (t < t_to)
    above = np.nonzero(err[sel] >= eps_s)[0]
    return float(t[sel][above[-1]]) if above.size else None


def waypoint_indices(t_mission_s: np.ndarray, t_jumps_s, rate_hz: float = 50.0) -> list[int]:
    """The tick nearest each waypoint (the jump times after the start) that the ticks reach,
    to within 1.5 periods."""
    t = np.asarray(t_mission_s, float)
    return [
        int(np.argmin(np.abs(t - tj)))
        for tj in np.asarray(t_jumps_s)[1:]
        if t.size and t[-1] >= tj - 1.5 / rate_hz
    ]


def error_after_each_dwell(t: np.ndarray, err: np.ndarray, t_jumps_s, dwell_s) -> list:
    """Per segment j, the largest error over [t_j + τ_j, t_{j+1}): what the dwell time τ_j
    promises to keep within ε_s (docs/theory.md, the dwell time); None where no sample falls
    there (the flight ended before, or τ_j is not finite or longer than the segment)."""
    tj = np.asarray(t_jumps_s, float)
    out = []
    for j in range(len(tj) - 1):
        tau = dwell_s[j] if j < len(dwell_s) else None
        if tau is None or not np.isfinite(tau):
            out.append(None)
            continue
        sel = (t >= tj[j] + tau) & (t < tj[j + 1])
        out.append(float(np.max(err[sel])) if np.any(sel) else None)
    return out


@dataclass(frozen=True)
class FlightMetrics:
    waypoint_errors_m: list
    #: from segment 1's (exact, continuous) dwell time to the end: the whole mission after it
    max_error_after_dwell_m: float
    rms_error_after_dwell_m: float
    loop_rate_hz: float
    deadline_misses: int  # the loop answered a sample later than one period
    telemetry_gaps: int  # samples lost or superseded on the link (vehicle-time interval > 1.5 periods)
    ticks: int
    latency_p50_ms: float
    latency_p99_ms: float
    jitter_ms: float
    arrival_s: float  # last time in segment 1 the position error was >= eps_s
    #: per segment, the largest error after the verdict's dwell time of that segment up to its
    #: waypoint (:func:`error_after_each_dwell`), and the largest of them (None: none measured)
    error_after_each_dwell_m: list = ()
    max_error_after_each_dwell_m: float | None = None


def flight_metrics(
    a: TickArrays, t_jumps_s, first_dwell_s: float, eps_s: float, rate_hz: float, verdict_dwell_s=()
) -> FlightMetrics:
    """Per-waypoint error (the tick nearest each waypoint time after the start), max/RMS
    position error after the first (predicted exact) dwell time, the largest error after each
    segment's verdict dwell time (``verdict_dwell_s``, one per segment), loop rate, misses, latency."""
    m = a.mission
    t, pe = a.t_mission_s[m], a.position_error_m[m]
    wp = [float(pe[i]) for i in waypoint_indices(t, t_jumps_s, rate_hz)]
    after = pe[t >= first_dwell_s]
    n = a.time_boot_ms.size
    span = (a.time_boot_ms[-1] - a.time_boot_ms[0]) / 1000.0 if n > 1 else 0.0
    arrival = float("nan")
    if t.size:
        last = last_above(t, pe, eps_s, t_to=float(np.asarray(t_jumps_s)[1]))
        arrival = 0.0 if last is None else last
    return FlightMetrics(
        waypoint_errors_m=wp,
        max_error_after_dwell_m=float(np.max(after)) if after.size else float("nan"),
        rms_error_after_dwell_m=float(np.sqrt(np.mean(after**2))) if after.size else float("nan"),
        loop_rate_hz=(n - 1) / span if span > 0 else float("nan"),
        deadline_misses=int(np.sum(a.deadline_miss)),
        telemetry_gaps=int(np.sum(a.telemetry_gap)),
        ticks=int(n),
        latency_p50_ms=float(np.percentile(a.latency_ms, 50)) if n else float("nan"),
        latency_p99_ms=float(np.percentile(a.latency_ms, 99)) if n else float("nan"),
        jitter_ms=float(np.std(a.period_ms[1:])) if n > 1 else float("nan"),
        arrival_s=arrival,
        error_after_each_dwell_m=(each := error_after_each_dwell(t, pe, t_jumps_s, list(verdict_dwell_s))),
        max_error_after_each_dwell_m=max((v for v in each if v is not None), default=None),
    )
