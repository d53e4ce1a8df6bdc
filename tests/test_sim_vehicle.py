import os
import socket
import time

import numpy as np
import pytest

from gcs_regulator.theory.frames import euler_to_quaternion
from gcs_regulator.link.gcs import GroundLink
from gcs_regulator.link.mavlink import mavlink
from sim.personality import FACE_HOVER_THRUST
from simtools import arm_offboard, stream_attitude, vehicle_in_thread, vehicle_process

pytestmark = pytest.mark.network
HOVER = FACE_HOVER_THRUST  # every face's vehicle hovers at this normalised thrust


def test_heartbeat_contents():
    with vehicle_in_thread() as (link, veh):
        hb = link.heartbeat
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert (
            hb.autopilot == mavlink.MAV_AUTOPILOT_GENERIC
        )  # not INVALID: ground software treats it as an autopilot
        assert hb.get_srcSystem() == 1 and hb.get_srcComponent() == 1
        assert hb.base_mode & mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        assert not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert hb.system_status == mavlink.MAV_STATE_STANDBY
        link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
        t0 = link.counts["HEARTBEAT"]
        deadline = time.monotonic() + 3
        while link.counts["HEARTBEAT"] < t0 + 2 and time.monotonic() < deadline:
            link.poll(0.05)
        assert link.heartbeat.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        assert link.heartbeat.system_status == mavlink.MAV_STATE_ACTIVE


@pytest.mark.parametrize("rate_hz", [20.0, 100.0])
def test_message_interval_rate(rate_hz):
    with vehicle_in_thread(speed=2.0) as (link, veh):
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, rate_hz)
        link.poll(0.2)
        stamps = []
        end = time.monotonic() + 1.5
        while time.monotonic() < end:
            for m in link.poll(0.01):
                if m.get_type() == "ATTITUDE":
                    stamps.append(m.time_boot_ms)
        span = (stamps[-1] - stamps[0]) / 1000.0
        measured = (len(stamps) - 1) / span
        assert abs(measured - rate_hz) / rate_hz < 0.10
        # consecutive samples are one interval apart in the vehicle's clock
        assert np.median(np.diff(stamps)) == pytest.approx(1000.0 / rate_hz, abs=1.0)


def test_a_stream_joins_the_schedule_of_its_interval_only_on_the_ardupilot_face():
    """ArduPilot sends the messages of one interval together (a deferred-message bucket per
    interval, GCS_MAVLINK::set_ap_message_interval): ATTITUDE and ATTITUDE_QUATERNION (the face
    sends no position before its EKF origin) asked for at 50 Hz 7 ms apart carry the same
    time_boot_ms.  The other faces start each stream when it is asked for (PX4's streams keep
    their own phases): LOCAL_POSITION_NED asked for 7 ms after ATTITUDE runs 7 ms behind it."""
    A, Q, P = (
        mavlink.MAVLINK_MSG_ID_ATTITUDE,
        mavlink.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
        mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    )
    with vehicle_in_thread(autopilot="ardupilot") as (link, veh):
        link.set_message_interval(A, 50)
        time.sleep(0.007)
        link.set_message_interval(Q, 50)
        stamps = {"ATTITUDE": [], "ATTITUDE_QUATERNION": []}
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            for m in link.poll(0.01):
                if m.get_type() in stamps:
                    stamps[m.get_type()].append(m.time_boot_ms)
        att, quat = set(stamps["ATTITUDE"][5:-5]), set(stamps["ATTITUDE_QUATERNION"])
        assert len(att) > 30 and att <= quat
    from sim.vehicle import SimConfig, SimVehicle

    for face, shared in (("builtin", False), ("px4", False), ("ardupilot", True)):
        veh = SimVehicle(SimConfig(url="udpout:127.0.0.1:9", autopilot=face))  # never run: the schedule only
        try:
            assert veh.personality.streams_share_phase == shared
            veh.wire.set_interval(A, 20000, 1.000, veh.personality.streams_share_phase)
            veh.wire.set_interval(P, 20000, 1.007, veh.personality.streams_share_phase)
            assert veh.wire.streams[P] == [0.02, 1.000 if shared else 1.007]
            veh.wire.set_interval(
                P, 40000, 1.011, veh.personality.streams_share_phase
            )  # no stream runs at 25 Hz: starts now
            assert veh.wire.streams[P] == [0.04, 1.011]
        finally:
            veh.wire.close()


def test_every_command_long_is_acked():
    cmds = [
        mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
        mavlink.MAV_CMD_REQUEST_MESSAGE,
        31337,
        mavlink.MAV_CMD_NAV_TAKEOFF,
        mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
        mavlink.MAV_CMD_DO_SET_MODE,
        mavlink.MAV_CMD_NAV_LAND,
        mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION,
    ]
    with vehicle_in_thread() as (link, veh):
        results = {
            c: link.command(c, 148 if c == mavlink.MAV_CMD_REQUEST_MESSAGE else 0, timeout=2.0) for c in cmds
        }
        assert results[31337] == mavlink.MAV_RESULT_UNSUPPORTED
        assert results[mavlink.MAV_CMD_NAV_LAND] == mavlink.MAV_RESULT_DENIED  # not armed
        assert results[mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES] == mavlink.MAV_RESULT_ACCEPTED
        link.poll(0.2)
        assert link.counts.get("AUTOPILOT_VERSION", 0) >= 2
        assert veh.counters["commands"] == veh.counters["sent_COMMAND_ACK"] == len(cmds)


def _settle(link, seconds):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.poll(0.02)


def test_roll_moves_east_pitch_moves_south():
    with vehicle_in_thread(speed=4.0, start_nwu=(0, 0, 5, 0), ground_z_m=0.0) as (link, veh):
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50)
        arm_offboard(link, thrust=HOVER)
        q_roll = euler_to_quaternion(0.1, 0.0, 0.0)  # FRD roll right, NED
        stream_attitude(link, 0.5, q_roll, HOVER / np.cos(0.1))
        p = link.latest["LOCAL_POSITION_NED"]
        assert p.vy > 0.3 and abs(p.vx) < 0.05  # +east
        stream_attitude(link, 0.5, (1, 0, 0, 0), HOVER)
        q_pitch = euler_to_quaternion(0.0, 0.1, 0.0)  # FRD pitch up
        vx0 = link.latest["LOCAL_POSITION_NED"].vx
        stream_attitude(link, 0.5, q_pitch, HOVER / np.cos(0.1))
        assert link.latest["LOCAL_POSITION_NED"].vx < vx0 - 0.3  # nose up: backwards (-north)


def test_setpoint_loss_failsafe():
    with vehicle_in_thread(speed=2.0, start_nwu=(0, 0, 5, 0), ground_z_m=0.0) as (link, veh):
        arm_offboard(link, thrust=HOVER)
        stream_attitude(link, 0.3, (1, 0, 0, 0), HOVER)
        assert veh.mode == "OFFBOARD"
        t_stop = veh.t
        _settle(link, 0.6)  # 1.2 s of vehicle time > 0.5 s timeout
        assert veh.mode == "HOLD" and veh.counters["failsafe"] == 1
        assert any("setpoint lost" in s for s in link.statustexts)
        deadline = time.monotonic() + 2.0  # the next 1 Hz heartbeat shows the new mode
        while link.heartbeat.custom_mode != 2 and time.monotonic() < deadline:
            link.poll(0.05)
        assert link.heartbeat.custom_mode == 2
        z = link.latest["LOCAL_POSITION_NED"].z
        _settle(link, 0.5)
        assert abs(link.latest["LOCAL_POSITION_NED"].z - z) < 0.05  # holds altitude
        # it does not return to offboard by itself when setpoints resume
        stream_attitude(link, 0.2, (1, 0, 0, 0), HOVER)
        assert veh.mode == "HOLD"
        assert veh.t - t_stop > 0.5


def test_signing_required():
    key = os.urandom(32)
    # unsigned ground station: commands dropped and counted, heartbeat still seen
    with vehicle_in_thread(signing_key=key) as (link, veh):
        res = None
        try:
            res = link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=1.0)
        except TimeoutError:
            pass
        assert res is None and not veh.armed
        assert veh.signing_rejects() >= 2
    with vehicle_in_thread(signing_key_gcs=key, signing_key=key) as (link, veh):
        assert link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        assert veh.armed


def test_setpoints_only_from_the_arming_system():
    with vehicle_in_thread(speed=2.0, start_nwu=(0, 0, 5, 0), ground_z_m=0.0) as (link, veh):
        arm_offboard(link, thrust=HOVER)
        mav = link.conn.mav
        own = mav.srcSystem
        mav.srcSystem = 77  # another ground station on the same path
        try:
            mav.send(mav.set_attitude_target_encode(0, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 1.0))
        finally:
            mav.srcSystem = own
        _settle(link, 0.1)
        assert veh.counters["targets_foreign"] == 1


def test_garbage_packets_survived():
    with vehicle_in_thread() as (link, veh):
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        addr = veh.conn.port.getsockname()
        rng = np.random.default_rng(0)
        for i in range(10_000):
            n = int(rng.integers(1, 300))
            data = rng.integers(0, 256, n, dtype=np.uint8).tobytes()
            if i % 7 == 0:
                data = b"\xfd" + data  # looks like a MAVLink 2 start
            sock.sendto(data, ("127.0.0.1", addr[1]))
            if i % 500 == 0:
                link.poll(0.001)
        sock.close()
        _settle(link, 0.3)
        assert (
            link.command(mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, timeout=3.0)
            == mavlink.MAV_RESULT_ACCEPTED
        )
        assert veh.counters["bad_data"] > 100


def test_hover_holds_altitude_and_the_test_can_tell():
    with vehicle_in_thread(speed=10.0, start_nwu=(0, 0, 5, 0), ground_z_m=0.0) as (link, veh):
        hover = link.param_get("HOVER_THR")
        assert hover == pytest.approx(HOVER, rel=1e-6)
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50)
        arm_offboard(link, thrust=hover)
        z0 = link.latest["LOCAL_POSITION_NED"].z
        t0 = veh.t
        zs = []
        while veh.t - t0 < 10.0:
            stream_attitude(link, 0.02, (1, 0, 0, 0), hover, rate_hz=100)
            zs.append(link.latest["LOCAL_POSITION_NED"].z)
        assert np.max(np.abs(np.array(zs) - z0)) < 0.01
        t1 = veh.t
        while veh.t - t1 < 10.0:  # 2 % more thrust must show (so the check above can fail)
            stream_attitude(link, 0.02, (1, 0, 0, 0), hover * 1.02, rate_hz=100)
        assert z0 - link.latest["LOCAL_POSITION_NED"].z > 0.05


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_parameters_listed_and_set():
    with vehicle_in_thread() as (link, veh):
        link.send(link.conn.mav.param_request_list_encode(1, 1))
        deadline = time.monotonic() + 5.0
        while link.counts.get("PARAM_VALUE", 0) < len(veh.personality.params) and time.monotonic() < deadline:
            link.poll(0.05)
        _settle(link, 0.2)  # and no more than the list
        assert link.counts["PARAM_VALUE"] == len(veh.personality.params)
        assert link.param_set("RATE_P_RP", 20.0) == 20.0
        assert veh.vehicle.rate_p_roll_pitch_1_s == 20.0
        assert link.param_set("HOVER_THR", 0.5) == pytest.approx(HOVER)  # read-only


def test_timesync_reply():
    with vehicle_in_thread(speed=3.0) as (link, veh):
        _settle(link, 0.2)
        link.send(link.conn.mav.timesync_encode(0, 123456789))
        end = time.monotonic() + 2
        while "TIMESYNC" not in link.latest and time.monotonic() < end:
            link.poll(0.02)
        ts = link.latest["TIMESYNC"]
        assert ts.ts1 == 123456789
        assert ts.tc1 / 1e9 == pytest.approx(veh.t, abs=0.5)  # the vehicle's (simulated) clock


def test_subprocess_vehicle_speaks():
    with vehicle_process("--time-factor", "2") as (link, proc):
        hb = link.wait_heartbeat(10.0)
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20)
        link.wait_for(("LOCAL_POSITION_NED",), 5.0)


def test_fault_injection_loss_and_delay():
    with vehicle_in_thread(loss=0.3, delay_ms=30.0, seed=3) as (link, veh):
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_ATTITUDE, 50.0)
        _settle(link, 1.0)
        assert veh.counters["dropped_out"] > 0
        got = link.counts.get("ATTITUDE", 0)
        sent = veh.counters["sent_ATTITUDE"]
        assert 0.5 * sent < got < 0.9 * sent


def test_listen_mode_answers_whoever_speaks():
    """``sim --listen udpin:H:P``: binds and answers a ground station that speaks first."""
    import subprocess
    import sys

    from gcs_regulator.fly import stop_process

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    proc = subprocess.Popen(
        [sys.executable, "-m", "gcs_regulator.cli", "sim", "--listen", f"udpin:127.0.0.1:{port}", "--quiet"],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        link = GroundLink(f"udpout:127.0.0.1:{port}")  # speaks first (heartbeats) while waiting
        hb = link.wait_heartbeat(15.0)
        assert hb.type == mavlink.MAV_TYPE_QUADROTOR
        assert link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mavlink.MAV_RESULT_ACCEPTED
        link.close()
    finally:
        stop_process(proc)


def _descheduled(send_heartbeats: bool) -> bool:
    """A built-in vehicle on the ground with the GCS-loss failsafe (0.5 s), armed, that is not
    scheduled for 0.7 s of wall time while the station goes on heartbeating (or not): whether it
    is still armed after it steps its clock over the gap and reads its link."""
    import time

    from gcs_regulator.link.gcs import GroundLink
    from gcs_regulator.link.mavlink import local_port
    from sim.config import SimConfig
    from sim.vehicle import SimVehicle

    link = GroundLink("udpin:127.0.0.1:0")
    veh = SimVehicle(SimConfig(url=f"udpout:127.0.0.1:{local_port(link.conn)}", gcs_timeout_s=0.5))
    try:
        veh.step_to(0.1)
        veh.wire.flush()
        link.wait_heartbeat(5.0)
        veh.arm(True, 255)
        for _ in range(3):  # heard: the station is there
            link.gcs_heartbeat()
            time.sleep(0.02)
            veh._receive()
        t0 = time.monotonic()
        while time.monotonic() - t0 < 0.7:  # the vehicle's process is not scheduled
            if send_heartbeats:
                link.gcs_heartbeat()
            time.sleep(0.05)
        veh.step_to(veh.t + 0.7)  # its loop: the clock first ...
        veh._receive()  # ... then the link
        veh.step_to(veh.t + 0.02)
        return veh.armed
    finally:
        veh.wire.close()
        link.close()


def test_a_descheduled_vehicle_does_not_take_the_heartbeats_waiting_in_its_socket_for_a_gcs_loss():
    """The silence counts up to the vehicle's last read of its link: after a scheduling gap the
    heartbeats sent meanwhile are read before any is missed (on a loaded machine the old count
    disarmed the vehicle on its pad before fly's offboard switch)."""
    assert _descheduled(send_heartbeats=True)


def test_a_station_that_is_silent_while_the_vehicle_listens_is_lost():
    """The control: no heartbeat while the vehicle reads its link → the GCS-loss failsafe, which
    on the ground disarms."""
    assert not _descheduled(send_heartbeats=False)
