"""The vehicle's state as its telemetry gives it: the 12-state x in the model frame from the
freshest LOCAL_POSITION_NED and ATTITUDE (:mod:`gcs_regulator.theory.frames`), and whether it stands
on the ground."""

from __future__ import annotations

import numpy as np

from ..theory import frames
from ..link.mavlink import mavlink
from ..theory.model import tilt_angle

#: the farthest an ATTITUDE is carried toward its position's time (s; two periods of the 50 Hz
#: streams: a phase and a lost message)
ATTITUDE_ALIGN_MAX_S = 0.05


def attitude_age_s(pos_time_boot_ms: int, att_time_boot_ms: int) -> float:
    """How long before the position the attitude was sampled (s; the uint32 ms clock's wrap
    allowed), clipped to ±``ATTITUDE_ALIGN_MAX_S``.  Streams configured one after the other run
    with their own phases (PX4's each; the built-in vehicle's; not ArduPilot's, which sends a
    rate's messages together): the freshest ATTITUDE may be up to a period older than the
    position it is paired with — 18 ms of stale attitude measured 2 mm more error at a waypoint."""
    d = ((int(pos_time_boot_ms) - int(att_time_boot_ms) + 2**31) % 2**32) - 2**31
    return min(max(d / 1000.0, -ATTITUDE_ALIGN_MAX_S), ATTITUDE_ALIGN_MAX_S)


def measured_state(link) -> tuple[np.ndarray, float]:
    """The 12-state x (model frame) from the freshest LOCAL_POSITION_NED and ATTITUDE, the
    attitude carried to the position's time, and how far it was carried (s)."""
    pos = link.latest["LOCAL_POSITION_NED"]
    att = link.latest["ATTITUDE"]
    age = attitude_age_s(pos.time_boot_ms, att.time_boot_ms)
    return frames.state_from_mavlink(
        (pos.x, pos.y, pos.z),
        (pos.vx, pos.vy, pos.vz),
        (att.roll, att.pitch, att.yaw),
        (att.rollspeed, att.pitchspeed, att.yawspeed),
        age,
    ), age


def vehicle_state(link) -> np.ndarray:
    """:func:`measured_state`'s x."""
    return measured_state(link)[0]


#: how far a landed vehicle's height estimate may be from home's and still count as on the ground (m)
GROUND_DRIFT_M = 1.0
#: how fast a landed vehicle's velocity estimate may say it moves when the stack says it is on
#: the ground (m/s): the stack's land detector has judged, this only refuses nonsense — a landed
#: PX4 SIH's estimate read 0.14 m/s after one flight, and 0.37 m/s after another (0.55 m below
#: home, sinking at 0.19 m/s); without the stack's word, 0.1 m/s
GROUND_DRIFT_M_S = 1.0


def started_on_ground(x0, landed_state: int | None = None) -> bool:
    """A ground start: still and level, and on the ground — within 0.2 m of home's height, or
    within ``GROUND_DRIFT_M`` of it when the stack says so in EXTENDED_SYS_STATE (a landed
    PX4's estimate measured +0.34 m at boot and −0.71 m after a landing, and 0.14 m/s after
    another).  Standing higher up (the built-in vehicle's pad for an air start at the mission's
    start state) is not one."""
    speed, level = float(np.linalg.norm(np.asarray(x0)[[1, 3, 5]])), float(tilt_angle(x0)) < np.radians(5.0)
    still = speed < 0.1 and level
    if landed_state == mavlink.MAV_LANDED_STATE_ON_GROUND and abs(float(x0[4])) < GROUND_DRIFT_M:
        return speed < GROUND_DRIFT_M_S and level
    if landed_state in (
        mavlink.MAV_LANDED_STATE_IN_AIR,
        mavlink.MAV_LANDED_STATE_TAKEOFF,
        mavlink.MAV_LANDED_STATE_LANDING,
    ):
        return False
    return abs(float(x0[4])) < 0.2 and still
