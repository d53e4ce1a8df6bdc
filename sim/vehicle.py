"""The built-in vehicle: the nonlinear quadrotor with its attitude loop, on MAVLink 2 over UDP.

It behaves like an autopilot on the wire (system 1, component 1): HEARTBEAT at 1 Hz,
telemetry at rates set by MAV_CMD_SET_MESSAGE_INTERVAL, COMMAND_ACK for every command,
arm/disarm, modes (from its :class:`~sim.personality.Personality`), SET_ATTITUDE_TARGET
in the offboard mode, a setpoint-loss failsafe, parameters, TIMESYNC, signing, and fault
injection.  Every timestamp it sends is *simulated* time, so it runs at any ``speed``.
"""

from __future__ import annotations

import collections
import math
import select
import threading
import time
from dataclasses import dataclass, field

import numpy as np

from gcs_regulator import frames
from gcs_regulator.kernels import compiled
from gcs_regulator.link.mavlink import connect, mavlink
from gcs_regulator.vehicle import Vehicle

from . import autopilot
from .personality import make_personality

#: Streams the vehicle can send periodically: message id → (name, default interval s).
STREAMS = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: ("ATTITUDE", 0.1),
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: ("ATTITUDE_QUATERNION", 0.1),
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: ("LOCAL_POSITION_NED", 0.1),
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: ("SYS_STATUS", 1.0),
}
HEARTBEAT_PERIOD_S = 1.0
PAD_RADIUS_M = 0.5
#: Messages PX4 lets through unsigned when signing is required.
UNSIGNED_OK = {mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS, 246, 247}


def _param_name(msg) -> str:
    """A PARAM_* message's param_id as text (pymavlink gives str or bytes, NUL-padded)."""
    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
    return pid.rstrip("\x00")


@dataclass
class SimConfig:
    """How the built-in vehicle runs (CLI flags of ``gcs-regulator sim``)."""

    url: str = "udpout:127.0.0.1:14550"
    speed: float = 1.0
    seed: int = 0
    start_nwu: tuple = (0.0, 0.0, 0.0, 0.0)  # x, y, z (m, model frame), yaw (rad)
    ground_z_m: float | None = None  # ground plane (model frame z); default min(0, start z)
    signing_key: bytes | None = None
    loss: float = 0.0
    delay_ms: float = 0.0  # one-way, in the vehicle's (simulated) time: wall delay = delay_ms / speed
    autopilot: str = "builtin"
    physics_hz: float = 500.0
    wind_force_n: tuple = (0.0, 0.0, 0.0)
    uplink_cut_s: float | None = None  # fault injection: drop everything received after this vehicle time
    position_noise_m: float = 0.0
    attitude_noise_rad: float = 0.0
    system_id: int = 1
    component_id: int = 1
    vehicle: Vehicle = field(default_factory=Vehicle)


class SimVehicle:
    """One simulated vehicle; :meth:`run` is its main loop (call from a thread or a process)."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.vehicle = config.vehicle
        self.system_id = config.system_id
        self.component_id = config.component_id
        self.personality = make_personality(config.autopilot, self.vehicle)
        self.p = self.vehicle.as_array()
        self.rng = np.random.default_rng(config.seed)
        self.x = np.zeros(12)
        sx, sy, sz, syaw = (list(config.start_nwu) + [0.0] * 4)[:4]
        self.x[[0, 2, 4, 10]] = [sx, sy, sz, syaw]
        # The ground plane; a start above it stands on a launch pad (radius PAD_RADIUS_M) there.
        self.ground_z = min(0.0, sz) if config.ground_z_m is None else min(float(config.ground_z_m), sz)
        self.pad = np.array([sx, sy, sz]) if sz > self.ground_z + 1e-9 else None
        self.t = 0.0  # simulated time (s)
        self.steps = 0  # physics steps taken
        self.armed = False
        self.armed_by: int | None = None
        self.mode = self.personality.boot_mode
        self.setpoint = np.array([0.0, 0.0, 0.0, syaw])
        self.ff = np.zeros(3)
        self.attitude_on = 1.0
        self.last_target_t = -math.inf
        self.setpoint_lost = False
        self.target_times: collections.deque = collections.deque(maxlen=64)
        self.hold_pos = self.x[[0, 2, 4]].copy()
        self.hold_yaw = syaw
        self.landed_since: float | None = None
        self.streams = {mid: [period, 0.0] for mid, (_, period) in STREAMS.items()}
        self.next_heartbeat = 0.0
        self.counters = collections.Counter()
        self.saturated = 0
        self.stop_event = threading.Event()
        self._out: collections.deque = collections.deque()
        self._in: collections.deque = collections.deque()
        self.conn = connect(config.url, self.system_id, self.component_id)
        if config.signing_key is not None:
            self.conn.setup_signing(config.signing_key, sign_outgoing=True,
                                    allow_unsigned_callback=lambda mav, msg_id: msg_id in UNSIGNED_OK)
        self._advance = compiled()["advance"]

    # ------------------------------------------------------------------ sending
    def send(self, msg) -> None:
        """Pack (and sign) a message, then drop/delay it as the fault injection says."""
        buf = msg.pack(self.conn.mav)
        self.conn.mav.seq = (self.conn.mav.seq + 1) % 256
        self.counters["sent"] += 1
        self.counters["sent_" + msg.get_type()] += 1
        if self.config.loss > 0 and self.rng.random() < self.config.loss:
            self.counters["dropped_out"] += 1
            return
        if self.config.delay_ms > 0:
            self._out.append((time.monotonic() + self.config.delay_ms / 1e3 / self.config.speed, buf))
        else:
            self.conn.write(buf)

    def _flush(self) -> None:
        now = time.monotonic()
        while self._out and self._out[0][0] <= now:
            self.conn.write(self._out.popleft()[1])

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        self.send(self.conn.mav.statustext_encode(severity, text.encode()[:50]))

    @property
    def time_boot_ms(self) -> int:
        return int(round(self.t * 1000.0)) & 0xFFFFFFFF  # rounded: t accumulates float steps

    def heartbeat(self) -> None:
        base, custom = self.personality.heartbeat_modes(self.mode, self.armed)
        state = mavlink.MAV_STATE_ACTIVE if self.armed else mavlink.MAV_STATE_STANDBY
        self.send(self.conn.mav.heartbeat_encode(mavlink.MAV_TYPE_QUADROTOR, self.personality.autopilot, base, custom, state))

    def send_stream(self, msg_id: int) -> None:
        m = self.conn.mav
        x = self.x.copy()
        if self.config.position_noise_m > 0:
            x[[0, 2, 4]] += self.rng.normal(scale=self.config.position_noise_m, size=3)
        if self.config.attitude_noise_rad > 0:
            x[[6, 8, 10]] += self.rng.normal(scale=self.config.attitude_noise_rad, size=3)
        pos, vel, eul, rates = frames.mavlink_from_state(x)
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            self.send(m.attitude_encode(self.time_boot_ms, *eul, *rates))
        elif msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            q = frames.euler_to_quaternion(*eul)
            self.send(m.attitude_quaternion_encode(self.time_boot_ms, *q, *rates))
        elif msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            if self.personality.position_available(self):
                self.send(m.local_position_ned_encode(self.time_boot_ms, *pos, *vel))
        elif msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            sensors = mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
            drop = int(self.counters["dropped_in"] * 10000 / max(1, self.counters["received"]))
            self.send(m.sys_status_encode(sensors, sensors, sensors, 100, 12600, -1, -1, min(drop, 10000), self.counters["bad_data"] & 0xFFFF, 0, 0, 0, 0))
        elif msg_id == mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            sw, caps = self.personality.version()
            self.send(m.autopilot_version_encode(caps, sw, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x1234))
        elif msg_id == mavlink.MAVLINK_MSG_ID_HEARTBEAT:
            self.heartbeat()

    def _telemetry(self) -> None:
        if self.t + 1e-9 >= self.next_heartbeat:
            self.heartbeat()
            self.next_heartbeat += HEARTBEAT_PERIOD_S
        for mid, s in self.streams.items():
            period, due = s
            if period > 0 and self.t + 1e-9 >= due:
                self.send_stream(mid)
                s[1] = due + period if due + period > self.t else self.t + period

    def next_event_t(self) -> float:
        due = [self.next_heartbeat] + [s[1] for s in self.streams.values() if s[0] > 0]
        return min(due)

    # ------------------------------------------------------------------ modes and arming
    def set_mode(self, mode: str, reason: str = "") -> None:
        if mode == self.mode:
            return
        self.mode = mode
        self.setpoint_lost = False
        beh = self.personality.behaviour(mode)
        if beh in ("hold", "land"):
            self.hold_pos = self.x[[0, 2, 4]].copy()
            self.hold_yaw = float(self.x[10])
        self.counters["mode_changes"] += 1
        if reason:
            self.statustext(reason)

    def arm(self, armed: bool, by: int) -> None:
        self.armed = armed
        self.armed_by = by if armed else None
        if armed:
            self.setpoint = np.array([0.0, 0.0, 0.0, float(self.x[10])])
            self.counters["armed"] += 1
        else:
            self.set_mode(self.personality.boot_mode)

    def support_z(self) -> float:
        """Height of what is under the vehicle: its launch pad, or the ground plane."""
        if self.pad is not None and math.hypot(self.x[0] - self.pad[0], self.x[2] - self.pad[1]) <= PAD_RADIUS_M and self.x[4] >= self.pad[2] - 0.05:
            return float(self.pad[2])
        return self.ground_z

    def on_ground(self) -> bool:
        return self.x[4] <= self.support_z() + 1e-6 and abs(self.x[5]) < 1e-6

    # ------------------------------------------------------------------ physics
    def _current_setpoint(self) -> np.ndarray:
        beh = self.personality.behaviour(self.mode)
        if beh == "offboard" and self.setpoint_lost:
            beh = "hold"  # a stack that stays in its guided mode levels and holds
        if not self.armed:
            return self.setpoint
        if beh == "offboard":
            return self.setpoint
        if beh in ("hold", "land"):
            self.ff[:] = 0.0
            self.attitude_on = 1.0
            climb = -autopilot.LAND_SPEED_M_S if beh == "land" else None
            return autopilot.hold_setpoint(self.x, self.hold_pos, self.hold_yaw, self.vehicle, climb_rate_m_s=climb)
        return np.array([0.0, 0.0, 0.0, float(self.x[10])])  # manual: motors idle

    def step_to(self, t_target: float) -> None:
        """Advance physics to ``t_target`` (sim s), emitting telemetry at its due times."""
        h = 1.0 / self.config.physics_hz
        wind = np.asarray(self.config.wind_force_n, float)
        while self.t + h <= t_target + 1e-12:
            nxt = min(self.next_event_t(), t_target)
            n = int(max(1, min(10, math.floor((nxt - self.t) / h + 1e-9))))
            v = self._current_setpoint()
            self.saturated = self._advance(self.x, np.asarray(v, float), self.ff, self.attitude_on, self.armed, self.p, h, n, self.support_z(), wind)
            self.steps += n
            self.t = self.steps * h  # from an integer count: no drift
            self._timers()
            self._telemetry()

    def _timers(self) -> None:
        beh = self.personality.behaviour(self.mode)
        if beh == "offboard" and not self.setpoint_lost and self.t - self.last_target_t > self.personality.setpoint_timeout_s():
            self.counters["failsafe"] += 1
            self.setpoint_lost = True
            self.hold_pos = self.x[[0, 2, 4]].copy()
            self.hold_yaw = float(self.x[10])
            self.personality.on_setpoint_loss(self)
        if beh == "land" and self.armed:
            if self.on_ground():
                self.landed_since = self.t if self.landed_since is None else self.landed_since
                if self.t - self.landed_since > 1.0:
                    self.arm(False, 0)
                    self.statustext("landed, disarmed", mavlink.MAV_SEVERITY_INFO)
            else:
                self.landed_since = None

    # ------------------------------------------------------------------ receiving
    def _receive(self) -> None:
        while True:
            try:
                msg = self.conn.recv_msg()
            except Exception:  # noqa: BLE001 - a malformed packet must never stop the vehicle
                self.counters["bad_data"] += 1
                continue
            if msg is None:
                break
            self.counters["received"] += 1
            if self.config.uplink_cut_s is not None and self.t >= self.config.uplink_cut_s:
                self.counters["dropped_uplink_cut"] += 1
                continue
            if self.config.loss > 0 and self.rng.random() < self.config.loss:
                self.counters["dropped_in"] += 1
                continue
            if self.config.delay_ms > 0:
                self._in.append((time.monotonic() + self.config.delay_ms / 1e3 / self.config.speed, msg))
            else:
                self.handle(msg)
        now = time.monotonic()
        while self._in and self._in[0][0] <= now:
            self.handle(self._in.popleft()[1])

    def handle(self, msg) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            self.counters["bad_data"] += 1
            return
        self.counters["rx_" + kind] += 1
        h = getattr(self, "on_" + kind, None)
        if h is None:
            self.counters["ignored"] += 1
            return
        try:
            h(msg)
        except Exception:  # noqa: BLE001 - a message with absurd fields is dropped, counted
            self.counters["bad_data"] += 1

    def ack(self, msg, result: int) -> None:
        self.counters[f"ack_{result}"] += 1
        self.send(self.conn.mav.command_ack_encode(msg.command, result, 0, 0, msg.get_srcSystem(), msg.get_srcComponent()))

    def on_COMMAND_INT(self, msg) -> None:
        self.on_COMMAND_LONG(msg)

    def on_COMMAND_LONG(self, msg) -> None:
        if not self.personality.target_ok(msg.target_system, msg.target_component, self):
            self.counters["not_for_us"] += 1
            return
        self.counters["commands"] += 1
        self.counters[f"cmd_{msg.command}"] += 1
        c = msg.command
        R = mavlink
        if c == R.MAV_CMD_COMPONENT_ARM_DISARM:
            if msg.param1 >= 0.5:
                ok, why = self.personality.can_arm(self)
                if not ok:
                    self.statustext(f"Arming denied: {why}")
                    return self.ack(msg, R.MAV_RESULT_DENIED)
                self.arm(True, msg.get_srcSystem())
                return self.ack(msg, R.MAV_RESULT_ACCEPTED)
            if not self.on_ground() and int(msg.param2) != 21196:
                self.statustext("Disarm denied: in the air (force with 21196)")
                return self.ack(msg, R.MAV_RESULT_DENIED)
            self.arm(False, msg.get_srcSystem())
            return self.ack(msg, R.MAV_RESULT_ACCEPTED)
        if c == R.MAV_CMD_DO_SET_MODE:
            if not int(msg.param1) & R.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return self.ack(msg, R.MAV_RESULT_DENIED)
            return self.ack(msg, self._request_mode(self.personality.mode_from_custom(msg.param2, msg.param3)))
        if c == R.MAV_CMD_NAV_LAND:
            if not self.armed:
                return self.ack(msg, R.MAV_RESULT_DENIED)
            self.set_mode(self.personality.land_mode)
            return self.ack(msg, R.MAV_RESULT_ACCEPTED)
        if c == R.MAV_CMD_SET_MESSAGE_INTERVAL:
            mid, interval = int(msg.param1), msg.param2
            if mid not in self.streams:
                return self.ack(msg, R.MAV_RESULT_DENIED)
            if interval < 0:
                self.streams[mid][0] = 0.0
            else:
                period = STREAMS[mid][1] if interval == 0 else interval / 1e6
                self.streams[mid][0] = period
                self.streams[mid][1] = self.t
            return self.ack(msg, R.MAV_RESULT_ACCEPTED)
        if c == R.MAV_CMD_REQUEST_MESSAGE:
            mid = int(msg.param1)
            if mid in self.streams or mid in (R.MAVLINK_MSG_ID_AUTOPILOT_VERSION, R.MAVLINK_MSG_ID_HEARTBEAT):
                self.ack(msg, R.MAV_RESULT_ACCEPTED)
                return self.send_stream(mid)
            if mid == 300:
                self.ack(msg, R.MAV_RESULT_ACCEPTED)
                return self.send_protocol_version()
            return self.ack(msg, R.MAV_RESULT_UNSUPPORTED)
        if c == R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.ack(msg, R.MAV_RESULT_ACCEPTED)
            return self.send_stream(R.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
        if c == R.MAV_CMD_REQUEST_PROTOCOL_VERSION:
            self.ack(msg, R.MAV_RESULT_ACCEPTED)
            return self.send_protocol_version()
        return self.ack(msg, R.MAV_RESULT_UNSUPPORTED)

    def send_protocol_version(self) -> None:
        from .protocol_version import protocol_version_message

        self.send(protocol_version_message())

    def _request_mode(self, mode: str | None) -> int:
        if mode is None:
            return mavlink.MAV_RESULT_DENIED
        res, why = self.personality.can_enter(mode, self)
        if res != mavlink.MAV_RESULT_ACCEPTED:
            self.statustext(f"{mode} refused: {why}")
            return res
        if self.personality.behaviour(mode) == "offboard":
            self.last_target_t = max(self.last_target_t, self.t)  # the timeout counts from entry
        self.set_mode(mode)
        return mavlink.MAV_RESULT_ACCEPTED

    def on_SET_MODE(self, msg) -> None:
        if msg.target_system not in (0, self.system_id):
            return
        if msg.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
            self._request_mode(self.personality.mode_from_set_mode(msg.custom_mode))

    def on_SET_ATTITUDE_TARGET(self, msg) -> None:
        if not self.personality.target_ok(msg.target_system, msg.target_component, self):
            self.counters["not_for_us"] += 1
            return
        if self.armed_by is not None and msg.get_srcSystem() != self.armed_by:
            self.counters["targets_foreign"] += 1
            return
        self.target_times.append(self.t)
        ok, why = self.personality.accepts_target(msg, self)
        if not ok:
            self.counters["targets_rejected"] += 1
            return
        if self.personality.behaviour(self.mode) != "offboard":
            self.counters["targets_not_offboard"] += 1
            return
        self.counters["targets"] += 1
        self.last_target_t = self.t
        self.setpoint_lost = False
        mask = msg.type_mask
        q = np.array(msg.q, float)
        if not mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            roll, pitch, yaw = frames.quaternion_to_euler(q / max(np.linalg.norm(q), 1e-9))
            phi, th, psi = frames.frd_euler_to_flu(roll, pitch, yaw)
            self.setpoint[1:] = [phi, th, psi]
            self.attitude_on = 1.0
        else:
            self.attitude_on = 0.0
        rates = frames.frd_euler_to_flu(msg.body_roll_rate, msg.body_pitch_rate, msg.body_yaw_rate)
        for i, used in enumerate(self.personality.rate_mask(mask)):
            self.ff[i] = rates[i] if used else 0.0
        if not mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            self.setpoint[0] = self.personality.thrust_newton(float(msg.thrust), self)

    def on_TIMESYNC(self, msg) -> None:
        if msg.tc1 == 0:
            self.send(self.conn.mav.timesync_encode(int(self.t * 1e9), msg.ts1))

    def _param_value(self, name: str, index: int) -> None:
        prm = self.personality.params[name]
        self.send(self.conn.mav.param_value_encode(name.encode(), float(prm.value), prm.type, len(self.personality.params), index))

    def on_PARAM_REQUEST_LIST(self, msg) -> None:
        for i, name in enumerate(self.personality.params):
            self._param_value(name, i)

    def on_PARAM_REQUEST_READ(self, msg) -> None:
        names = list(self.personality.params)
        pid = _param_name(msg)
        if msg.param_index >= 0 and msg.param_index < len(names):
            pid = names[msg.param_index]
        if pid in self.personality.params:
            self._param_value(pid, names.index(pid))

    def on_PARAM_SET(self, msg) -> None:
        if msg.target_system not in (0, self.system_id):
            return
        pid = _param_name(msg)
        names = list(self.personality.params)
        if pid not in self.personality.params:
            self.statustext(f"unknown parameter {pid}")
            return
        prm = self.personality.params[pid]
        if not prm.readonly and math.isfinite(msg.param_value):
            prm.value = float(msg.param_value)
            self._apply_params()
        self._param_value(pid, names.index(pid))

    def _apply_params(self) -> None:
        changes = {}
        for name, (fld, scale) in self.personality.physics_params.items():
            if name in self.personality.params:
                changes[fld] = self.personality.params[name].value * scale
        try:
            self.vehicle = self.vehicle.replace(**changes)
        except ValueError:
            self.counters["bad_params"] += 1
            return
        self.p = self.vehicle.as_array()

    # ------------------------------------------------------------------ main loop
    def run(self, duration_s: float | None = None) -> None:
        """Run until :meth:`stop` (or ``duration_s`` of simulated time)."""
        sock = getattr(self.conn, "port", None)
        wall0 = time.monotonic()
        t0 = self.t
        speed = self.config.speed
        h = 1.0 / self.config.physics_hz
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
            self._flush()
            if duration_s is not None and self.t + h > duration_s:
                break
            wait = max(0.0, (self.t + h - target) / speed)
            wait = min(wait, 0.002)
            if self._out:
                wait = min(wait, max(0.0, self._out[0][0] - time.monotonic()))
            if self._in:
                wait = min(wait, max(0.0, self._in[0][0] - time.monotonic()))
            if sock is not None and wait > 0:
                select.select([sock], [], [], wait)
        self.conn.close()

    def stop(self) -> None:
        self.stop_event.set()

    def signing_rejects(self) -> int:
        s = getattr(self.conn.mav, "signing", None)
        return int(getattr(s, "reject_count", 0) or 0)
