"""The built-in vehicle's ArduPilot and PX4 faces, and ``fly`` against both."""

import threading
import time

import numpy as np
import pytest

from conftest import PAPER_MISSION, ROOT
from gcs_regulator.errors import LinkError
from gcs_regulator.fly import FlyOptions, fly
from gcs_regulator.link.mavlink import mavlink
from gcs_regulator.log.reader import read_messages
from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.theory.vehicle import Vehicle
from sim.personality import FACE_HOVER_THRUST
from simtools import spawn_mavproxy, stream_attitude, vehicle_in_thread

pytestmark = pytest.mark.network
HOP = str(ROOT / "missions" / "short_hop.toml")
HOVER = FACE_HOVER_THRUST  # every face's vehicle hovers at this normalised thrust


#: the faces' arming-to-motion time: ArduCopter's 2 s arming delay (+ MOT_SPOOL_TIME 0.5 s ramp), PX4's COM_SPOOLUP_TIME
MOTION_AFTER_S = {"ardupilot": 2.0, "px4": 1.0}


def _assert_flown_from_the_ground(s, path, mission, autopilot):
    """Take-off as phases (spool-up → take-off → mission → hover), no motion before the face's
    motors run, no ground contact after take-off, nothing beyond the tilt limit sent, and the
    error after the first dwell below 5 cm."""
    from gcs_regulator.theory.frames import quaternion_to_euler

    assert s.completed, s.reason
    assert s.started_on_ground and s.takeoff_s is not None and s.lead_in_s is not None
    ticks = [m for _, _, m in read_messages(path, topics={"/regulator/tick"})]
    phases = [t["phase"] for t in ticks]
    order = [p for i, p in enumerate(phases) if i == 0 or phases[i - 1] != p]
    # (PX4's 1 s spool-up is over within the 1.2 s of setpoints it needs before OFFBOARD)
    want = (["spool-up"] if autopilot == "ardupilot" else []) + ["takeoff", "mission", "hover"]
    assert [p for p in order if p in ("spool-up", "takeoff", "mission", "hover")] == want, order
    # the vehicle's clock at the arming, at the latest: its last position report before the arming's ACK
    ack_ns = next(
        t
        for _, t, m in read_messages(path, topics={"/mavlink/in/COMMAND_ACK"})
        if m["command"] == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    )
    armed_ms = max(
        m["time_boot_ms"]
        for _, t, m in read_messages(path, topics={"/mavlink/in/LOCAL_POSITION_NED"})
        if t <= ack_ns
    )
    lift = next(t for t in ticks if t["x"][4] > 0.05)
    assert (lift["time_boot_ms"] - armed_ms) / 1000.0 >= MOTION_AFTER_S[autopilot] - 0.1
    assert all(t["x"][4] < 0.02 for t in ticks if t["phase"] == "spool-up")  # the motors are not running yet
    flown = [t for t in ticks if t["phase"] in ("mission", "hover")]
    assert min(t["x"][4] for t in flown) > mission.min_clearance_m - 0.05  # never back to the ground
    sent = [quaternion_to_euler(t["q_wxyz_ned_frd"])[:2] for t in ticks]
    assert (
        max(float(np.arccos(np.cos(r) * np.cos(p))) for r, p in sent) <= mission.vehicle.tilt_limit_rad + 1e-3
    )
    assert s.max_error_after_dwell_m < 0.05 and max(s.waypoint_errors_m) < 0.05


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_short_hop_flown_with_each_profile_autodetected(autopilot, tmp_path):
    path = str(tmp_path / f"{autopilot}.mcap")
    opts = FlyOptions(
        sim=True,
        sim_speed=4.0,
        log_path=path,
        quiet=True,
        hover_s=1.0,
        set_params=True,
        sim_extra=("--autopilot", autopilot),
    )
    s = fly(load_mission(HOP), opts)
    assert s.autopilot == autopilot  # picked from the HEARTBEAT's autopilot field
    _assert_flown_from_the_ground(s, path, load_mission(HOP), autopilot)


@pytest.mark.slow
@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_paper_mission_with_each_profile(autopilot, tmp_path):
    """The paper mission raised by its origin_m, from the ground at home: take-off to 8 m, the
    lead-in to its first waypoint, the four segments, the hover."""
    path = str(tmp_path / "p.mcap")
    s = fly(
        load_mission(PAPER_MISSION),
        FlyOptions(sim=True, sim_speed=4.0, log_path=path, quiet=True, autopilot=autopilot, set_params=True),
    )
    _assert_flown_from_the_ground(s, path, load_mission(PAPER_MISSION).in_vehicle_frame(), autopilot)


def test_the_ardupilot_angle_boost_is_multiplied_out():
    """ArduCopter divides a GUIDED attitude target's throttle by cos(lean) (ATC_ANGLE_BOOST);
    with the boost left on, fly multiplies the thrust by the same cosine: the face then
    delivers exactly the regulator's collective thrust."""
    from gcs_regulator.link.profiles import ArduCopter
    from sim.ardupilot import ArduCopter as Face

    class Core:
        vehicle = Vehicle()
        x = np.zeros(12)

    core = Core()
    core.x[6], core.x[8] = 0.3, -0.2  # roll, pitch (rad)
    tilt = float(np.arccos(np.cos(0.3) * np.cos(-0.2)))
    face = Face(core.vehicle)
    face.params["GUID_OPTIONS"].value = 8
    prof = ArduCopter()
    prof.hover_thrust, prof.angle_boost = face.reported_hover_thrust, True
    want_n = 1.2 * core.vehicle.weight_n
    thrust = prof.thrust(want_n, core.vehicle, tilt)
    assert thrust == pytest.approx(want_n / core.vehicle.weight_n * prof.hover_thrust * np.cos(tilt))
    delivered = face.attitude_target_thrust(
        np.array([face.thrust_newton(thrust, core), 0.3, -0.2, 0.0]), core
    )[0]
    assert delivered == pytest.approx(want_n, rel=1e-9)
    face.params["ATC_ANGLE_BOOST"].value = 0
    assert face.attitude_target_thrust(np.array([want_n, 0, 0, 0]), core)[0] == want_n


def _fly_in_thread_against(veh_kwargs, opts_kwargs, tmp_path):
    from simtools import vehicle_for_fly

    err = s = None
    with vehicle_for_fly(**veh_kwargs) as (url, veh):
        try:
            s = fly(
                load_mission(HOP),
                FlyOptions(connect=url, log_path=str(tmp_path / "n.mcap"), quiet=True, **opts_kwargs),
            )
        except LinkError as exc:
            err = exc
    return veh, s, err


def test_ardupilot_guid_options_clear_refused_nothing_armed(tmp_path):
    veh, s, err = _fly_in_thread_against({"autopilot": "ardupilot", "speed": 4.0}, {}, tmp_path)
    assert (
        err is not None and "GUID_OPTIONS" in str(err) and "bit 3" in str(err) and "--set-params" in str(err)
    )
    assert veh.counters["cmd_400"] == 0 and not veh.armed and veh.counters["targets"] == 0


def test_ardupilot_guided_refused_before_ekf_origin():
    with vehicle_in_thread(autopilot="ardupilot", speed=5.0) as (link, veh):
        link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
        assert "LOCAL_POSITION_NED" not in link.latest
        res = link.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, timeout=2.0)
        assert res == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        link.poll(0.1)
        assert any("EKF has no origin" in t for t in link.statustexts)
        assert (
            link.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 20, timeout=2.0) == mavlink.MAV_RESULT_ACCEPTED
        )  # GUIDED_NOGPS: no position needed
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 10)
        link.wait_for(("LOCAL_POSITION_NED",), timeout=10.0)
        assert veh.t >= 10.0
        assert link.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, timeout=2.0) == mavlink.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 3
        while link.heartbeat.custom_mode != 4 and time.monotonic() < deadline:
            link.poll(0.05)
        assert (
            link.heartbeat.custom_mode == 4
            and link.heartbeat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
        )


def test_ardupilot_thrust_and_type_mask_rules():
    with vehicle_in_thread(autopilot="ardupilot", speed=5.0, start_nwu=(0, 0, 5, 0), ground_z_m=0.0) as (
        link,
        veh,
    ):
        while veh.t < 10.5:
            link.poll(0.05)
        link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
        link.command_ok(mavlink.MAV_CMD_DO_SET_MODE, 1, 4, what="guided")
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 50)
        # GUID_OPTIONS bit 3 clear: thrust 0.5 holds altitude (a climb rate), 0.7 climbs at ~1 m/s
        stream_attitude(link, 0.6, (1, 0, 0, 0), 0.5)
        assert abs(link.latest["LOCAL_POSITION_NED"].vz) < 0.05
        stream_attitude(link, 0.6, (1, 0, 0, 0), 0.7)
        assert link.latest["LOCAL_POSITION_NED"].vz == pytest.approx(-1.0, abs=0.1)
        # THROTTLE_IGNORE rejected, a non-unit quaternion rejected
        n0 = veh.counters["targets_rejected"]
        stream_attitude(link, 0.1, (1, 0, 0, 0), 0.5, mask=0b111 | 64)
        stream_attitude(link, 0.1, (1.01, 0, 0, 0), 0.5)
        assert veh.counters["targets_rejected"] > n0 + 2
        # with bit 3 set the thrust is normalised thrust, hover at MOT_THST_HOVER
        link.param_set("GUID_OPTIONS", 8)
        hover = link.param_get("MOT_THST_HOVER")
        stream_attitude(link, 0.1, (1, 0, 0, 0), hover)
        vz0 = link.latest["LOCAL_POSITION_NED"].vz
        stream_attitude(link, 0.6, (1, 0, 0, 0), hover)  # hover thrust: no vertical acceleration
        assert abs(link.latest["LOCAL_POSITION_NED"].vz - vz0) < 0.05 and abs(vz0) > 0.5


def test_px4_offboard_needs_streaming_first():
    with vehicle_in_thread(autopilot="px4", speed=2.0, start_nwu=(0, 0, 5, 0), ground_z_m=0.0) as (link, veh):
        assert link.heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4
        link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
        assert (
            link.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, timeout=2.0)
            == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        )
        stream_attitude(link, 0.6, (1, 0, 0, 0), HOVER, rate_hz=20)  # 1.2 s of vehicle time at 20 Hz
        assert link.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, timeout=2.0) == mavlink.MAV_RESULT_ACCEPTED
        deadline = time.monotonic() + 3
        while (link.heartbeat.custom_mode >> 16) & 0xFF != 6 and time.monotonic() < deadline:
            stream_attitude(link, 0.05, (1, 0, 0, 0), HOVER)
        assert link.heartbeat.custom_mode == 6 << 16
        # COM_OF_LOSS_T = 1 s after the stream stops it leaves offboard for AUTO.LOITER
        t0 = veh.t
        while veh.mode == "OFFBOARD" and time.monotonic() < deadline + 5:
            link.poll(0.05)
        assert veh.mode == "AUTO.LOITER" and 0.9 < veh.t - t0 < 1.5
        # messages addressed to another system are ignored
        n = veh.counters["not_for_us"]
        link.send(
            link.conn.mav.command_long_encode(
                42, 1, mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0
            )
        )
        link.poll(0.2)
        assert veh.counters["not_for_us"] == n + 1 and veh.armed


@pytest.mark.parametrize(
    "autopilot,expect",
    # ArduPilot: its GCS failsafe (FS_GCS_ENABLE 5, set by fly before arming) lands it once the
    # uplink is cut: the vehicle leaves GUIDED before the tracking error grows
    [
        ("px4", "vehicle left offboard"),
        pytest.param("ardupilot", "vehicle left offboard", marks=pytest.mark.slow),
    ],
)
def test_setpoint_stream_stops_vehicle_failsafe_in_log(autopilot, expect, tmp_path):
    path = str(tmp_path / "cut.mcap")
    opts = FlyOptions(
        sim=True,
        sim_speed=4.0,
        log_path=path,
        quiet=True,
        set_params=True,
        # the tracking guard only as a backstop: the vehicle holds the last attitude setpoint for
        # COM_OF_LOSS_T (1 s) and shows its mode change in the next 1 Hz HEARTBEAT, by when it
        # has drifted up to half a metre (0.5 m was reached first in one run under load)
        max_error_m=1.5,
        sim_extra=("--autopilot", autopilot, "--cut-uplink-at", "16"),
    )
    s = fly(load_mission(HOP), opts)
    assert not s.completed and s.reason == expect
    texts = [m["text"] for topic, _, m in read_messages(path, topics={"/mavlink/in/STATUSTEXT"})]
    assert any(("setpoint lost" in t) or ("no attitude target" in t) for t in texts), texts
    events = [m for _, _, m in read_messages(path, topics={"/events"})]
    assert any(e["kind"] == "failsafe" for e in events)


def test_mavproxy_shows_ardupilot_modes_switches_and_arms(tmp_path):
    pytest.importorskip("pexpect")
    pytest.importorskip("MAVProxy")
    import socket

    from sim.vehicle import SimConfig, SimVehicle

    sk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sk.bind(("127.0.0.1", 0))
    port = sk.getsockname()[1]
    sk.close()
    veh = SimVehicle(SimConfig(url=f"udpout:127.0.0.1:{port}", autopilot="ardupilot", speed=5.0))
    th = threading.Thread(target=veh.run, daemon=True)
    th.start()
    child = spawn_mavproxy(port, tmp_path)
    try:
        child.expect("STABILIZE>", timeout=30)
        while veh.t < 10.5:  # the EKF origin (GUIDED needs it)
            time.sleep(0.1)
        child.sendline("arm throttle")
        child.expect("COMPONENT_ARM_DISARM: ACCEPTED", timeout=15)
        child.sendline("mode GUIDED")
        child.expect("GUIDED>", timeout=15)
        assert veh.mode == "GUIDED" and veh.armed
        child.sendline("mode LAND")
        child.expect("LAND>", timeout=15)
        assert veh.mode == "LAND"
    finally:
        child.sendline("exit")
        child.close(force=True)
        veh.stop()
        th.join(5)


@pytest.mark.parametrize("slope", [1.0, 0.84, 1.2])
def test_a_thrust_curve_is_answered_by_its_incremental_gain(slope):
    """The profile sends h (1 + (T/W − 1)/s) for a vehicle answering with incremental gain s at
    hover; the built-in face's curve W (T_n/h)^s has exactly that gain (a finite difference) and
    turns the profile's thrust back into the one asked for, to first order about hover."""
    from gcs_regulator.link.profiles import PX4
    from sim.px4 import PX4 as Face

    class Core:
        vehicle = Vehicle(thrust_slope_ratio=slope)
        x = np.zeros(12)

    core, face, prof = Core(), Face(Core.vehicle), PX4()
    prof.hover_thrust = face.true_hover_thrust
    w = core.vehicle.weight_n
    h = prof.hover_thrust
    assert prof.thrust(w, core.vehicle) == pytest.approx(h, rel=1e-12)
    assert prof.thrust(1.1 * w, core.vehicle) == pytest.approx(h * (1 + 0.1 / slope), rel=1e-12)
    dt = 1e-6
    gain = (face.thrust_newton(h + dt, core) - face.thrust_newton(h - dt, core)) / (2 * dt)
    assert gain == pytest.approx(slope * w / h, rel=1e-6)
    for load in (0.97, 1.03):  # second-order error only: (s − 1)/s · δ²/2 at most
        back = face.thrust_newton(prof.thrust(load * w, core.vehicle), core) / w
        assert back == pytest.approx(load, abs=0.01 * abs(load - 1) + 1e-3)


def test_a_thrust_slope_outside_its_range_is_refused():
    from gcs_regulator.errors import InputError

    for bad in (0.1, 5.0, float("nan")):
        with pytest.raises(InputError, match="thrust_slope_ratio"):
            Vehicle(thrust_slope_ratio=bad)
