"""The built-in vehicle's side of the wire: MAVLink 2 over UDP with signing, fault injection
(loss, delay, an uplink cut — all in vehicle time), telemetry streams and their encoding,
and the parameter protocol.
"""

from __future__ import annotations

import collections
import math
import time

import numpy as np

from gcs_regulator.theory import frames
from gcs_regulator.link.mavlink import PeerLock, connect, mavlink, param_to_wire

from .estimate import EstimateErrors
from .protocol_version import protocol_version_message

#: Streams the vehicle can send periodically: message id → (name, default interval s).
STREAMS = {
    mavlink.MAVLINK_MSG_ID_ATTITUDE: ("ATTITUDE", 0.1),
    mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: ("ATTITUDE_QUATERNION", 0.1),
    mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED: ("LOCAL_POSITION_NED", 0.1),
    mavlink.MAVLINK_MSG_ID_SYS_STATUS: ("SYS_STATUS", 1.0),
    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: ("EXTENDED_SYS_STATE", 1.0),
    mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: ("GLOBAL_POSITION_INT", 0.2),
    mavlink.MAVLINK_MSG_ID_GPS_RAW_INT: ("GPS_RAW_INT", 1.0),
    mavlink.MAVLINK_MSG_ID_HOME_POSITION: ("HOME_POSITION", 1.0),
    # the estimator's health (ArduPilot's face sends EKF_STATUS_REPORT, the others ESTIMATOR_STATUS)
    mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT: ("EKF_STATUS_REPORT", 1.0),
    mavlink.MAVLINK_MSG_ID_ESTIMATOR_STATUS: ("ESTIMATOR_STATUS", 1.0),
}
#: the sensors and controllers SYS_STATUS reports present, enabled and healthy (MAVSDK's health
#: reads them: gyro/accel/mag calibrated, GPS → global position ok, PREARM_CHECK → armable)
SENSORS = (
    mavlink.MAV_SYS_STATUS_SENSOR_3D_GYRO
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_ACCEL
    | mavlink.MAV_SYS_STATUS_SENSOR_3D_MAG
    | mavlink.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE
    | mavlink.MAV_SYS_STATUS_SENSOR_GPS
    | mavlink.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION
    | mavlink.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    | mavlink.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | mavlink.MAV_SYS_STATUS_PREARM_CHECK
)
POSITION_SENSORS = mavlink.MAV_SYS_STATUS_SENSOR_GPS | mavlink.MAV_SYS_STATUS_PREARM_CHECK
HEARTBEAT_PERIOD_S = 1.0
#: Messages PX4 lets through unsigned when signing is required.
UNSIGNED_OK = {mavlink.MAVLINK_MSG_ID_HEARTBEAT, mavlink.MAVLINK_MSG_ID_RADIO_STATUS, 246, 247}


def param_name(msg) -> str:
    """A PARAM_* message's param_id as text (pymavlink gives str or bytes, NUL-padded)."""
    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
    return pid.rstrip("\x00")


def finite_fields(msg) -> bool:
    """True when every float field of ``msg`` is finite (a NaN or inf field is rejected whole)."""
    for name in msg.get_fieldnames():
        v = getattr(msg, name)
        if isinstance(v, float) and not math.isfinite(v):
            return False
        if isinstance(v, list) and any(isinstance(e, float) and not math.isfinite(e) for e in v):
            return False
    return True


class Wire:
    """One UDP MAVLink endpoint with fault injection; counts everything in ``counters``."""

    def __init__(self, config, counters: collections.Counter, rng: np.random.Generator) -> None:
        self.config = config
        self.counters = counters
        self.rng = rng
        self.estimate = EstimateErrors(config, rng)
        self.conn = connect(config.url, config.system_id, config.component_id)
        #: --listen: locked onto the first peer that speaks valid MAVLink; the rest dropped and counted
        self.peer_lock = PeerLock(self.conn)
        if config.signing_key is not None:
            self.conn.setup_signing(
                config.signing_key,
                sign_outgoing=True,
                allow_unsigned_callback=lambda mav, msg_id: msg_id in UNSIGNED_OK,
            )
        self.mav = self.conn.mav
        self._out: collections.deque = collections.deque()
        self._in: collections.deque = collections.deque()
        self.streams = {mid: [period, 0.0] for mid, (_, period) in STREAMS.items()}
        self.next_heartbeat = 0.0

    # ------------------------------------------------------------------ out
    def send(self, msg) -> None:
        """Pack (and sign) a message, then drop/delay it as the fault injection says."""
        buf = msg.pack(self.mav)
        self.mav.seq = (self.mav.seq + 1) % 256
        self.counters["sent"] += 1
        self.counters["sent_" + msg.get_type()] += 1
        if self._inject(buf, self._out, "dropped_out"):
            self.conn.write(buf)

    def _inject(self, item, delayed: collections.deque, drop_counter: str) -> bool:
        """Fault injection on one packet: False when it is dropped or queued for its delay
        (``delay_ms`` of vehicle time), True when it passes now."""
        if self.config.loss > 0 and self.rng.random() < self.config.loss:
            self.counters[drop_counter] += 1
            return False
        if self.config.delay_ms > 0:
            delayed.append((time.monotonic() + self.config.delay_ms / 1e3 / self.config.speed, item))
            return False
        return True

    def flush(self) -> None:
        """Send the delayed packets that are due."""
        now = time.monotonic()
        while self._out and self._out[0][0] <= now:
            self.conn.write(self._out.popleft()[1])

    def statustext(self, text: str, severity: int = mavlink.MAV_SEVERITY_WARNING) -> None:
        """STATUSTEXT; a text longer than 50 bytes goes out in chunks with one nonzero ``id`` and
        ``chunk_seq`` 0, 1, … (MAVLink 2), the last one shorter than 50 (an empty one if need be)."""
        data = text.encode()
        if len(data) <= 50:
            self.send(self.mav.statustext_encode(severity, data, 0, 0))
            return
        self._statustext_id = getattr(self, "_statustext_id", 0) % 65535 + 1
        chunks = [data[i : i + 50] for i in range(0, len(data), 50)]
        if len(chunks[-1]) == 50:
            chunks.append(b"")
        for seq, chunk in enumerate(chunks[:256]):
            self.send(self.mav.statustext_encode(severity, chunk, self._statustext_id, seq))

    def protocol_version(self) -> None:
        self.send(protocol_version_message())

    # ------------------------------------------------------------------ in
    def receive(self, t: float) -> list:
        """Everything due now: the socket drained (with loss, the uplink cut, the delay queue)."""
        due = []
        while True:
            try:
                msg = self.conn.recv_msg()
            except OSError:  # e.g. ICMP port unreachable surfacing on a udpout socket
                self.counters["recv_errors"] += 1
                break
            if msg is None:
                break
            if not self.peer_lock.locked and msg.get_type() != "BAD_DATA":
                self.peer_lock.lock()
            self.counters["received"] += 1
            if self.config.uplink_cut_s is not None and t >= self.config.uplink_cut_s:
                self.counters["dropped_uplink_cut"] += 1
                continue
            if self._inject(msg, self._in, "dropped_in"):
                due.append(msg)
        now = time.monotonic()
        while self._in and self._in[0][0] <= now:
            due.append(self._in.popleft()[1])
        return due

    def next_wakeup_s(self, wait: float) -> float:
        """``wait`` shortened to the next delayed packet in either direction (s of wall time)."""
        for q in (self._out, self._in):
            if q:
                wait = min(wait, max(0.0, q[0][0] - time.monotonic()))
        return wait

    # ------------------------------------------------------------------ telemetry
    def encode_stream(
        self, msg_id: int, x: np.ndarray, time_boot_ms: int, position_ok: bool, landed_state: int = 0
    ):
        """The telemetry message ``msg_id`` for state ``x`` (model frame), with the sensor noise;
        ``landed_state`` is MAV_LANDED_STATE for EXTENDED_SYS_STATE."""
        m = self.mav
        if msg_id == mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE:
            return m.extended_sys_state_encode(mavlink.MAV_VTOL_STATE_UNDEFINED, landed_state)
        truth, x = x, self.estimate.reported(x, time_boot_ms)
        pos, vel, eul, rates = frames.mavlink_from_state(x)
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE:
            return m.attitude_encode(time_boot_ms, *eul, *rates)
        if msg_id == mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION:
            return m.attitude_quaternion_encode(time_boot_ms, *frames.euler_to_quaternion(*eul), *rates)
        if msg_id == mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED:
            return m.local_position_ned_encode(time_boot_ms, *pos, *vel) if position_ok else None
        if msg_id == mavlink.MAVLINK_MSG_ID_SYS_STATUS:
            healthy = (
                SENSORS if position_ok else SENSORS & ~POSITION_SENSORS
            )  # no fix yet: GPS and pre-arm not healthy
            drop = int(self.counters["dropped_in"] * 10000 / max(1, self.counters["received"]))
            return m.sys_status_encode(
                SENSORS,
                SENSORS,
                healthy,
                100,
                12600,
                -1,
                -1,
                min(drop, 10000),
                self.counters["bad_data"] & 0xFFFF,
                0,
                0,
                0,
                0,
            )
        if msg_id in (
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
            mavlink.MAVLINK_MSG_ID_HOME_POSITION,
        ):
            if not position_ok:
                return None
            # a receiver's velocity is its own (Doppler): the truth's, not the estimate's
            if msg_id == mavlink.MAVLINK_MSG_ID_GPS_RAW_INT:
                vel = frames.mavlink_from_state(truth)[1]
            return self._geodetic(msg_id, pos, vel, eul, time_boot_ms)
        raise ValueError(f"message id {msg_id} is not a telemetry stream")

    def _geodetic(self, msg_id: int, pos, vel, eul, time_boot_ms: int):
        """GLOBAL_POSITION_INT, GPS_RAW_INT or HOME_POSITION about the configured home
        (geodetic ↔ local NED by pymap3d, on the WGS84 ellipsoid)."""
        import pymap3d

        m, c = self.mav, self.config
        lat0, lon0, h0 = c.home_lat_deg, c.home_lon_deg, c.home_alt_m
        if msg_id == mavlink.MAVLINK_MSG_ID_HOME_POSITION:
            q = [1.0, 0.0, 0.0, 0.0]
            return m.home_position_encode(
                int(lat0 * 1e7),
                int(lon0 * 1e7),
                int(h0 * 1000),
                0.0,
                0.0,
                0.0,
                q,
                0.0,
                0.0,
                0.0,
                time_boot_ms * 1000,
            )
        lat, lon, h = pymap3d.ned2geodetic(float(pos[0]), float(pos[1]), float(pos[2]), lat0, lon0, h0)
        if msg_id == mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT:
            hdg = int(round((math.degrees(eul[2]) % 360.0) * 100)) % 36000
            return m.global_position_int_encode(
                time_boot_ms,
                int(round(lat * 1e7)),
                int(round(lon * 1e7)),
                int(round(h * 1000)),
                int(round(-pos[2] * 1000)),
                *(int(round(v * 100)) for v in vel),
                hdg,
            )
        speed = int(round(math.hypot(vel[0], vel[1]) * 100))
        cog = int(round((math.degrees(math.atan2(vel[1], vel[0])) % 360.0) * 100)) % 36000
        return m.gps_raw_int_encode(
            time_boot_ms * 1000,
            3,
            int(round(lat * 1e7)),
            int(round(lon * 1e7)),
            int(round(h * 1000)),
            80,
            120,
            speed,
            cog,
            12,
        )

    def due_streams(self, t: float) -> list[int]:
        """The stream ids due at vehicle time ``t`` (their next due time advanced)."""
        out = []
        for mid, s in self.streams.items():
            period, due = s
            if period > 0 and t + 1e-9 >= due:
                out.append(mid)
                s[1] = due + period if due + period > t else t + period
        return out

    def heartbeat_due(self, t: float) -> bool:
        if t + 1e-9 >= self.next_heartbeat:
            self.next_heartbeat += HEARTBEAT_PERIOD_S
            return True
        return False

    def next_event_t(self) -> float:
        """The next time a heartbeat or a stream is due (s of vehicle time)."""
        return min([self.next_heartbeat] + [s[1] for s in self.streams.values() if s[0] > 0])

    def set_interval(self, msg_id: int, interval_us: float, t: float, share_phase: bool = False) -> bool:
        """MAV_CMD_SET_MESSAGE_INTERVAL: < 0 stops, 0 is the default rate, faster than 1 kHz is
        1 kHz; False for an unknown stream or an interval that is not a finite number.  The
        stream starts now, or with ``share_phase`` on the schedule of a stream already running at
        that interval (sent in the same step, in :data:`STREAMS` order)."""
        if msg_id not in self.streams or not math.isfinite(interval_us):
            return False
        if 0 < interval_us < 1000.0:
            interval_us = 1000.0
        if interval_us < 0:
            self.streams[msg_id][0] = 0.0
            return True
        period = STREAMS[msg_id][1] if interval_us == 0 else interval_us / 1e6
        due = t
        if share_phase:
            due = next(
                (
                    d
                    for mid, (p, d) in self.streams.items()
                    if mid != msg_id and p > 0 and abs(p - period) < 1e-9
                ),
                t,
            )
        self.streams[msg_id][:] = [period, due]
        return True

    # ------------------------------------------------------------------ parameters
    def param_value(self, params: dict, name: str, bytewise: bool = False) -> None:
        prm = params[name]
        value = param_to_wire(prm.value, prm.type, bytewise)
        self.send(
            self.mav.param_value_encode(name.encode(), value, prm.type, len(params), list(params).index(name))
        )

    def param_list(self, params: dict, bytewise: bool = False) -> None:
        for name in params:
            self.param_value(params, name, bytewise)

    def param_read(self, params: dict, msg, bytewise: bool = False) -> None:
        names = list(params)
        pid = param_name(msg)
        if 0 <= msg.param_index < len(names):
            pid = names[msg.param_index]
        if pid in params:
            self.param_value(params, pid, bytewise)

    def signing_rejects(self) -> int:
        s = getattr(self.mav, "signing", None)
        return int(getattr(s, "reject_count", 0) or 0)

    def fileno(self):
        return getattr(self.conn, "port", None)

    def close(self) -> None:
        self.conn.close()
