"""The verdict's fingerprint: what the check answers, as fly's gate asks it from the ground, for a
fixed set of missions and vehicles — a campaign's rows stay valid while the verdict code gives
the same answers (tests/test_campaign_doc.py).

    python tests/verdict_fingerprint.py            # the fingerprint of the checkout it runs in
    PYTHONPATH=OTHER python tests/verdict_fingerprint.py   # of another checkout's package

The answers: verdict and its basis, lead-in, every segment's dwell times (continuous exact,
robust and bound; the loop as flown's nominal and robust), its smallest ε_s (the worst case's:
the probable answer's Monte-Carlo estimates enter through the verdict they decide), the floors —
rounded to six significant digits (a change that moves a number in the seventh is not a change
of verdict) —
for the shipped missions with no vehicle file and with each shipped one, and for random
missions of the campaigns' generator.  Only functions that every campaign's commit has are used.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
MISSIONS = ("short_hop.toml", "square.toml", "paper_example.toml")
VEHICLES = (None, "arducopter_sitl.toml", "px4_sih.toml")
#: random missions of the campaigns' generator (seed, index)
RANDOM = ((41, 0), (41, 1), (41, 2), (39, 0))


def _r(v) -> float | str | None:
    if v is None:
        return None
    v = float(v)
    if not math.isfinite(v):
        return str(v)
    return float(f"{v:.6g}")


def _answer(mission) -> dict:
    from gcs_regulator.theory.design import flight_design
    from gcs_regulator.verdict.retime import from_ground, ground_under_first_waypoint

    d = flight_design(mission.vehicle, mission.design.gain, mission.design.poles)
    _, _, _, lead_s, rep = from_ground(mission, d, ground_under_first_waypoint(mission))
    fl = rep.flown
    probable = hasattr(rep, "p_meet")  # a checkout with the probable answer
    # the deterministic answers: with a probable answer, its Monte Carlo's estimates (p_meet, the
    # minimum at the confidence) enter only through the verdict they decide — a change of the
    # draws within the Monte Carlo's own error is not a change of verdict — and the worst case's
    # minimum is held to the six digits of everything else
    minimum = rep.worst_case_min_permissible_error_m if probable else rep.min_permissible_error_m
    return {
        "feasible": bool(rep.feasible),
        "lead_in_s": _r(lead_s),
        "min_permissible_error_m": _r(minimum),
        "floors": None if fl is None else [_r(fl.gust_peak_m), _r(fl.noise_floor_m)],
        **({"basis": rep.verdict_basis} if probable else {}),
        "segments": [
            [
                _r(s.dwell_time_exact_s),
                _r(s.dwell_time_robust_s),
                _r(s.dwell_time_bound_s),
                _r(s.dwell_time_sampled_s),
                _r(s.dwell_time_robust_sampled_s),
                _r(s.worst_case_min_permissible_error_m if probable else s.min_permissible_error_m),
            ]
            for s in rep.segments
        ],
    }


def answers() -> dict:
    from gcs_regulator.mission.toml_file import load_mission, load_vehicle_file, mission_from_dict
    from gcs_regulator.scale.campaign import draw_mission

    out = {}
    for v in VEHICLES:
        vehicle = load_vehicle_file(os.path.join(ROOT, "missions", "vehicles", v)) if v else None
        for m in MISSIONS:
            mission = load_mission(os.path.join(ROOT, "missions", m))
            if vehicle is not None:
                mission = dataclasses.replace(mission, vehicle=vehicle)
            out[f"{m} / {v or 'no vehicle file'}"] = _answer(mission)
    vehicle = load_vehicle_file(os.path.join(ROOT, "missions", "vehicles", "arducopter_sitl.toml"))
    for seed, i in RANDOM:
        rm = draw_mission(seed, i)
        mission = dataclasses.replace(mission_from_dict(rm.as_dict(), rm.name), vehicle=vehicle)
        out[f"{rm.name} / arducopter_sitl.toml"] = _answer(mission)
    return out


def fingerprint() -> str:
    """The SHA-256 of :func:`answers` as canonical JSON."""
    return hashlib.sha256(json.dumps(answers(), sort_keys=True).encode()).hexdigest()


if __name__ == "__main__":
    if "--answers" in sys.argv:
        print(json.dumps(answers(), indent=1, sort_keys=True))
    else:
        print(fingerprint())
