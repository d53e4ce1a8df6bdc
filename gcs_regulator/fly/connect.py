"""From the first heartbeat to the gate, then arming: the stack's profile, the link's plan, the
stack prepared and its failsafes set, the telemetry the loop and the guards need at their rates,
the vehicle clock's speed and the start state; then :func:`.gate.preflight`."""

from __future__ import annotations

import math
import time

import numpy as np

from ..errors import LinkError, LinkTimeout
from ..link import profiles
from ..link.budget import HEALTH_DOWN_HZ
from ..link.gcs import RESULT_NAMES
from ..link.mavlink import mavlink
from ..verdict.flown import gust_of
from . import airborne, gate, linkplan
from .guards import Guards
from .protections import configure_failsafes, fence_for
from .simproc import child_failure
from .state import vehicle_state
from .whereabouts import landed_state, place_geodetic

#: a stack not yet ready (PX4 right after boot: its preflight checks) answers an arm with
#: TEMPORARILY_REJECTED: asked again once a second for this long (wall s) before giving up
ARM_RETRY_S = 20.0
#: ... and so is a refusal whose reason clears by itself once this station's heartbeats are
#: seen: ArduCopter's "Arm: GCS failsafe on" right after the previous flight's station left
#: (a campaign's reused SITL: 9 of 160 flights), which its GCS failsafe check clears within a
#: second ("GCS Failsafe Cleared" may be the last word by the time the refusal is read)
PASSING_REFUSALS = ("gcs failsafe",)
#: the vehicle's health reports the guards read (fly.guards): (message id, Hz), the streams and
#: rates the link budget counts (link.budget.HEALTH_DOWN_HZ, their one owner)
HEALTH_STREAMS = tuple((getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), hz) for name, hz in HEALTH_DOWN_HZ)


def connect_and_check(f) -> bool:
    """Heartbeat, profile, telemetry, start state, check; False when the check refuses."""
    link = f.link
    f.say(f"fly: waiting for a vehicle heartbeat on {f.opts.connect or 'the built-in vehicle'} ...")
    hb = wait_heartbeat(f)
    if f.opts.autopilot:
        f.profile = profiles.PROFILES[f.opts.autopilot]()
    else:
        f.profile = profiles.detect(hb)
        f.say(
            f"fly: heartbeat from system {link.target_system}: autopilot id {hb.autopilot} -> profile '{f.profile.name}'"
        )
    f.event(
        "connected",
        f"vehicle system {link.target_system}/{link.target_component}, autopilot {hb.autopilot}, profile {f.profile.name}",
    )
    if not linkplan.plan(f):
        return False
    f.profile.prepare(link, f.mission.vehicle, f.opts.set_params, f.say)
    _assume_unidentified(f)
    if f.mission.geo is not None:
        wait_for_position(f)  # (a stack has its home once its EKF has an origin)
        f.mission = place_geodetic(f.mission, link, f.opts.max_home_distance_m, f.event)
        f.exo = f.mission.exosystem()
    if not configure_failsafes(f):
        return False
    airborne.compare_inner_loop(f)
    _request_streams(f)
    link.wait_for(("ATTITUDE",), timeout=10.0)
    wait_for_position(f)
    f.speed = measure_speed(f)
    x0 = vehicle_state(link)
    f.start_state = x0
    # the certified box: the constant disturbances and the gusts on top of them
    f.guards = Guards(
        fence_for(f, x0),
        np.asarray(f.mission.design.disturbance_m_s2, float) + np.asarray(gust_of(f.mission), float),
    )
    f.start_landed_state = landed_state(link)
    f.say(
        f"fly: start state x={x0[0]:.2f} y={x0[2]:.2f} z={x0[4]:.2f} (NWU m), yaw {math.degrees(x0[10]):.1f} deg; vehicle clock {f.speed:.2f}x wall"
    )
    return gate.preflight(f, x0)


def _assume_unidentified(f) -> None:
    """A real stack flown with no vehicle file: the check assumes the stack's unidentified
    vehicle (its SITL's calm-air noise and gusts), and says how to identify one."""
    if f.opts.vehicle_file is None and not f.opts.identify and not f.opts.sim:  # (a real stack)
        assumed = f.mission.assuming_unidentified(f.profile.name)
        if assumed is not f.mission:
            f.mission = assumed
            name = "".join(c if c.isalnum() else "_" for c in f.mission.name)
            f.say(
                f"fly: no vehicle file: the check assumes an unidentified {f.profile.name} vehicle (its SITL's calm-air "
                f"estimate noise and gusts). Identify yours: `gcs-regulator fly {f.mission.source} --identify ...`, then "
                f"`gcs-regulator identify LOG -o vehicles/{name}_{f.profile.name}.toml`, and fly with --vehicle"
            )


def _request_streams(f) -> None:
    """The loop's telemetry at the loop rate and the estimator guard's health reports faster
    than the stacks' defaults."""
    link = f.link
    for mid in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
        link.set_message_interval(mid, f.opts.rate_hz)
    # what the estimator guard reads, faster than the stacks' defaults (the built-in vehicle's
    # generic face streams them at 1 Hz of its own time already; a stack without one says no)
    for mid, hz in HEALTH_STREAMS if f.profile.name != "builtin" else ():
        try:
            link.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz, timeout=1.0)
        except LinkTimeout:
            pass


def wait_heartbeat(f):
    """The vehicle's first HEARTBEAT; with ``--sim`` the child is watched meanwhile, so its
    own error (a bad ``--sim-args``) is reported at once, not after the timeout."""
    deadline = time.monotonic() + f.opts.heartbeat_timeout_s
    while True:
        why = child_failure(f.proc)
        if why is not None:
            raise LinkError(why)
        try:
            return f.link.wait_heartbeat(min(0.5, max(deadline - time.monotonic(), 0.01)))
        except LinkTimeout:
            if time.monotonic() >= deadline:
                raise LinkTimeout(
                    f"no vehicle heartbeat on {f.opts.connect or 'the built-in vehicle'} within "
                    f"{f.opts.heartbeat_timeout_s:g} s (--heartbeat-timeout)"
                ) from None


def wait_for_position(f) -> None:
    if "LOCAL_POSITION_NED" not in f.link.latest:
        f.link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, f.opts.rate_hz)
        f.say(
            f"fly: waiting for a position (LOCAL_POSITION_NED; the {f.profile.name} EKF needs an origin) ..."
        )
    f.link.wait_for(("LOCAL_POSITION_NED",), timeout=f.profile.position_timeout_s)


def measure_speed(f) -> float:
    """The vehicle clock's rate against the wall clock (1 for a real vehicle)."""
    pos = f.link.latest["LOCAL_POSITION_NED"]
    w0, b0 = f.link.latest_wall["LOCAL_POSITION_NED"], pos.time_boot_ms
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        f.link.poll(0.05)
        p = f.link.latest["LOCAL_POSITION_NED"]
        dw = f.link.latest_wall["LOCAL_POSITION_NED"] - w0
        if dw > 0.25 and p.time_boot_ms > b0:
            return (p.time_boot_ms - b0) / 1000.0 / dw
    return 1.0


def arm(f) -> None:
    hb = f.link.heartbeat
    if hb is not None and hb.custom_mode in f.profile.not_armable_modes:
        f.say(f"fly: the vehicle is in {f.profile.mode_name(hb)}, which does not arm: switching mode first")
        f.link.command_ok(mavlink.MAV_CMD_DO_SET_MODE, *f.profile.armable_mode, what="the mode to arm in")
    deadline, told = time.monotonic() + ARM_RETRY_S, False
    while (res := f.link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=3.0)) != (
        mavlink.MAV_RESULT_ACCEPTED
    ):
        text = f.link.last_statustext() if f.link.statustexts else ""
        says = f" (vehicle says: {text})" if text else ""
        passing = res == mavlink.MAV_RESULT_FAILED and any(r in text.lower() for r in PASSING_REFUSALS)
        if not (res == mavlink.MAV_RESULT_TEMPORARILY_REJECTED or passing) or time.monotonic() > deadline:
            raise LinkError(f"arming refused: {RESULT_NAMES.get(res, res)}{says}")
        if not told:
            f.say(f"fly: arming temporarily rejected{says}; asking again for up to {ARM_RETRY_S:g} s")
            told = True
        f.link.poll(1.0)
    pos = f.link.latest.get("LOCAL_POSITION_NED")
    f.armed_ms = pos.time_boot_ms if pos is not None else None
    f.event("armed", "vehicle armed")
