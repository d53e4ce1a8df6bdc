"""The built-in vehicle: the nonlinear quadrotor with its attitude loop, on MAVLink 2 over UDP.

It behaves like an autopilot on the wire (system 1, component 1): HEARTBEAT at 1 Hz,
telemetry at rates set by MAV_CMD_SET_MESSAGE_INTERVAL, COMMAND_ACK for every command,
arm/disarm, modes (from its :class:`~sim.personality.Personality`), SET_ATTITUDE_TARGET
in the offboard mode, a setpoint-loss failsafe, parameters, TIMESYNC, signing, and fault
injection.  Every timestamp it sends is *simulated* time, so it runs at any ``speed``.

This module composes :class:`~sim.physics.Physics` (the body in vehicle time) and
:class:`~sim.wire.Wire` (MAVLink in and out) and owns what is between them: modes, arming,
the setpoint in force, the failsafe timers, and the main loop.
"""

from __future__ import annotations

import collections
import math
import select
import threading
import time

import numpy as np

from gcs_regulator.theory import frames
from gcs_regulator.link.mavlink import mavlink

from . import autopilot
from .commands import carry_out, gcs_loss_timer
from .missions import MissionServer
from .config import SimConfig
from .personalities import make_personality
from .params import param_set
from .physics import Physics
from .turbulence import Turbulence
from .wire import Wire, finite_fields

__all__ = ["SimConfig", "SimVehicle"]

#: the setpoint-loss timeout is vehicle time, but never shorter than this much wall time (s): at
#: ``--sim-speed 4`` PX4's 1 s is 0.25 s of wall time, within a loaded machine's scheduling hiccups
SETPOINT_LOSS_WALL_FLOOR_S = 0.25


class SimVehicle:
    """One simulated vehicle; :meth:`run` is its main loop (call from a thread or a process)."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.system_id = config.system_id
        self.component_id = config.component_id
        self.personality = make_personality(config.autopilot, config.vehicle, config.hover_param_error)
        self.rng = np.random.default_rng(config.seed)
        self.counters = collections.Counter()
        self.physics = Physics(
            config.vehicle, config.start_nwu, config.ground_z_m, config.physics_hz, config.wind_force_n
        )
        self.wire = Wire(config, self.counters, self.rng)
        self.conn = self.wire.conn
        self.missions = MissionServer(self)  # the mission protocol's lists (sim.missions)
        syaw = float(self.physics.x[10])
        self.armed = False
        self.armed_t = 0.0  # vehicle time of the last arming (the face's spool-up counts from it)
        self.armed_by: int | None = None
        self.mode = self.personality.boot_mode
        self.setpoint = np.array([0.0, 0.0, 0.0, syaw])
        self.ff = np.zeros(3)
        self.attitude_on = 1.0
        self.last_target_t = -math.inf
        self.last_target_wall = -math.inf
        self.setpoint_lost = False
        self.target_times: collections.deque = collections.deque(maxlen=64)
        self.hold_pos = self.physics.x[[0, 2, 4]].copy()
        self.hold_yaw = syaw
        self.landed_since: float | None = None
        self.position_target: tuple | None = None  # (p, v, a, yaw) NWU from SET_POSITION_TARGET_LOCAL_NED
        self.position_integrator = np.zeros(3)
        self._steps_per_call = 1
        self.stop_event = threading.Event()
        self.last_gcs_heartbeat_t: float | None = None  # vehicle time of the last GCS HEARTBEAT
        self.gcs_lost = False
        self.last_gcs_heartbeat_wall = -math.inf
        #: wall time the vehicle last read its link: a silence counts only up to it (after the
        #: process was descheduled, what waits in the socket was sent, just not read yet)
        self.last_receive_wall = time.monotonic()
        if config.gcs_timeout_s:
            self.personality.enable_gcs_failsafe(config.gcs_timeout_s)
        self.after_ack = None  # what a command sends after its COMMAND_ACK
        #: fault injection (sim --fail): the GPS's fix and the estimator's health
        self.gps_ok = True
        self.estimator_ok = True
        self.fault_t: float | None = None  # vehicle time of the first fault
        self.lost_position_at: np.ndarray | None = None  # the true state when it happened
        self._faults_fired: set = set()
        self._wind_base = self.physics.wind.copy()
        self.turbulence = (
            Turbulence(self.config.turbulence_n, self.config.seed)
            if self.config.turbulence_n is not None
            else None
        )
        self.fence_breached = False
        #: the return-to-launch: home (model frame, the ground under the local origin), its height, its stage
        self.home_m = np.array([0.0, 0.0, self.physics.ground_z])
        self.rtl_z = 0.0
        self.rtl_stage = "climb"

    # ------------------------------------------------------------------ the state, for the personalities
    @property
    def x(self) -> np.ndarray:
        return self.physics.x

    @property
    def t(self) -> float:
        return self.physics.t

    @property
    def vehicle(self):
        return self.physics.vehicle

    @property
    def time_boot_ms(self) -> int:
        return int(round(self.t * 1000.0)) & 0xFFFFFFFF  # rounded: t accumulates float steps

    def on_ground(self) -> bool:
        return self.physics.on_ground()

    def landed_state(self) -> int:
        """MAV_LANDED_STATE: on the ground, in the air, or descending in the land mode."""
        if self.on_ground():
            return mavlink.MAV_LANDED_STATE_ON_GROUND
        if self.personality.behaviour(self.mode) == "land":
            return mavlink.MAV_LANDED_STATE_LANDING
        return mavlink.MAV_LANDED_STATE_IN_AIR

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        self.wire.statustext(text, severity)

    def send(self, msg) -> None:
        self.wire.send(msg)

    # ------------------------------------------------------------------ telemetry
    def heartbeat(self) -> None:
        base, custom = self.personality.heartbeat_modes(self.mode, self.armed)
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        self.send(
            self.conn.mav.heartbeat_encode(
                mavlink.MAV_TYPE_QUADROTOR, self.personality.autopilot, base, custom, state
            )
        )

    def send_stream(self, msg_id: int) -> None:
        if msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            return self.heartbeat()
        if msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            sw, caps = self.personality.version()
            return self.send(
                self.conn.mav.autopilot_version_encode(
                    caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x1234
                )
            )
        if msg_id in (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS):
            return self._health(msg_id)
        if msg_id == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT and not self.gps_ok:
            return self.send(
                self.conn.mav.gps_raw_int_encode(self.time_boot_ms * 1000, 1, 0, 0, 0, 9999, 9999, 0, 0, 0)
            )
        msg = self.wire.encode_stream(
            msg_id, self.x, self.time_boot_ms, self.personality.position_available(self), self.landed_state()
        )
        if msg is not None:
            self.send(msg)

    def _health(self, msg_id: int) -> None:
        """The estimator's health in the face's own message: every flag of a good 3D estimate,
        small variances; a lost fix clears the absolute horizontal position, a failed estimator
        reports variances over ArduCopter's FS_EKF_THRESH (0.8) and no position."""
        name = (
            "EKF_STATUS_REPORT" if msg_id == mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT else "ESTIMATOR_STATUS"
        )
        if name != self.personality.health_message:
            return None
        R = mavlink
        flags = R.ESTIMATOR_ATTITUDE | R.ESTIMATOR_VELOCITY_VERT | R.ESTIMATOR_POS_VERT_ABS
        if self.personality.position_available(self):
            flags |= R.ESTIMATOR_VELOCITY_HORIZ | R.ESTIMATOR_POS_HORIZ_REL | R.ESTIMATOR_POS_HORIZ_ABS
            flags |= R.ESTIMATOR_PRED_POS_HORIZ_REL | R.ESTIMATOR_PRED_POS_HORIZ_ABS
        var = 0.05
        if not self.gps_ok:
            flags &= ~(R.ESTIMATOR_POS_HORIZ_ABS | R.ESTIMATOR_PRED_POS_HORIZ_ABS)
            var = 0.5
        if not self.estimator_ok:
            flags &= ~(
                R.ESTIMATOR_POS_HORIZ_ABS | R.ESTIMATOR_VELOCITY_HORIZ | R.ESTIMATOR_PRED_POS_HORIZ_ABS
            )
            var = 1.2
        m = self.conn.mav
        if name == "EKF_STATUS_REPORT":
            return self.send(m.ekf_status_report_encode(flags, var, var, var, var, 0.0))
        return self.send(
            m.estimator_status_encode(self.time_boot_ms * 1000, flags, var, var, var, var, 0, 0, 0.5, 0.5)
        )

    def _telemetry(self) -> None:
        if self.wire.heartbeat_due(self.t):
            self.heartbeat()
        for mid in self.wire.due_streams(self.t):
            self.send_stream(mid)

    # ------------------------------------------------------------------ modes and arming
    def set_mode(self, mode: str, reason: str = "") -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self.setpoint_lost = False
        self.position_target = None
        if self.personality.behaviour(mode) in ("hold", "land", "rtl"):
            self.hold_pos = self.x[[0, 2, 4]].copy()
            self.hold_yaw = float(self.x[10])
        if self.personality.behaviour(mode) == "rtl":
            self.rtl_z = max(float(self.x[4]), self.physics.ground_z + autopilot.RTL_ALT_M)
            self.rtl_stage = "climb"
        self.counters["mode_changes"] += 1
        if reason:
            self.statustext(reason)

    def arm(self, armed: bool, by: int) -> None:
        self.armed = armed
        self.armed_by = by if armed else None
        if armed:
            self.armed_t = self.t
            self.setpoint = np.array([0.0, 0.0, 0.0, float(self.x[10])])
            self.counters["armed"] += 1
        elif not self.personality.keeps_mode_when_disarmed:
            self.set_mode(self.personality.boot_mode)

    # ------------------------------------------------------------------ physics
    def _current_setpoint(self) -> np.ndarray:
        """The attitude-plant setpoint now, the thrust as the face's motors deliver it (spool-up)."""
        sp = self._mode_setpoint()
        f = self.personality.spool_factor(self.t - self.armed_t) if self.armed else 1.0
        if f < 1.0:
            sp = sp.copy()
            sp[0] *= f
        return sp

    def _mode_setpoint(self) -> np.ndarray:
        beh = self.personality.behaviour(self.mode)
        if beh == "offboard" and self.setpoint_lost:
            beh = "hold"  # a stack that stays in its guided mode levels and holds
        if not self.armed:
            return self.setpoint
        if beh == "offboard":
            if self.position_target is None:
                return self.personality.attitude_target_thrust(self.setpoint, self)
            self.ff[:] = 0.0
            self.attitude_on = 1.0
            p, v, a, yaw = self.position_target
            return autopilot.track_setpoint(
                self.x,
                p,
                v,
                a,
                yaw,
                self.vehicle,
                self.position_integrator,
                self.physics.h * self._steps_per_call,
            )
        if beh == "rtl":
            self.ff[:] = 0.0
            self.attitude_on = 1.0
            target, self.rtl_stage = autopilot.rtl_target(self.x, self.home_m, self.rtl_z, self.rtl_stage)
            climb = -autopilot.LAND_SPEED_M_S if self.rtl_stage == "land" else None
            return autopilot.hold_setpoint(self.x, target, self.hold_yaw, self.vehicle, climb_rate_m_s=climb)
        if beh in ("hold", "land"):
            self.ff[:] = 0.0
            self.attitude_on = 1.0
            climb = -autopilot.LAND_SPEED_M_S if beh == "land" else None
            return autopilot.hold_setpoint(
                self.x,
                self.hold_pos,
                self.hold_yaw,
                self.vehicle,
                climb_rate_m_s=climb,
                blind=self.lost_position_at is not None,
            )
        return np.array([0.0, 0.0, 0.0, float(self.x[10])])  # manual: motors idle

    def step_to(self, t_target: float) -> None:
        """Advance physics to ``t_target`` (sim s), emitting telemetry at its due times."""
        ph = self.physics
        while ph.t + ph.h <= t_target + 1e-12:
            n = ph.steps_until(min(self.wire.next_event_t(), t_target))
            self._steps_per_call = n
            ph.advance(n, self._current_setpoint(), self.ff, self.attitude_on, self.armed)
            self._timers()
            self._telemetry()

    def _faults(self) -> None:
        """The injected faults (sim --fail, --wind-gust) and what the stack does about them:
        its estimator failsafe lands ``estimator_failsafe_s`` after a lost fix or a failed
        estimator; a breached fence switches to the fence's mode."""
        for kind, t in self.config.faults:
            if self.t >= t and (kind, t) not in self._faults_fired:
                self._faults_fired.add((kind, t))
                self.fault_t = self.t if self.fault_t is None else self.fault_t
                if self.lost_position_at is None:  # the truth where the position was lost (tests' drift)
                    self.lost_position_at = self.x.copy()
                self.wire.estimate.lose_position(self.time_boot_ms, self.x)
                if kind == "gps":
                    self.gps_ok = False
                    self.statustext("GPS 1: lost fix", mavlink.MAV_SEVERITY_CRITICAL)
                else:
                    self.estimator_ok = False
                    self.statustext("EKF variance", mavlink.MAV_SEVERITY_CRITICAL)
        p = self.personality
        if (
            self.fault_t is not None
            and self.armed
            and not self.on_ground()
            and p.behaviour(self.mode) != "land"
            and self.t - self.fault_t >= p.estimator_failsafe_s
        ):
            self.set_mode(p.land_mode, f"EKF failsafe: {p.land_mode}")
        g = self.config.gust
        extra = np.zeros(3)
        if g is not None and g[0] <= self.t < g[0] + g[1]:
            extra = extra + np.asarray(g[2:5], float)
        if self.turbulence is not None:
            extra = extra + self.turbulence.force(self.t)
        if g is not None or self.turbulence is not None:
            self.physics.wind[:] = self._wind_base + extra
        fence = p.fence()
        if fence is not None and self.armed and not self.fence_breached and not self.on_ground():
            radius, ceiling, mode = fence
            if math.hypot(self.x[0] - self.home_m[0], self.x[2] - self.home_m[1]) > radius or (
                self.x[4] - self.home_m[2] > ceiling
            ):
                self.fence_breached = True
                self.set_mode(mode, f"Fence breached: {mode}")

    def _timers(self) -> None:
        gcs_loss_timer(self)
        self._faults()
        self.missions.tick()
        beh = self.personality.behaviour(self.mode)
        if (
            beh == "offboard"
            and not self.setpoint_lost
            and self.t - self.last_target_t > self.personality.setpoint_timeout_s()
            and self.last_receive_wall - self.last_target_wall > SETPOINT_LOSS_WALL_FLOOR_S
        ):
            self.counters["failsafe"] += 1
            self.setpoint_lost = True
            self.hold_pos = self.x[[0, 2, 4]].copy()
            self.hold_yaw = float(self.x[10])
            self.personality.on_setpoint_loss(self)
        if (beh == "land" or (beh == "rtl" and self.rtl_stage == "land")) and self.armed:
            if self.on_ground():
                self.landed_since = self.t if self.landed_since is None else self.landed_since
                if self.t - self.landed_since > 1.0:
                    self.arm(False, 0)
                    self.statustext("landed, disarmed", mavlink.MAV_SEVERITY_INFO)
            else:
                self.landed_since = None

    # ------------------------------------------------------------------ receiving
    def on_HEARTBEAT(self, msg) -> None:
        if msg.type == mavlink.MAV_TYPE_GCS and self.personality.watches_gcs(msg.get_srcSystem()):
            self.last_gcs_heartbeat_t = self.t
            self.last_gcs_heartbeat_wall = time.monotonic()
            self.gcs_lost = False

    def handle(self, msg) -> None:
        """Dispatch one received message to its ``on_<TYPE>`` handler.

        Garbage is counted (``bad_data``), a message with a NaN or infinite field is dropped
        and counted (``rejected_nonfinite``; a command is DENIED when a parameter it uses is
        not finite), a message type without a handler is counted (``ignored``).  A handler's own exception is a bug and propagates.
        """
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.counters["bad_data"] += 1
            return
        self.counters["rx_" + kind] += 1
        if kind.startswith("MISSION_") and self.missions.handle(
            msg
        ):  # NaN params are MAVLink's "unchanged" in items
            return
        h = getattr(self, "on_" + kind, None)
        if h is None:
            self.counters["ignored"] += 1
            return
        if kind not in ("COMMAND_LONG", "COMMAND_INT", "PARAM_SET") and not finite_fields(msg):
            # (a command's unused params may be NaN by the MAVLink convention: carry_out checks the ones it
            # uses; a PARAM_SET is answered with the value unchanged)
            self.counters["rejected_nonfinite"] += 1
            return
        h(msg)

    def on_REQUEST_DATA_STREAM(self, msg) -> None:
        """Another station's stream-group request: every message of the group that the face
        streams gets the rate asked (0 or stop: off), as ArduPilot does; a face without groups
        ignores it (PX4)."""
        if msg.target_system not in (0, self.system_id):
            self.counters["not_for_us"] += 1
            return
        groups = self.personality.data_stream_groups
        if msg.req_stream_id == mavlink.MAV_DATA_STREAM_ALL:
            ids = [m for g in groups.values() for m in g]
        else:
            ids = list(groups.get(msg.req_stream_id, ()))
        if not ids:
            self.counters["ignored"] += 1
            return
        rate = float(msg.req_message_rate) if msg.start_stop else 0.0
        for mid in ids:
            self.wire.set_interval(
                mid, 1e6 / rate if rate > 0 else -1.0, self.t, self.personality.streams_share_phase
            )
        self.counters["data_stream_requests"] += 1

    def ack(self, msg, result: int) -> None:
        self.counters[f"ack_{result}"] += 1
        self.send(
            self.conn.mav.command_ack_encode(
                msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()
            )
        )

    def on_COMMAND_INT(self, msg) -> None:
        self.on_COMMAND_LONG(msg)

    def on_COMMAND_LONG(self, msg) -> None:
        if not self.personality.target_ok(msg.target_system, msg.target_component, self):
            self.counters["not_for_us"] += 1
            return
        self.counters["commands"] += 1
        self.counters[f"cmd_{msg.command}"] += 1
        self.after_ack = None
        self.ack(msg, carry_out(self, msg))
        if self.after_ack is not None:  # the answer to a request follows its ack
            self.after_ack()

    def request_mode(self, mode: str | None) -> int:
        if mode is None:
            return mavlink.MAV_RESULT_DENIED
        res, why = self.personality.can_enter(mode, self)
        if res != mavlink.MAV_RESULT_ACCEPTED:
            self.statustext(f"{mode} refused: {why}")
            return res
        if self.personality.behaviour(mode) == "offboard":
            self.last_target_t = max(self.last_target_t, self.t)  # the timeout counts from entry
            self.last_target_wall = max(self.last_target_wall, time.monotonic())
        self.set_mode(mode)
        return mavlink.MAV_RESULT_ACCEPTED

    def on_SET_MODE(self, msg) -> None:
        if msg.target_system not in (0, self.system_id):
            return
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self.request_mode(self.personality.mode_from_set_mode(msg.custom_mode))

    def _target_admitted(self, msg) -> bool:
        """A setpoint message for us from the ground station that armed us (counted otherwise)."""
        if not self.personality.target_ok(msg.target_system, msg.target_component, self):
            self.counters["not_for_us"] += 1
            return False
        if self.armed_by is not None and msg.get_srcSystem() != self.armed_by:
            self.counters["targets_foreign"] += 1
            return False
        self.target_times.append(self.t)
        return True

    def _follow(self, acceptable: bool, rejected: str, accepted: str) -> bool:
        """Take an admitted setpoint when it is acceptable and the vehicle is in its offboard mode."""
        if not acceptable:
            self.counters[rejected] += 1
            return False
        if self.personality.behaviour(self.mode) != "offboard":
            self.counters["targets_not_offboard"] += 1
            return False
        self.counters[accepted] += 1
        self.last_target_t = self.t
        self.last_target_wall = time.monotonic()
        self.setpoint_lost = False
        return True

    def on_SET_ATTITUDE_TARGET(self, msg) -> None:
        if not self._target_admitted(msg):
            return
        ok, _ = self.personality.accepts_target(msg, self)
        if not self._follow(ok, "targets_rejected", "targets"):
            return
        self.position_target = None
        mask = msg.type_mask
        q = np.array(msg.q, float)
        if not mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            roll, pitch, yaw = frames.quaternion_to_euler(q / max(np.linalg.norm(q), 1e-9))
            self.setpoint[1:] = frames.frd_euler_to_flu(roll, pitch, yaw)
            self.attitude_on = 1.0
        else:
            self.attitude_on = 0.0
        rates = frames.frd_euler_to_flu(msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
        for i, used in enumerate(self.personality.rate_mask(mask)):
            self.ff[i] = rates[i] if used else 0.0
        if not mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            self.setpoint[0] = self.personality.thrust_newton(float(msg.thrust), self)

    def on_SET_POSITION_TARGET_LOCAL_NED(self, msg) -> None:
        """Position + velocity + acceleration (+ yaw) targets in MAV_FRAME_LOCAL_NED, followed
        in the offboard mode by the face's position controller (:func:`autopilot.track_setpoint`)."""
        if not self._target_admitted(msg):
            return
        full = (
            msg.coordinate_frame == mavlink.MAV_FRAME_LOCAL_NED
            and not msg.type_mask & 0b111
            and not msg.type_mask & 512
        )
        if not self._follow(
            full, "position_targets_rejected", "position_targets"
        ):  # only full position targets, no force
            return
        mask = msg.type_mask
        zero = np.zeros(3)
        p = frames.ned_to_nwu((msg.x, msg.y, msg.z))
        v = zero if mask & 0b111000 else frames.ned_to_nwu((msg.vx, msg.vy, msg.vz))
        a = zero if mask & 0b111000000 else frames.ned_to_nwu((msg.afx, msg.afy, msg.afz))
        yaw = float(self.x[10]) if mask & 1024 else -float(msg.yaw)
        if self.position_target is None:
            self.position_integrator[:] = 0.0
        self.position_target = (p, v, a, yaw)

    def on_TIMESYNC(self, msg) -> None:
        if msg.tc1 == 0:
            self.send(self.conn.mav.timesync_encode(int(self.t * 1e9), msg.ts1))

    def on_PARAM_REQUEST_LIST(self, msg) -> None:
        self.wire.param_list(self.personality.params, self.personality.param_bytewise)

    def on_PARAM_REQUEST_READ(self, msg) -> None:
        self.wire.param_read(self.personality.params, msg, self.personality.param_bytewise)

    def on_PARAM_SET(self, msg) -> None:
        param_set(self, msg)

    # ------------------------------------------------------------------ main loop
    def _receive(self) -> None:
        self.last_receive_wall = time.monotonic()
        for msg in self.wire.receive(self.t):
            self.handle(msg)

    def run(self, duration_s: float | None = None) -> None:
        """Run until :meth:`stop` (or ``duration_s`` of simulated time)."""
        sock = self.wire.fileno()
        wall0 = time.monotonic()
        t0 = self.t
        speed = self.config.speed
        h = self.physics.h
        self._telemetry()
        last_iter = time.monotonic()
        while not self.stop_event.is_set():
            now = time.monotonic()
            gap_ms = (now - last_iter) * 1e3
            last_iter = now
            if gap_ms > self.counters["max_loop_gap_ms"]:
                self.counters["max_loop_gap_ms"] = int(gap_ms)
            if gap_ms > 20:
                self.counters["loop_gaps_over_20ms"] += 1
            target = t0 + (now - wall0) * speed
            if duration_s is not None:
                target = min(target, duration_s)
            self.step_to(target)
            self._receive()
            self.wire.flush()
            if duration_s is not None and self.t + h > duration_s:
                break
            wait = self.wire.next_wakeup_s(min(max(0.0, (self.t + h - target) / speed), 0.002))
            if sock is not None and wait > 0:
                select.select([sock], [], [], wait)
        self.wire.close()

    def stop(self) -> None:
        self.stop_event.set()

    def signing_rejects(self) -> int:
        return self.wire.signing_rejects()
