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
    "score",
    "waypoint_errors_m",
    "rms_error_after_dwell_m",
    "max_waypoint_error_m",
    "permissible_error_m",
    "min_permissible_error_m",
    "verdict_basis",
    "p_meet",
    "met_eps",
    "worst_case_verdict",
    "worst_case_min_permissible_error_m",
    "prediction_error_s",
    "air_level",
    "air_constant_m_s2",
    "unreached_segments",
    "reason",
    "wind",
    "seed",
    "check_rate_hz",
    "loop_delay_s",
    "version",
    "commit",
    "vehicle_sha256",
    "sitl_sha256",
    "log",
    "seconds",
)

#: a score: the verdict held, or how it did not, or why the flight is not judged
SCORES = (
    "agrees",
    "missed eps_s",  # FEASIBLE, a waypoint outside ε_s
    "late",  # FEASIBLE, a segment arriving after the verdict's time
    "not completed",  # FEASIBLE, the flight aborted, crashed or lost its link
    "pessimistic",  # INFEASIBLE, the flight met every ε_s
    "not judged: no verdict",  # fly ended before its check
    "not judged: stopped early",  # INFEASIBLE, ended before a miss could show
    "not judged: position setpoints",  # the autopilot's own control: no verdict on it
)


def met_eps(segments: list[dict], eps_m: float) -> bool | None:
    """What the probable answer gives the probability of, as flown: every waypoint within ε_s
    and every segment settled within its own duration; None when a segment was never reached."""
    if not segments or not all(s.get("reached", True) for s in segments):
        return None
    missed = any(s.get("waypoint_error_m") is not None and s["waypoint_error_m"] > eps_m for s in segments)
    unsettled = any(s["arrival_s"] > s["duration_s"] for s in segments if s.get("duration_s") is not None)
    return not (missed or unsettled)


def judge(
    verdict: str | None,
    completed: bool,
    segments: list[dict],
    eps_m: float,
    setpoints: str,
    basis: str | None = None,
) -> str:
    """The verdict scored against one flight, from its numbers only (a :data:`SCORES` entry).

    ``segments``: replay's per-segment rows (``reached``, ``arrival_s``, ``predicted_s``,
    ``duration_s``, ``waypoint_error_m``, ``period_s``).  A FEASIBLE verdict holds only when the
    flight completed, every waypoint was reached within ε_s and every segment arrived by the
    verdict's time (one loop period of slack: arrivals are measured on the loop's samples) — on
    the probable basis (``basis`` "probable P") by its own duration, which is what its
    probability is of; an INFEASIBLE one holds when a reached waypoint was outside ε_s or a
    reached segment never settled within its own duration."""
    if setpoints != "attitude":
        return "not judged: position setpoints"
    if verdict is None:
        return "not judged: no verdict"
    reached = [s for s in segments if s.get("reached", True)]
    missed = any(s.get("waypoint_error_m") is not None and s["waypoint_error_m"] > eps_m for s in reached)
    unsettled = any(s["arrival_s"] > s["duration_s"] for s in reached if s.get("duration_s") is not None)
    probable = str(basis or "").startswith("probable")
    late = any(
        (s.get("duration_s") is not None and s["arrival_s"] > s["duration_s"])
        if probable
        else (
            s.get("predicted_s") is None or s["arrival_s"] > s["predicted_s"] + s.get("period_s", 0.0) + 1e-9
        )
        for s in reached
    )
    whole = completed and bool(segments) and len(reached) == len(segments)
    if verdict == "FEASIBLE":
        if missed:
            return "missed eps_s"
        if late:
            return "late"
        if not whole:
            return "not completed"
        return "agrees"
    if missed or unsettled:
        return "agrees"
    return "pessimistic" if whole else "not judged: stopped early"


def agrees_of(score: str) -> bool | None:
    """True, False, or None (not judged) for a score."""
    return None if score.startswith("not judged") else score == "agrees"


def flight_row(
    job: dict, cfg: dict, fly: dict | None, replay: dict | None, reason: str, seconds: float
) -> dict:
    """One flight's row from ``fly --json``'s summary and ``replay``'s analysis (either None
    when the flight did not happen or its log could not be read: ``reason`` says why), with
    what it was flown by and with (version, commit, the vehicle file's and SITL's SHA-256, the
    wind drawn, the seed)."""
    wp = list(fly.get("waypoint_errors_m") or []) if fly else []
    completed = bool(fly and fly.get("completed"))
    feasible = fly.get("check_feasible") if fly else None
    refused_early = fly is not None and not fly.get("dwell_exact_s")  # fly ended before its check
    verdict = None if fly is None or refused_early else ("FEASIBLE" if feasible else "INFEASIBLE")
    segs = (replay or {}).get("segments", [])
    rp = replay or {}
    score = judge(verdict, completed, segs, job["eps"], job["setpoints"], rp.get("verdict_basis"))
    if verdict is not None and replay is None and job["setpoints"] == "attitude":
        score = "not completed" if verdict == "FEASIBLE" else "not judged: stopped early"
    return {
        "mission": job["mission"],
        "stack": cfg["stack"],
        "setpoints": job["setpoints"],
        "verdict": verdict,
        "completed": completed,
        "agrees": agrees_of(score),
        "score": score,
        "waypoint_errors_m": wp,
        "rms_error_after_dwell_m": fly.get("rms_error_after_dwell_m") if fly else None,
        "max_waypoint_error_m": max(wp) if wp else None,
        "permissible_error_m": job["eps"],
        "min_permissible_error_m": rp.get("min_permissible_error_m"),
        "verdict_basis": rp.get("verdict_basis"),
        "p_meet": rp.get("p_meet"),
        "met_eps": met_eps(segs, job["eps"]) if segs and job["setpoints"] == "attitude" else None,
        "worst_case_verdict": rp.get("worst_case_verdict"),
        "worst_case_min_permissible_error_m": rp.get("worst_case_min_permissible_error_m"),
        "prediction_error_s": [s.get("prediction_error_s") for s in segs] if segs else None,
        # today's air, measured in the survey hover (identify.air): k × the vehicle file's per axis
        "air_level": ((fly or {}).get("floors_measured") or {}).get("level"),
        "air_constant_m_s2": ((fly or {}).get("floors_measured") or {}).get("constant_m_s2"),
        "unreached_segments": [s["index"] for s in segs if not s.get("reached", True)],
        "reason": reason or (fly.get("reason") if fly and not completed else ""),
        "wind": job.get("params") or None,
        "seed": job.get("seed"),
        "check_rate_hz": fly.get("loop_rate_planned_hz") if fly else None,
        "loop_delay_s": fly.get("loop_delay_s") if fly else None,
        "version": cfg.get("version"),
        "commit": cfg.get("commit"),
        "vehicle_sha256": cfg.get("vehicle_sha256"),
        "sitl_sha256": cfg.get("sitl_sha256"),
        "log": job.get("log_name", ""),
        "seconds": seconds,
    }


def summarise(rows: list[dict], elapsed_s: float, engine: str, workers: int) -> dict:
    """The campaign's summary: every count (flown, completed, agreeing, disagreeing by kind,
    not judged by reason), how often the verdict held (Wilson 95 %), the regulator-to-autopilot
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
    counts = {s: sum(1 for r in rows if r.get("score") == s) for s in SCORES}
    return {
        "flights": rows,
        "flown": len(rows),
        "completed": sum(1 for r in rows if r["completed"]),
        "scores": {s: n for s, n in counts.items() if n},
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
