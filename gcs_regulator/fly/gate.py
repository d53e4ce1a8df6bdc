"""The pre-flight gate of a flight: ``--plan``, the check from the start state (or from the
predicted hover of a ground start, with the lead-in it certifies), the limits confirmed by the
nonlinear simulation, and the refusal (:class:`~gcs_regulator.fly.session.Flight` calls it
once the start state is measured).
"""

from __future__ import annotations

import dataclasses
import json
import sys

from ..verdict.check import run_check
from ..mission.toml_file import mission_to_toml
from ..report import format_check, format_plan, plan_comments
from ..verdict.retime import confirm_limits, from_ground, from_hover, retime
from ..verdict.simulate import simulate
from . import linkplan
from .state import started_on_ground


def preflight(flight, x0) -> bool:
    """``--plan``, then the check from the start state (a ground start: from the predicted hover
    with a lead-in); False when it refuses (not arming, unless ``--force``)."""
    if flight.opts.plan and not replan(flight, x0):
        return False
    if started_on_ground(x0, flight.start_landed_state) and flight.opts.setpoints == "attitude":
        # the regulator takes off: a vertical climb, then a lead-in from the hover it reaches;
        # checked now from the predicted hover, and again from the measured one before the mission
        # (the question check asks by default: verdict.retime.from_ground)
        flight.takeoff, hover, _, lead_s, rep = from_ground(
            flight.mission, flight.design, x0, disturbance_model=flight.dm or False, **_question(flight)
        )
        flight.check = _named(flight, rep)
        flight.exo = flight.takeoff.exosystem()
        flight.say(
            f"fly: on the ground: take-off to {hover[4]:.2f} m ({flight.takeoff.duration_s:.1f} s climb after the stack's spool-up), "
            "then a lead-in to the first waypoint"
        )

        def report_at(rate_hz: float):
            return checked_lead_in(flight, hover, rate_hz)[2]

        # the check in the air may ask the nonlinear simulation: compile its kernel now, on
        # the ground (seconds on a cold cache, holding the interpreter), not mid-flight
        simulate(flight.takeoff, flight.design, x0, dt=0.01, n_segments=1)
        flight.say(f"fly: pre-flight check from the predicted hover with a {lead_s:.2f} s lead-in:")
        attachment = "check_preflight.json"
    else:

        def report_at(rate_hz: float):
            rep = run_check(
                flight.mission,
                flight.design,
                x0,
                disturbance_model=flight.dm or False,
                **_question(flight, rate_hz, settled_s=None),
            )
            return gate_check(flight, (flight.mission, None, rep), rate_hz)[2]

        flight.check = report_at(flight.opts.rate_hz)
        attachment = "check.json"
    if not flight.opts.quiet:
        print(format_check(flight.check), file=sys.stderr)
    flight.log.attachment(attachment, "application/json", json.dumps(flight.check.to_json()).encode())
    if not flight.check.feasible:
        if not flight.opts.force:
            at_rate = linkplan.refusal_at_rate(flight, lambda r: report_at(r).feasible)
            flight.event(
                "refused",
                f"the pre-flight check says this mission is infeasible from here at {flight.opts.rate_hz:g} Hz"
                + (f" ({at_rate})" if at_rate else "")
                + "; not arming (use --force to fly anyway)",
            )
            return False
        flight.event("forced", "infeasible mission flown because of --force")
    return True


def checked_lead_in(flight, x0, rate_hz: float | None = None, mission=None):
    """(mission with a lead-in from ``x0``, its duration s, its check): the lead-in that the
    loop as flown at the flight's rate (or ``rate_hz``) certifies, the limits confirmed
    (:meth:`gate_check`); of ``mission`` (default the flight's: the survey's air judged in)."""
    m, lead_s, rep = from_hover(
        mission or flight.mission,
        flight.design,
        x0,
        disturbance_model=flight.dm or False,
        **_question(flight, rate_hz),
    )
    return m, lead_s, _named(flight, rep)


def _question(flight, rate_hz: float | None = None, **override) -> dict:
    """The check's keywords for this flight: its rate, its gate and confidence, and the survey
    hover the estimate converges in before the mission (``settled_s``)."""
    o = flight.opts
    return {
        "rate_hz": rate_hz or o.rate_hz,
        "gate": o.gate,
        "confidence": o.confidence,
        "settled_s": o.survey_s,
        **override,
    }


def gate_check(flight, planned, rate_hz: float | None = None):
    """(mission, lead-in s, report): where only the limits fail, confirmed by the nonlinear
    simulation with the limits (fly clips the setpoints it sends)."""
    m, lead_s, rep = planned
    return m, lead_s, _named(flight, confirm_limits(rep, rate_hz or flight.opts.rate_hz))


def _named(flight, rep):
    """The report naming the vehicle file the flight flies with."""
    return (
        dataclasses.replace(rep, vehicle_source=flight.opts.vehicle_file) if flight.opts.vehicle_file else rep
    )


def replan(flight, x0) -> bool:
    """``--plan``: retime the mission from the live start state and fly the result."""
    flight.say("fly: planning the fastest feasible timing from the live start state ...")
    r = retime(flight.mission, flight.design, x0, lead_in=flight.opts.lead_in, rate_hz=flight.opts.rate_hz)
    if not flight.opts.quiet:
        print(format_plan(r, flight.mission.source), file=sys.stderr)
    if not r.feasible:
        flight.event("refused", f"no feasible timing from here: {r.reason}")
        return False
    src = flight.mission.source
    flight.mission = dataclasses.replace(r.mission, start_state=x0, source=src)
    flight.exo = flight.mission.exosystem()
    flight.log.attachment(
        "plan.toml",
        "application/toml",
        mission_to_toml(flight.mission, plan_comments(r, src, 0.10)).encode(),
    )
    flight.log.attachment(
        "mission_model_frame.toml", "application/toml", mission_to_toml(flight.mission).encode()
    )
    flight.event("planned", f"flying the retimed mission: {r.total_old_s:.2f} s -> {r.total_new_s:.2f} s")
    return True
