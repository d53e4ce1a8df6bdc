"""The flight's link: the loop rate its budget carries, the rate the check needs, and the
other ground stations on it (docs/links.md).

Steps of :class:`~gcs_regulator.fly.session.Flight` that concern only the link, kept apart
so that the session reads as the flight's sequence.
"""

from __future__ import annotations

import dataclasses

from ..link import budget as lb
from ..validate import parse_serial


def link_of(url: str | None, link_bps: float | None) -> lb.Link:
    """What the link at ``url`` carries: a serial port's baud rate, ``--link-bps`` on top."""
    serial = parse_serial(url) if url else None
    base = lb.serial_link(*serial) if serial is not None else lb.Link()
    return lb.with_shared(base, link_bps)


def plan(flight) -> bool:
    """Choose the loop rate the link carries (:func:`~gcs_regulator.link.budget.plan_rate`) and
    fly at it; False (refused, before arming) when not even the slowest rate fits."""
    o = flight.opts
    link = link_of(None if o.sim else o.connect, o.link_bps)
    b = lb.plan_rate(
        link,
        o.rate_hz,
        o.setpoints,
        health=flight.profile.name != "builtin",
        signed=o.signing_key is not None,
    )
    flight.budget = b
    flight.log.metadata("link", {k: repr(v) for k, v in b.as_dict().items()})
    if b.planned_hz is None:
        flight.event("refused", f"the link cannot carry the loop: {b.describe()}; not arming")
        flight.refusal = "refused: the link cannot carry the loop"
        return False
    if b.planned_hz != o.rate_hz:
        flight.opts = dataclasses.replace(o, rate_hz=b.planned_hz)
        flight.event("link", f"{b.describe()}: flying at {b.planned_hz:g} Hz")
    elif link.limited:
        flight.say(f"fly: {b.describe()}")
    return True


def rate_needed(check_at, planned_hz: float, requested_hz: float) -> float | None:
    """The lowest of the rates above ``planned_hz`` up to ``requested_hz`` at which
    ``check_at(rate)`` certifies the mission (None: none does)."""
    for r in sorted(r for r in lb.candidate_rates(requested_hz) if r > planned_hz):
        if check_at(r):
            return r
    return None


def refusal_at_rate(flight, check_at) -> str | None:
    """When the check refused at a rate the link forced below the one asked: which rate it
    needs, for the refusal's line (None when the link did not lower the rate)."""
    b = flight.budget
    if b is None or b.planned_hz is None or b.planned_hz >= b.requested_hz:
        return None
    need = rate_needed(check_at, b.planned_hz, b.requested_hz)
    if need is None:
        return f"not certified at any rate up to {b.requested_hz:g} Hz either"
    return f"certified at {need:g} Hz, but the link carries {b.planned_hz:g} Hz"


def alone(flight) -> bool:
    """False (refused, before arming) when another ground station speaks with our system id: its
    heartbeats would keep the stack's GCS failsafe quiet after fly is gone, and the vehicle's
    answers to it could not be told from its answers to us."""
    clash = flight.link.sysid_clash
    if clash is None:
        return True
    sysid = flight.link.source_system
    flight.event(
        "refused",
        f"another ground station uses system id {sysid} ({clash}); not arming: fly with --sysid N "
        f"(a free id) and give the vehicle's GCS failsafe that id (ArduPilot MAV_GCS_SYSID; --set-params sets it)",
    )
    flight.refusal = f"refused: system id {sysid} in use by another ground station"
    return False
