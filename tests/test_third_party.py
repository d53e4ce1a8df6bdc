"""Real third-party ground software against the built-in vehicle (loopback, ephemeral ports).

MAVSDK-Python 4.x ships its C library in the wheel; MAVProxy is installed with
``pip install --no-deps mavproxy`` plus pexpect and pyserial (``.ci/run`` does both).
"""

import os
import socket
import threading
import time

import numpy as np
import pytest

from simtools import spawn_mavproxy

from sim.vehicle import SimConfig, SimVehicle

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

pytestmark = pytest.mark.network


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _vehicle(port, **kw):
    v = SimVehicle(SimConfig(url=f"udpout:127.0.0.1:{port}", **kw))
    th = threading.Thread(target=v.run, daemon=True)
    th.start()
    return v, th


def test_mavsdk_connects_reads_telemetry_and_arms():
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    port = _free_udp_port()
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    v, th = _vehicle(port, start_nwu=(1.0, -2.0, 0.0, 0.0))
    try:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
        system = m.first_autopilot(10.0)
        assert system is not None and system.is_connected()
        tel = Telemetry(system)
        deadline = time.monotonic() + 5
        pv = None
        while time.monotonic() < deadline:
            pv = tel.position_velocity_ned()
            if abs(pv.position.north_m - 1.0) < 1e-3:  # NaN until the first LOCAL_POSITION_NED
                break
            time.sleep(0.1)
        assert pv.position.north_m == pytest.approx(1.0, abs=1e-3)
        assert pv.position.east_m == pytest.approx(2.0, abs=1e-3)  # model y = -2 (west) is +2 east
        assert not tel.armed()
        Action(system).arm()
        deadline = time.monotonic() + 5
        while not tel.armed() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert tel.armed() and v.armed
    finally:
        v.stop()
        th.join(5)
        m.destroy()


@pytest.mark.slow
def test_mavproxy_connects_sees_params_and_arms(tmp_path):
    pytest.importorskip("pexpect")
    pytest.importorskip("MAVProxy")
    port = _free_udp_port()
    v, th = _vehicle(port)
    child = spawn_mavproxy(port, tmp_path)
    try:
        child.expect("online system 1", timeout=30)
        child.expect(r"Received (\d+) parameters", timeout=30)
        assert int(child.match.group(1)) == len(v.personality.params)
        child.sendline("arm throttle")
        child.expect("COMPONENT_ARM_DISARM: ACCEPTED", timeout=15)
        deadline = time.monotonic() + 5
        while not v.armed and time.monotonic() < deadline:
            time.sleep(0.05)
        assert v.armed
    finally:
        child.sendline("exit")
        child.close(force=True)
        v.stop()
        th.join(5)


def test_mavsdk_health_is_ok_and_in_air_follows_takeoff_and_landing(capsys):
    """What a MAVSDK script waits for before arming: global position, home and armable become
    true (GLOBAL_POSITION_INT, HOME_POSITION, GPS_RAW_INT, SYS_STATUS health bits); ``in_air``
    follows a MAVSDK take-off and landing (EXTENDED_SYS_STATE)."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.telemetry import Telemetry

    port = _free_udp_port()
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    v, th = _vehicle(port, autopilot="px4", speed=2.0)
    try:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
        system = m.first_autopilot(10.0)
        tel = Telemetry(system)

        def wait(cond, seconds):
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline and not cond():
                time.sleep(0.1)
            return cond()

        assert wait(
            lambda: (
                tel.health().is_global_position_ok
                and tel.health().is_home_position_ok
                and tel.health().is_armable
            ),
            10,
        )
        h = tel.health()
        home = tel.home()
        with capsys.disabled():
            print(f"\n[mavsdk health] {h}; home {home.latitude_deg:.6f}, {home.longitude_deg:.6f}")
        assert home.latitude_deg == pytest.approx(
            -35.363261, abs=1e-6
        ) and home.longitude_deg == pytest.approx(149.165230, abs=1e-6)
        assert not tel.in_air()
        action = Action(system)
        action.arm()
        action.takeoff()
        assert wait(lambda: v.x[4] > 1.0, 15), v.x[4]  # climbing to the take-off height
        assert wait(lambda: tel.in_air(), 3)
        pos = tel.position()
        assert pos.relative_altitude_m == pytest.approx(v.x[4], abs=0.2)
        action.land()
        assert wait(lambda: not tel.in_air(), 20)
        # on the ground by the vehicle's own land detector, which disarms it after 1 s there (in
        # its thread: a read of its state from this one can fall inside a kernel step, which
        # runs without the GIL, and see the vehicle a step below the ground, falling)
        assert wait(lambda: not v.armed, 5)
    finally:
        v.stop()
        th.join(5)
        m.destroy()


@pytest.mark.parametrize("autopilot", ["builtin", "px4"])
def test_mavsdk_offboard_attitude_after_one_setpoint_and_takeoff_altitude(autopilot):
    """MAVSDK's standard offboard sequence as on real PX4 v1.16 SIH (measured there with the same
    script: accepted right after the first setpoint, the 8° roll held at 7.99°, and
    ``set_takeoff_altitude(3)`` succeeds): ``offboard.set_attitude`` once, then ``start()``."""
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.action import Action
    from mavsdk.plugins.offboard import Attitude, Offboard
    from mavsdk.plugins.telemetry import Telemetry

    port = _free_udp_port()
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    v, th = _vehicle(port, autopilot=autopilot, start_nwu=(0.0, 0.0, 5.0, 0.0))  # on a pad 5 m up
    try:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
        system = m.first_autopilot(10.0)
        action, offboard, tel = Action(system), Offboard(system), Telemetry(system)
        action.set_takeoff_altitude(3.0)  # MIS_TAKEOFF_ALT (raises on an error result)
        assert action.get_takeoff_altitude() == pytest.approx(3.0)
        if (
            autopilot == "px4"
        ):  # (for a generic autopilot MAVSDK keeps it itself and sends it with NAV_TAKEOFF)
            assert v.personality.params["MIS_TAKEOFF_ALT"].value == pytest.approx(3.0)
        action.arm()
        offboard.set_attitude(Attitude(8.0, 0.0, 0.0, 0.42))  # a little above the 0.4 hover
        try:
            offboard.start()
        except Exception as exc:  # the plugin raises OffboardError with the result
            pytest.fail(f"offboard.start() refused: {exc}")
        assert v.personality.behaviour(v.mode) == "offboard"
        deadline = time.monotonic() + 3.0
        roll = None
        while time.monotonic() < deadline:
            roll = tel.attitude_euler().roll_deg
            time.sleep(0.1)
        assert roll == pytest.approx(8.0, abs=0.3)
    finally:
        v.stop()
        th.join(5)
        m.destroy()


@pytest.mark.slow
def test_mavproxy_wp_save_of_our_waypoints_file_reads_back_as_the_same_mission(tmp_path):
    """A `.waypoints` file of ours loaded into the built-in vehicle by MAVProxy's ``wp load``
    and saved back by its ``wp save`` (MAVProxy's own writer, after a mission download) reads
    as the same mission: the waypoints within MAVProxy's 1e-6° (0.12 m), the same timing."""
    pytest.importorskip("pexpect")
    pytest.importorskip("MAVProxy")
    from gcs_regulator.mission.qgc_plan import load_plan, write_plan

    m = load_plan(os.path.join(ROOT, "missions", "cmac_box.plan"))
    ours, theirs = tmp_path / "ours.waypoints", tmp_path / "theirs.waypoints"
    write_plan(m, str(ours))
    port = _free_udp_port()
    v, th = _vehicle(port)
    child = spawn_mavproxy(port, tmp_path)
    try:
        child.expect("online system 1", timeout=30)
        child.sendline(f"wp load {ours}")
        child.expect(r"Sent all (\d+) waypoints", timeout=30)
        assert int(child.match.group(1)) == 1 + sum(1 for _ in open(ours)) - 2
        child.sendline(f"wp save {theirs}")
        child.expect(r"Saved (\d+) waypoints", timeout=30)
        assert open(theirs).readline().strip() == "QGC WPL 110"
        again = load_plan(str(theirs))
        np.testing.assert_allclose(again.waypoints_m, m.waypoints_m, atol=0.12)
        np.testing.assert_allclose(again.times_s, m.times_s, atol=0.05)
    finally:
        child.sendline("exit")
        child.close(force=True)
        v.stop()
        th.join(5)


@pytest.mark.slow
def test_a_tlog_mavproxy_recorded_around_a_flight_is_read_by_replay_and_identify(tmp_path, capsys):
    """`fly --identify` through MAVProxy (its tlog records both directions): `replay` of that
    tlog counts the flight's setpoints and sees the vehicle armed; `identify` of it gives the
    inner loop the project's own log of the same flight gives (within 5 %)."""
    import json
    import sys

    import pexpect

    pytest.importorskip("MAVProxy")
    from gcs_regulator.cli import main

    to_mavproxy, to_fly = _free_udp_port(), _free_udp_port()
    v, th = _vehicle(to_mavproxy)
    child = pexpect.spawn(
        sys.executable,
        ["-m", "MAVProxy.mavproxy", f"--master=udpin:127.0.0.1:{to_mavproxy}", f"--out=udpout:127.0.0.1:{to_fly}",
         "--nowait", "--streamrate=-1", f"--state-basedir={tmp_path}", "--logfile=flight.tlog"],
        encoding="utf-8",
        timeout=30,
    )  # fmt: skip
    mcap = tmp_path / "flight.mcap"
    try:
        child.expect("online system 1", timeout=30)
        hop = os.path.join(ROOT, "missions", "short_hop.toml")
        argv = [
            "fly",
            hop,
            "--connect",
            f"udpin:127.0.0.1:{to_fly}",
            "--identify",
            "--hover",
            "1",
            "--set-params",
        ]
        assert main([*argv, "--log", str(mcap), "--quiet", "--json"]) == 0, capsys.readouterr().out
        capsys.readouterr()
    finally:
        child.sendline("exit")
        child.expect([pexpect.EOF, pexpect.TIMEOUT], timeout=10)  # its log written out as it exits
        child.close(force=True)
        v.stop()
        th.join(5)
    tlog = next(tmp_path.rglob("flight.tlog"))
    assert main(["replay", str(tlog), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    sent = sum(
        c["messages"] for k, c in r["channels"].items() if k.startswith("SET_ATTITUDE_TARGET from 250/")
    )
    assert sent > 1000 and r["vehicle_system"] == 1 and r["armed_s"] > 20.0
    fits = {}
    for path in (tlog, mcap):
        assert main(["identify", str(path), "--json"]) == 0
        fits[path.suffix] = json.loads(capsys.readouterr().out)
    assert fits[".tlog"]["source"] == "tlog"
    for k in ("attitude_p_roll_pitch_1_s", "rate_p_roll_pitch_1_s", "attitude_p_yaw_1_s", "rate_p_yaw_1_s"):
        assert fits[".tlog"]["vehicle"][k] == pytest.approx(fits[".mcap"]["vehicle"][k], rel=0.05), k
    assert fits[".tlog"]["hover_thrust"] == pytest.approx(fits[".mcap"]["hover_thrust"], rel=0.01)
