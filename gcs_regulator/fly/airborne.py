"""The flight's airborne start: today's air measured in the survey hover, the lead-in from the
measured hover and its check in that air, and the design's inner loop against what the vehicle
reports — the steps of :class:`.session.Flight` between take-off and the mission clock."""

from __future__ import annotations

import dataclasses
import json
import sys
import threading
from dataclasses import dataclass

import numpy as np

from ..errors import LinkError
from ..identify.air import Air, air_used, measure_air, spread_limit
from ..mission.toml_file import mission_to_toml
from ..verdict.question import SURVEY_S
from ..report import format_check, segment_passes
from ..theory.vehicle import Vehicle
from .state import vehicle_state

#: a reported attitude gain this far from the design's is warned about
GAIN_MISMATCH = 0.20


def begin_mission(flight, ms: int) -> bool | None:
    """At the take-off's steady hover: the start state measured in the air, the lead-in from
    it to the first waypoint and the check of both (logged as check.json) — computed in a
    worker thread while the loop goes on holding the hover (a stalled loop would trip the
    stack's setpoint timeout).  None while it is computing; then True to fly it."""
    if flight.takeoff_plan is None:
        x0 = vehicle_state(flight.link)
        survey, mission = list(flight.survey), flight.mission
        box: dict = {}

        def work() -> None:
            box["air"] = air = todays_air(survey, mission.vehicle, flight.dm)
            judged = mission if air.used is None else dataclasses.replace(mission, vehicle=air.used)
            box["result"] = flight.checked_lead_in(x0, mission=judged)

        th = threading.Thread(target=work, name="lead-in check", daemon=True)
        flight.takeoff_plan = (x0, th, box)
        th.start()
        return None
    x0, th, box = flight.takeoff_plan
    if th.is_alive():
        return None
    if "result" not in box:
        raise LinkError("the check from the hover failed (see the traceback above)")
    m, lead_s, rep = box["result"]
    if apply_air(flight, box["air"]) is not None:
        rep = dataclasses.replace(
            rep, floors_measured={**flight.air.to_json(), "floors_stated": flight.floors_stated}
        )
    flight.event(
        "airborne",
        f"hovering at x={x0[0]:.2f} y={x0[2]:.2f} z={x0[4]:.2f} m; lead-in {lead_s:.2f} s to the first waypoint; "
        f"check from here: {'FEASIBLE' if rep.feasible else 'INFEASIBLE'}",
    )
    if not flight.opts.quiet:
        before = flight.check
        same = before is not None and [segment_passes(s, before) for s in before.segments] == [
            segment_passes(s, rep) for s in rep.segments
        ]
        if same:  # the table shown before arming holds: its verdicts, from the measured hover
            print(
                f"fly: the check from the measured hover gives every segment the verdict shown before arming; smallest eps_s "
                f"{rep.min_permissible_error_m:.4f} m (was {before.min_permissible_error_m:.4f} m); its table is the log's check.json",
                file=sys.stderr,
            )
        else:
            print(format_check(rep), file=sys.stderr)
    flight.log.attachment("check.json", "application/json", json.dumps(rep.to_json()).encode())
    if not rep.feasible and not flight.opts.force:
        flight.event("refused", "the check from the hover says the mission is infeasible; handing over")
        flight.check = rep
        return False
    flight.mission, flight.check, flight.lead_in_s = m, rep, lead_s
    flight.exo = m.exosystem()
    flight.log.attachment("mission_model_frame.toml", "application/toml", mission_to_toml(m).encode())
    flight.phases.limits = flight.phase_limits()
    return True


@dataclass(frozen=True)
class TodaysAir:
    """What the survey hover measured (:func:`todays_air`): the air, the vehicle the verdict then
    judges with and the in-flight spread limit of d̂ (all None, with why, when nothing was)."""

    air: Air | None
    used: Vehicle | None = None
    stated: dict | None = None
    spread_limit_m_s2: np.ndarray | None = None
    note: str | None = None


def todays_air(survey: list, vehicle: Vehicle, dm) -> TodaysAir:
    """Today's air from the survey hover's ticks (:mod:`gcs_regulator.identify.air`): the
    vehicle judged with the larger of its file's floors and today's, and the in-flight spread of
    d̂ past which the air has worsened (computed beside the loop, in the lead-in's worker)."""
    if dm is None or len(survey) == 0:
        return TodaysAir(
            None, note="no survey hover with the disturbance estimate running: the vehicle file's floors only"
        )
    t, p, v, dh = (np.array(c) for c in zip(*survey))
    air = measure_air(t, p, v, dh, dm.bandwidth_rad_s, vehicle)
    if air is None:
        return TodaysAir(
            None,
            note=f"the survey hover gave {len(t)} samples: too few to measure the air (the vehicle file's floors only)",
        )
    used = air_used(vehicle, air)
    return TodaysAir(air, used, vehicle.floors(), spread_limit(used, dh.std(axis=0), dm.bandwidth_rad_s))


def apply_air(flight, ta: TodaysAir) -> Air | None:
    """Today's air taken up by the flight (in the loop's thread): the disturbance guard's box
    centred on the constant found (a steady wind the internal model rejects is no fault), its
    in-flight spread limit, and an ``air`` event either way."""
    flight.air, flight.floors_stated, flight.air_note = ta.air, ta.stated, ta.note
    air = ta.air
    if air is None:
        flight.event("air", ta.note)
        return None
    if flight.guards is not None:
        flight.guards.todays_air(air.constant_m_s2, ta.spread_limit_m_s2, int(SURVEY_S * flight.opts.rate_hz))

    def vec(xs, f="{:.3f}"):
        return "(" + ", ".join("unstated" if not np.isfinite(x) else f.format(x) for x in xs) + ")"

    flight.event(
        "air",
        f"today's air in the {air.seconds:.1f} s survey hover: disturbance {vec(air.constant_m_s2, '{:.2f}')} m/s^2 "
        f"(the box's centre), its spread {vec(air.sigma_m_s2)} m/s^2 = {vec(air.level, '{:.2g}')} x the vehicle's "
        f"stated; noise {vec(1e3 * np.array(air.position_noise_m), '{:.1f}')} mm; the verdict judges with the larger "
        "of each floor",
    )
    return air


def compare_inner_loop(flight) -> None:
    """What the design assumes of the attitude loop next to what the vehicle reports
    (ArduPilot ATC_ANG_*_P, PX4 MC_*_P); a warning beyond 20 % (and the way to identify it)."""
    v = flight.mission.vehicle
    for fld, (value, names) in flight.profile.reported_gains(flight.link).items():
        assumed = getattr(v, fld)
        off = abs(value - assumed) / assumed
        line = f"fly: the design assumes {fld} = {assumed:g}; the vehicle reports {names} = {value:g}"
        if off > GAIN_MISMATCH:
            flight.event(
                "warning",
                line[5:]
                + f" ({off:.0%} off): identify the vehicle (fly --identify, then gcs-regulator identify) "
                "and fly with --vehicle FILE",
            )
        else:
            flight.say(line)
    if flight.loop_delay_s > 0:
        flight.say(
            f"fly: predicting over a loop delay of {flight.loop_delay_s * 1e3:.1f} ms (measurement to effect; docs/theory.md §7c)"
        )
