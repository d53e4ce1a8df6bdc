"""The built-in vehicle's COMMAND_LONG / COMMAND_INT: what each command does and its MAV_RESULT.

Answers to requests (AUTOPILOT_VERSION, a stream sample, PROTOCOL_VERSION) are queued in
``core.after_ack`` and sent after the COMMAND_ACK, as the stacks do.
"""

from __future__ import annotations

import math

import numpy as np

from gcs_regulator.link.mavlink import mavlink

#: the COMMAND_LONG parameters each command reads (the others may be NaN: "unset" in MAVLink)
USED_PARAMS = {
    mavlink.MAV_CMD_COMPONENT_ARM_DISARM: (1,),
    mavlink.MAV_CMD_DO_SET_MODE: (1, 2, 3),
    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL: (1, 2),
    mavlink.MAV_CMD_REQUEST_MESSAGE: (1,),
}
#: a ground station's HEARTBEAT comes at 1 Hz of *wall* time whatever the vehicle's speed: a GCS
#: loss is declared only once this much wall time passed without one as well (two lost heartbeats)
GCS_LOSS_WALL_FLOOR_S = 2.5


def carry_out(core, msg) -> int:
    """Carry out one command; its MAV_RESULT (answers to requests are sent after the ack)."""
    c, R = msg.command, mavlink
    used = USED_PARAMS.get(c, ())
    if not all(math.isfinite(getattr(msg, f"param{i}")) for i in used):
        core.counters["rejected_nonfinite"] += 1
        return R.MAV_RESULT_DENIED
    if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
        if msg.param1 >= 0.5:
            ok, why = core.personality.can_arm(core)
            if not ok:
                core.statustext(f"Arming denied: {why}")
                return R.MAV_RESULT_DENIED
            core.arm(True, msg.get_srcSystem())
            return R.MAV_RESULT_ACCEPTED
        if not core.on_ground() and not (math.isfinite(msg.param2) and int(msg.param2) == 21196):
            core.statustext("Disarm denied: in the air (force with 21196)")
            return R.MAV_RESULT_DENIED
        core.arm(False, msg.get_srcSystem())
        return R.MAV_RESULT_ACCEPTED
    if c == R.MAV_CMD_DO_SET_MODE:
        if not int(msg.param1) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            return R.MAV_RESULT_DENIED
        return core.request_mode(core.personality.mode_from_custom(msg.param2, msg.param3))
    if c == R.MAV_CMD_NAV_TAKEOFF:
        if not core.armed:
            return R.MAV_RESULT_DENIED
        alt = float(msg.param7 if hasattr(msg, "param7") else msg.z)  # COMMAND_INT carries it in z
        home = core.config.home_alt_m
        if not math.isfinite(alt) or alt <= 0:
            rel = core.personality.takeoff_altitude_m()
        else:
            rel = (
                alt - home if alt > home - 50.0 and alt > 100.0 else alt
            )  # AMSL (PX4) or relative to home (ArduPilot)
        if not 0.5 <= rel <= 1000.0:
            return R.MAV_RESULT_DENIED
        take_off(core, rel)
        return R.MAV_RESULT_ACCEPTED
    if c == R.MAV_CMD_NAV_LAND:
        if not core.armed:
            return R.MAV_RESULT_DENIED
        core.set_mode(core.personality.land_mode)
        return R.MAV_RESULT_ACCEPTED
    if c == R.MAV_CMD_SET_MESSAGE_INTERVAL:
        return (
            R.MAV_RESULT_ACCEPTED
            if core.wire.set_interval(
                int(msg.param1), msg.param2, core.t, core.personality.streams_share_phase
            )
            else R.MAV_RESULT_DENIED
        )
    if c == R.MAV_CMD_REQUEST_MESSAGE:
        mid = int(msg.param1)
        if mid in core.wire.streams or mid in (
            R.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
            R.MAVLINK_MSG_ID_HEARTBEAT,
        ):
            core.after_ack = lambda: core.send_stream(mid)
            return R.MAV_RESULT_ACCEPTED
        if mid == 300:
            core.after_ack = core.wire.protocol_version
            return R.MAV_RESULT_ACCEPTED
        return R.MAV_RESULT_UNSUPPORTED
    if c == R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
        core.after_ack = lambda: core.send_stream(R.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        return R.MAV_RESULT_ACCEPTED
    if c == R.MAV_CMD_REQUEST_PROTOCOL_VERSION:
        core.after_ack = core.wire.protocol_version
        return R.MAV_RESULT_ACCEPTED
    return R.MAV_RESULT_UNSUPPORTED


def take_off(core, height_m: float) -> None:
    """MAV_CMD_NAV_TAKEOFF: climb straight up to ``height_m`` above home and hold there, in
    the face's take-off mode (ArduPilot: GUIDED with a position target)."""
    mode = core.personality.takeoff_mode
    core.set_mode(mode)
    target = np.array([core.x[0], core.x[2], core.physics.ground_z + height_m])
    if core.personality.behaviour(mode) == "offboard":
        core.position_target = (target, np.zeros(3), np.zeros(3), float(core.x[10]))
        core.position_integrator[:] = 0.0
        core.last_target_t = core.t + 3600.0  # a take-off target does not time out like a stream
    else:
        core.hold_pos = target
        core.hold_yaw = float(core.x[10])


def gcs_loss_timer(core) -> None:
    """The GCS-loss failsafe: armed, and no GCS HEARTBEAT for the stack's timeout (counted
    from arming when none came yet), nor for its wall-time floor up to the vehicle's last read of
    its link → its failsafe mode, once per loss."""
    fs = core.personality.gcs_loss()
    if fs is None or not core.armed or core.gcs_lost:
        return
    timeout, mode = fs
    since = max(
        core.last_gcs_heartbeat_t if core.last_gcs_heartbeat_t is not None else -math.inf, core.armed_t
    )
    # the silence heard: up to the last read of the link (a descheduled vehicle steps its clock
    # before it reads the heartbeats that waited in its socket meanwhile)
    wall_gap = core.last_receive_wall - core.last_gcs_heartbeat_wall
    wall_floor = max(min(GCS_LOSS_WALL_FLOOR_S, timeout), timeout / core.config.speed)
    if core.t - since > timeout and wall_gap > wall_floor:
        core.gcs_lost = True
        core.counters["gcs_failsafe"] += 1
        if core.on_ground():  # landed: the stacks disarm (Copter::should_disarm_on_failsafe)
            core.statustext(f"GCS heartbeat lost {timeout:g}s: disarming on the ground")
            core.arm(False, 0)
            return
        target = core.personality.gcs_loss_mode(mode, core)
        if target is not None:
            core.set_mode(target, f"GCS heartbeat lost {timeout:g}s: {target}")
