"""A campaign: many real flights, each judged as ``replay`` judges one, and the check scored
against them (``gcs-regulator campaign``).  Pure: random missions drawn from a seed, the rows and
the summary; :mod:`gcs_regulator.cli.campaign` starts the SITLs and flies.

Every random mission is a function of (seed, index) only — its generator is
``numpy.random.default_rng([seed, index])`` — so any engine and any number of workers fly the
same missions; what differs between runs is the SITLs' own nondeterminism (their timing on a
loaded machine, their sensor noise).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..verdict.robustness import wilson95

#: the default box random missions are drawn in (m, model frame, about home: ±x, ±y, up to z)
DEFAULT_BOX_M = (6.0, 6.0, 4.0)
#: the lowest waypoint (m above home): the check's default clearance is 1 m
MIN_HEIGHT_M = 1.5
#: speeds a random mission's segments are timed at (m/s), and the shortest segment (s)
SPEED_RANGE_M_S = (0.5, 1.5)
MIN_SEGMENT_S = 4.0
#: the permissible errors drawn (m)
EPS_RANGE_M = (0.02, 0.10)


@dataclass(frozen=True)
class RandomMission:
    name: str
    waypoints_m: np.ndarray  # (N+1, 3)
    times_s: np.ndarray  # (N+1,)
    permissible_error_m: float

    def as_dict(self) -> dict:
        """The mission file's tables (NWU metres from home, C2 open): what
        :func:`gcs_regulator.mission.toml_file.mission_from_dict` reads."""
        return {
            "mission": {
                "name": self.name,
                "frame": "nwu",
                "closed": False,
                "continuity": "c2",
                "permissible_error_m": self.permissible_error_m,
            },
            "waypoints": [
                {"position_m": [float(v) for v in p], "time_s": float(t)}
                for p, t in zip(self.waypoints_m, self.times_s)
            ],
        }


def draw_mission(seed: int, index: int, box_m=DEFAULT_BOX_M) -> RandomMission:
    """Random mission ``index`` of ``seed``: 3 to 4 waypoints in the box (the first above home),
    each segment timed from a speed in :data:`SPEED_RANGE_M_S`, ε_s in :data:`EPS_RANGE_M`."""
    rng = np.random.default_rng([int(seed), int(index)])
    bx, by, bz = (float(v) for v in box_m)
    n = int(rng.integers(3, 5))
    top = max(bz, MIN_HEIGHT_M + 0.5)
    first = np.array([0.0, 0.0, rng.uniform(MIN_HEIGHT_M, top)])
    rest = np.column_stack(
        [rng.uniform(-bx, bx, n - 1), rng.uniform(-by, by, n - 1), rng.uniform(MIN_HEIGHT_M, top, n - 1)]
    )
    wp = np.vstack([first, rest])
    dist = np.linalg.norm(np.diff(wp, axis=0), axis=1)
    speeds = rng.uniform(*SPEED_RANGE_M_S, n - 1)
    seg = np.maximum(np.round(dist / speeds * 2.0) / 2.0, MIN_SEGMENT_S)
    times = np.concatenate([[0.0], np.cumsum(seg)])
    eps = float(np.round(rng.uniform(*EPS_RANGE_M), 3))
    return RandomMission(f"random-{seed}-{index}", wp, times, eps)


#: the columns of a campaign's results, in order
COLUMNS = (
    "mission",
    "stack",
    "setpoints",
    "verdict",
    "completed",
    "agrees",
    "waypoint_errors_m",
    "rms_error_after_dwell_m",
    "max_waypoint_error_m",
    "permissible_error_m",
    "prediction_error_s",
    "reason",
    "log",
    "seconds",
)


def flight_row(
    mission: str,
    stack: str,
    setpoints: str,
    eps_m: float,
    fly: dict | None,
    replay: dict | None,
    reason: str,
    log: str,
    seconds: float,
) -> dict:
    """One flight's row from ``fly --json``'s summary and ``replay``'s analysis (either None
    when the flight did not happen or its log could not be read: ``reason`` says why)."""
    wp = list(fly.get("waypoint_errors_m") or []) if fly else []
    completed = bool(fly and fly.get("completed"))
    verdict = None if not fly else ("FEASIBLE" if fly.get("check_feasible") else "INFEASIBLE")
    agrees = None
    pe = None
    if replay is not None and setpoints == "attitude" and completed:
        pe = [s.get("prediction_error_s") for s in replay.get("segments", [])]
        if verdict == "FEASIBLE":  # it holds when the flight arrived in time and within eps_s
            agrees = bool(replay.get("agrees"))
        else:  # an INFEASIBLE verdict holds when the flight (forced) did miss
            missed = any("never settled" in f or "exceeds eps_s" in f for f in replay.get("flags", []))
            agrees = missed or any(e >= eps_m for e in wp)
    return {
        "mission": mission,
        "stack": stack,
        "setpoints": setpoints,
        "verdict": verdict,
        "completed": completed,
        "agrees": agrees,
        "waypoint_errors_m": wp,
        "rms_error_after_dwell_m": fly.get("rms_error_after_dwell_m") if fly else None,
        "max_waypoint_error_m": max(wp) if wp else None,
        "permissible_error_m": eps_m,
        "prediction_error_s": pe,
        "reason": reason or (fly.get("reason") if fly and not completed else ""),
        "log": log,
        "seconds": seconds,
    }


def summarise(rows: list[dict], elapsed_s: float, engine: str, workers: int) -> dict:
    """The campaign's summary: how often the verdict held (Wilson 95 %), the regulator-to-autopilot
    RMS ratios of the missions flown both ways, flights per minute."""
    judged = [r for r in rows if r["agrees"] is not None]
    k = sum(1 for r in judged if r["agrees"])
    by_mission: dict = {}
    for r in rows:
        if r["completed"] and r["rms_error_after_dwell_m"] is not None:
            by_mission.setdefault((r["mission"], r["stack"]), {})[r["setpoints"]] = r[
                "rms_error_after_dwell_m"
            ]
    ratios = [
        v["attitude"] / v["position"]
        for v in by_mission.values()
        if {"attitude", "position"} <= set(v) and v["position"] > 0
    ]
    return {
        "flights": rows,
        "agreement_rate": (k / len(judged)) if judged else None,
        "agreed": k,
        "judged": len(judged),
        "wilson95": list(wilson95(k, len(judged))) if judged else None,
        "rms_ratios": ratios,
        "rms_ratio_median": float(np.median(ratios)) if ratios else None,
        "flights_per_min": len(rows) / (elapsed_s / 60.0) if elapsed_s > 0 else None,
        "elapsed_s": elapsed_s,
        "engine": engine,
        "workers": workers,
    }
