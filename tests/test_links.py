"""Links: serial addresses, the link budget against hand-counted message sizes, the radio
emulator's schedule, replies matched to their station, and a flight over a throttled pty."""

from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import time

import numpy as np
import pytest

from gcs_regulator.errors import InputError
from gcs_regulator.fly import stop_process
from gcs_regulator.fly.linkplan import link_of, rate_needed
from gcs_regulator.link import budget as lb
from gcs_regulator.link.gcs import GroundLink
from gcs_regulator.link.mavlink import connect, local_port, mavlink
from gcs_regulator.validate import check_url, parse_serial, serial_url
from sim.radio import Channel, Gilbert, Profile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

# payload bytes counted by hand from the MAVLink common.xml field types (uint32 4, float 4,
# uint16 2, uint8 1, int32 4, uint64 8), base fields and extensions
PAYLOAD = {
    "LOCAL_POSITION_NED": 4 + 6 * 4,  # time_boot_ms, x y z vx vy vz
    "ATTITUDE": 4 + 6 * 4,  # time_boot_ms, roll pitch yaw and their rates
    "SET_ATTITUDE_TARGET": 4 + 4 * 4 + 3 * 4 + 4 + 3,  # time, q[4], body rates, thrust, 3 uint8
    "HEARTBEAT": 4 + 5,  # custom_mode, type autopilot base_mode system_status mavlink_version
    "EXTENDED_SYS_STATE": 2,  # vtol_state, landed_state
    "EKF_STATUS_REPORT": 5 * 4 + 2 + 4,  # 5 variances, flags (uint16), ext airspd_variance
    "ESTIMATOR_STATUS": 8 + 8 * 4 + 2,  # time_usec, 8 floats, flags
    "GPS_RAW_INT": 8 + 3 * 4 + 4 * 2 + 2 + 4 + 4 * 4 + 2,  # time, lat lon alt, eph epv vel cog, fix sats, ext
}


def test_frame_sizes_are_the_hand_counted_payloads_plus_mavlink2_framing():
    for name, payload in PAYLOAD.items():
        assert lb.frame_bytes(name) == payload + 12, name
        assert lb.frame_bytes(name, signed=True) == payload + 12 + 13, name


def test_traffic_at_50_hz_is_the_hand_sum():
    t = lb.traffic(50.0, health=False)
    # down: 50 × (40 + 40) + 1 Hz heartbeat 21 + 2 Hz landed state 14; up: 50 × 51 + 20 Hz heartbeat 21
    assert t.down_bytes_s == pytest.approx(50 * 80 + 21 + 2 * 14)
    assert t.up_bytes_s == pytest.approx(50 * 51 + 20 * 21)
    h = lb.traffic(50.0, health=True)
    assert h.down_bytes_s - t.down_bytes_s == pytest.approx(5 * (38 + 54 + 64))


def test_a_57600_baud_radio_carries_25_hz_on_a_real_stack_and_50_without_health_streams():
    link = lb.serial_link("/dev/ttyUSB0", 57600)
    # 50 Hz: (4000 + 49 + 780) B/s × 10 bits = 48 290 > 0.75 × 57 600 = 43 200
    b = lb.plan_rate(link, 50.0, health=True)
    assert b.planned_hz == 25.0
    assert b.needed_bps == pytest.approx((25 * 80 + 21 + 28 + 780) * 10)
    assert b.as_dict()["loop_rate_planned_hz"] == 25.0 and b.as_dict()["link_capacity_bps"] == 57600
    assert lb.plan_rate(link, 50.0, health=False).planned_hz == 50.0
    assert lb.plan_rate(lb.serial_link("/dev/ttyUSB0", 921600), 50.0).planned_hz == 50.0
    none = lb.plan_rate(lb.serial_link("/dev/ttyUSB0", 9600), 50.0)
    assert none.planned_hz is None and "even 10 Hz" in none.describe()


def test_a_shared_air_link_counts_both_directions_and_usb_ignores_the_baud():
    shared = lb.with_shared(lb.Link(), 32000.0)
    b = lb.plan_rate(shared, 50.0, health=True)
    t = lb.traffic(b.planned_hz, health=True)
    assert b.needed_bps == pytest.approx((t.down_bytes_s + t.up_bytes_s) * 8)
    assert b.needed_bps <= 0.75 * 32000
    faster = lb.traffic(
        lb.candidate_rates(50.0)[lb.candidate_rates(50.0).index(b.planned_hz) - 1], health=True
    )
    assert (faster.down_bytes_s + faster.up_bytes_s) * 8 > 0.75 * 32000
    assert not lb.serial_link("/dev/ttyACM0", 57600).limited
    assert lb.plan_rate(lb.Link(), 50.0).capacity_bps is None


def test_signing_adds_13_bytes_per_message():
    plain, signed = lb.traffic(25.0, health=False), lb.traffic(25.0, health=False, signed=True)
    n_down = 25 * 2 + 1 + 2
    assert signed.down_bytes_s - plain.down_bytes_s == pytest.approx(13 * n_down)


def test_rate_needed_is_the_lowest_certified_rate_above_the_planned_one():
    assert rate_needed(lambda r: r >= 25.0, 10.0, 50.0) == 25.0
    assert rate_needed(lambda r: r >= 50.0, 20.0, 50.0) == 50.0
    assert rate_needed(lambda r: False, 10.0, 50.0) is None


def test_serial_addresses_parse_and_bad_ones_name_what_is_wrong(tmp_path):
    dev = tmp_path / "ttyS9"
    dev.write_text("")
    assert parse_serial(f"serial:{dev}:921600") == (str(dev), 921600)
    assert parse_serial(f"serial:{dev}") == (str(dev), 57600)
    assert parse_serial(str(dev)) == (str(dev), 57600)
    assert serial_url(str(dev), 115200) == f"serial:{dev}:115200"
    assert parse_serial("udpin:127.0.0.1:14550") is None
    assert link_of(f"serial:{dev}:57600", None).duplex_bps == 57600
    with pytest.raises(InputError, match="does not exist"):
        check_url("serial:/dev/no-such-tty:57600", "--connect")
    with pytest.raises(InputError, match="baud rate 'fast'"):
        check_url(f"serial:{dev}:fast", "--connect")
    with pytest.raises(InputError, match="not a serial device"):
        serial_url("udpin:127.0.0.1:14550", 57600)


@pytest.mark.parametrize(
    "args, what",
    [
        (["--connect", "serial:/dev/no-such-tty:57600"], "/dev/no-such-tty"),
        (["--connect", "udpin:127.0.0.1:14550", "--baud", "57600"], "--baud 57600"),
        (["--connect", "udpin:127.0.0.1:14550", "--sysid", "0"], "--sysid"),
        (["--connect", "udpin:127.0.0.1:14550", "--link-bps", "-5"], "--link-bps"),
    ],
)
def test_fly_refuses_bad_link_flags_with_one_line_and_exit_2(args, what, tmp_path):
    r = subprocess.run(
        [
            sys.executable,
            "-m",
            "gcs_regulator.cli",
            "fly",
            "missions/short_hop.toml",
            *args,
            "--log",
            str(tmp_path / "x.mcap"),
        ],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and what in lines[0], r.stderr


def test_the_radio_schedule_holds_rate_latency_and_its_buffer():
    p = Profile(57600, latency_ms=40.0, buffer_s=0.1)
    ch = Channel(p, Gilbert(0.0, 0.02, np.random.default_rng(0)), [0.0])
    ch.send(bytes(576), 0.0)  # 0.1 s of bytes at 5 760 B/s
    assert ch.next_s() == pytest.approx(0.1 + 0.04)
    assert ch.due(0.139) == b"" and len(ch.due(0.141)) == 576
    ch.send(bytes(576), 0.0)  # the transmitter is busy until 0.2 s: 0.1 s queued, within the buffer
    ch.send(bytes(10), 0.05)  # would wait 0.15 s > 0.1 s: dropped
    assert ch.stats["dropped_overflow"] == 10


def test_a_sik_air_link_is_shared_by_both_directions():
    """Each direction has its UART (57 600 baud: 800 bytes in 0.139 s); on the 64 kbit/s air
    both take turns (1 600 bytes need 0.2 s of air), so the second direction's bytes arrive after
    all that air time, not after their UART's."""
    p = Profile(57600, latency_ms=0.0, buffer_s=1.0, air_bps=64000.0)
    rng = np.random.default_rng(0)
    air = [0.0]
    a_to_b = Channel(p, Gilbert(0.0, 0.02, rng), [0.0], air)
    b_to_a = Channel(p, Gilbert(0.0, 0.02, rng), [0.0], air)
    a_to_b.send(bytes(800), 0.0)
    b_to_a.send(bytes(800), 0.0)
    assert a_to_b.next_s() == pytest.approx(800 / 5760.0, rel=1e-6)  # UART-bound alone
    assert b_to_a.next_s() >= 1600 * 8 / 64000.0
    alone = Channel(Profile(57600, latency_ms=0.0, buffer_s=1.0), Gilbert(0.0, 0.02, rng), [0.0])
    alone.send(bytes(800), 0.0)
    assert alone.next_s() == pytest.approx(800 / 5760.0, rel=1e-6)


def test_the_gilbert_channel_loses_its_share_in_bursts():
    g = Gilbert(0.02, 0.02, np.random.default_rng(1))
    t = np.arange(0, 2000.0, 0.001)
    lost = np.array([g.lost(x) for x in t])
    assert lost.mean() == pytest.approx(0.02, rel=0.15)
    starts = np.flatnonzero(np.diff(lost.astype(int)) == 1)
    assert lost.sum() / len(starts) * 0.001 == pytest.approx(0.02, rel=0.2)  # mean burst ≈ 20 ms


def _vehicle_and_link():
    link = GroundLink("udpin:127.0.0.1:0")
    veh = connect(f"udpout:127.0.0.1:{local_port(link.conn)}", 1, 1)
    veh.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
    link.wait_heartbeat(5.0)
    return link, veh


def _poll(link, seconds=0.3):
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.poll(0.02)


def test_replies_to_another_station_are_ignored_and_an_unasked_one_to_us_is_a_clash():
    link, veh = _vehicle_and_link()
    try:
        cmd = mavlink.MAV_CMD_SET_MESSAGE_INTERVAL
        link.send_command(cmd, 32, 20000)
        veh.mav.command_ack_send(cmd, mavlink.MAV_RESULT_DENIED, 0, 0, 254, 190)  # to another station
        veh.mav.command_ack_send(cmd, mavlink.MAV_RESULT_ACCEPTED, 0, 0, 255, 190)  # ours
        _poll(link)
        a = link.take_ack(cmd)
        assert a is not None and a.result == mavlink.MAV_RESULT_ACCEPTED and link.take_ack(cmd) is None
        assert link.stray_replies == 1 and link.sysid_clash is None
        veh.mav.mission_count_send(255, 190, 3, mavlink.MAV_MISSION_TYPE_MISSION)  # no download of ours
        _poll(link)
        assert link.stray_replies == 2 and "MISSION_COUNT" in link.sysid_clash
    finally:
        link.close()
        veh.close()


def test_a_heartbeat_from_another_station_with_our_system_id_is_a_clash():
    link, veh = _vehicle_and_link()
    try:
        other = connect(f"udpout:127.0.0.1:{local_port(link.conn)}", 255, 190)
        other.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        veh.mav.heartbeat_send(mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 0)
        _poll(link)
        # on a udpin link only the vehicle's datagrams are heard: the other station reaches us
        # through the vehicle's routing, as a message from system 255 on the vehicle's address
        assert link.sysid_clash is None
        veh.mav.srcSystem, veh.mav.srcComponent = 255, 190
        veh.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        _poll(link)
        assert link.sysid_clash is not None and "HEARTBEAT from 255/190" in link.sysid_clash
        other.close()
    finally:
        link.close()
        veh.close()


def _start(args, **kw):
    return subprocess.Popen(args, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, **kw)


# Known unsteady, cause not found: of 14 runs on the project's VM, 2 ended with the vehicle's own
# offboard-loss failsafe (its 0.5 s setpoint timeout: HOLD) and 1 with "telemetry lost" over the
# emulated radio; flown again once when it fails, and a second failure fails the run
@pytest.mark.slow
@pytest.mark.flaky(reruns=1)
def test_the_built_in_vehicle_behind_a_38400_baud_radio_is_flown_at_25_hz(tmp_path):
    radio = _start([sys.executable, "-m", "sim.radio", "--profile", "sik", "--baud", "38400"])
    procs = [radio]
    try:
        line = radio.stdout.readline()
        a, b = re.search(r"A (\S+)\s+B (\S+)", line).groups()
        procs.append(_start([sys.executable, "-m", "sim", "--listen", f"serial:{a}:38400", "--quiet"]))
        r = subprocess.run(
            [
                sys.executable, "-m", "gcs_regulator.cli", "fly", "missions/short_hop.toml",
                "--connect", f"serial:{b}:38400", "--link-bps", "64000", "--set-params", "--land", "--json",
                "--log", str(tmp_path / "hop.mcap"),
            ],
            cwd=ROOT, capture_output=True, text=True, timeout=150,
        )  # fmt: skip
        assert r.returncode == 0, r.stderr[-3000:]
        s = json.loads(r.stdout)
        assert s["completed"] and s["loop_rate_planned_hz"] == 25.0
        assert s["link_capacity_bps"] == 38400 and s["link_needed_bps"] <= 0.75 * 38400
        assert 22.0 <= s["loop_rate_hz"] <= 26.0
        assert max(s["waypoint_errors_m"]) <= 0.02
        assert "flying at 25 Hz" in r.stderr
        from gcs_regulator import replay

        md = replay.load(str(tmp_path / "hop.mcap")).status.metadata
        assert md["run"]["command"].startswith("gcs-regulator fly missions/short_hop.toml --connect serial:")
        assert md["link"]["loop_rate_planned_hz"] == "25.0"
    finally:
        for p in procs:
            stop_process(p)


class _CountingLink:
    """The counters a StreamKeeper reads and the commands it sends."""

    def __init__(self):
        self.counts, self.sent = {}, []
        self.loss = 0.0

    def measured_loss(self):
        return self.loss

    def send_command(self, command, *params):
        self.sent.append((command, *params))


def test_a_stream_reset_by_another_station_is_asked_again_at_the_loop_rate():
    from gcs_regulator.link.streams import StreamKeeper

    link, seen = _CountingLink(), []
    k = StreamKeeper(link, ("LOCAL_POSITION_NED", "ATTITUDE"), 50.0, on_reassert=seen.append)
    t0 = k._t0
    link.counts = {"LOCAL_POSITION_NED": 25, "ATTITUDE": 25}  # 50 Hz over 0.5 s: kept
    assert k.check(t0 + 0.5) == [] and link.sent == []
    link.counts = {"LOCAL_POSITION_NED": 27, "ATTITUDE": 50}  # 4 Hz (MAVProxy's request) and 50 Hz
    assert k.check(t0 + 1.0) == ["LOCAL_POSITION_NED"]
    assert link.sent == [
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000.0)
    ]
    assert k.reasserts == 1 and seen[0][0][0] == "LOCAL_POSITION_NED" and seen[0][0][1] == pytest.approx(4.0)
    assert k.check(t0 + 1.2) == []  # within a window: not measured yet


def test_the_docs_table_of_link_rates_is_the_budgets_own():
    text = open(os.path.join(ROOT, "docs", "links.md")).read()
    assert lb.example_table() in text, "docs/links.md is stale: paste `python -m gcs_regulator.link.budget`"


def test_a_late_position_asks_for_the_streams_at_once_and_not_more_than_every_quarter_second():
    from gcs_regulator.link.streams import StreamKeeper

    link = _CountingLink()
    k = StreamKeeper(link, ("LOCAL_POSITION_NED", "ATTITUDE"), 50.0)
    t0 = k._t0
    assert k.check(t0 + 0.01, position_age_s=0.02) == [] and link.sent == []  # one period: on time
    link.counts = {"LOCAL_POSITION_NED": 1, "ATTITUDE": 1}
    k.check(t0 + 0.1, position_age_s=0.07)  # 3.5 periods: late, both asked again
    assert len(link.sent) == 2 and k.late_requests == 1
    k.check(t0 + 0.2, position_age_s=0.17)  # still late, within 0.25 s of the last request
    assert len(link.sent) == 2
    k.check(t0 + 0.36, position_age_s=0.33)
    assert len(link.sent) == 4 and k.late_requests == 2


def test_a_fast_simulated_clock_is_watched_in_wall_time_and_asked_in_vehicle_time():
    from gcs_regulator.link.streams import StreamKeeper

    link = _CountingLink()
    k = StreamKeeper(link, ("LOCAL_POSITION_NED",), 50.0, speed=4.0)  # 200 wall Hz
    t0 = k._t0
    k.check(t0 + 0.01, position_age_s=0.012)  # 2.4 wall periods: on time
    assert link.sent == []
    link.counts = {"LOCAL_POSITION_NED": 50}  # 100 wall Hz over 0.5 s: half the rate, slow
    assert k.check(t0 + 0.5) == ["LOCAL_POSITION_NED"]
    # the interval asked is the vehicle's own 50 Hz, not the wall rate
    assert link.sent == [
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 20000.0)
    ]


def test_a_request_gets_the_tries_its_links_loss_needs():
    """An independent count: with each direction losing p, a try gets through with (1 − p)²; the
    tries given make all failing at most 1e-4 likely, one fewer would not."""
    from gcs_regulator.link.gcs import GIVE_UP_PROBABILITY, loss_scaled_timeout, resend_times, tries_needed

    for p in (0.0, 0.05, 0.1, 0.3, 0.5):
        n = tries_needed(p)
        fail = 1.0 - (1.0 - p) ** 2
        assert fail**n <= GIVE_UP_PROBABILITY
        assert n == 1 or fail ** (n - 1) > GIVE_UP_PROBABILITY
        t = loss_scaled_timeout(3.0, p)
        assert t >= 3.0 and len(resend_times(t)) >= n
    assert loss_scaled_timeout(3.0, 0.0) == 3.0


@pytest.mark.slow
@pytest.mark.network
def test_a_30_percent_lossy_link_arms_and_flies_at_twice_real_time(tmp_path):
    r = subprocess.run(
        [sys.executable, "-m", "gcs_regulator.cli", "fly", "missions/short_hop.toml", "--sim", "--sim-speed", "2",
         "--sim-loss", "0.3", "--hover", "1", "--json", "--log", str(tmp_path / "lossy.mcap")],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stderr[-3000:]
    assert json.loads(r.stdout)["completed"]


@pytest.mark.slow
def test_a_qgroundcontrol_like_station_resets_the_streams_and_fly_asks_them_back(tmp_path):
    """The built-in ArduPilot face behind a router (as MAVProxy's two outputs), sim.neighbour on
    the second output connecting as QGroundControl does and doing it again every 3 s: each
    time its REQUEST_DATA_STREAMs set ATTITUDE to 10 Hz and LOCAL_POSITION_NED to 3 Hz, as
    ArduPilot's handler does; fly's stream keeper asks them back at the loop's rate and the hop
    completes within ε_s."""
    import threading

    from gcs_regulator.fly import FlyOptions, fly
    from gcs_regulator.mission.toml_file import load_mission
    from sim import neighbour
    from sim.vehicle import SimConfig, SimVehicle
    from simtools import Router

    router = Router(2)
    router.start()
    veh = SimVehicle(SimConfig(url=router.vehicle_url, autopilot="ardupilot", speed=2.0))
    vt = threading.Thread(target=veh.run, daemon=True)
    vt.start()
    got = {}
    nb = threading.Thread(
        target=lambda: got.update(
            neighbour.run(router.client_urls[1], 254, 190, 3.0, 60.0, say=lambda s: None)
        ),
        daemon=True,
    )
    nb.start()
    plain = tmp_path / "plain.toml"  # a vehicle file: no unidentified stack's floors assumed
    plain.write_text("[vehicle]\nmass_kg = 1.0\n")
    try:
        opts = FlyOptions(
            connect=router.client_urls[0],
            autopilot="ardupilot",
            vehicle_file=str(plain),
            set_params=True,
            quiet=True,
            log_path=str(tmp_path / "beside.mcap"),
        )
        s = fly(load_mission(os.path.join(ROOT, "missions", "short_hop.toml")), opts)
    finally:
        veh.stop()
        vt.join(5.0)
        router.close()
    assert veh.counters["data_stream_requests"] >= 7, dict(veh.counters)
    assert s.completed, s.reason
    assert s.stream_reasserts >= 1, s.stream_reasserts
    assert (
        max(s.waypoint_errors_m)
        <= load_mission(os.path.join(ROOT, "missions", "short_hop.toml")).permissible_error_m
    )


def test_a_tcp_link_whose_vehicle_end_closes_is_a_link_error_and_prints_nothing(capfd):
    import socket

    from gcs_regulator.errors import LinkError
    from gcs_regulator.link.gcs import GroundLink

    server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    server.settimeout(10)
    try:
        link = GroundLink(f"tcp:127.0.0.1:{server.getsockname()[1]}", 250, 190)
        peer, _ = server.accept()
        peer.close()  # the vehicle's end goes (a relay killed, a SITL stopped)
        with pytest.raises(LinkError, match="closed the TCP connection"):
            for _ in range(100):  # bounded: the close arrives within a few polls
                link.poll(0.02)
        with pytest.raises(LinkError):
            link.poll(0.0)  # and every read after it
        link.gcs_heartbeat()  # a write after it is dropped, not an error
        link.conn.close()
    finally:
        server.close()
    assert capfd.readouterr().out == ""  # nothing of pymavlink's on stdout (fly --json's)


def test_a_stream_thinned_by_the_links_own_loss_is_not_asked_again_and_rates_are_told_in_vehicle_hz():
    """At 30 % loss a 50 Hz stream on a clock twice real time arrives at 70 wall Hz: slower than
    0.6 of the 100 asked would be were nothing lost, but it is what gets through (0.6 × 70 = 42);
    MAVProxy's 4 Hz is still slow, and is told as 4 Hz of vehicle time, not 8 of the wall's."""
    from gcs_regulator.link.streams import StreamKeeper

    link, seen = _CountingLink(), []
    link.loss = 0.3
    k = StreamKeeper(link, ("ATTITUDE",), 50.0, speed=2.0, on_reassert=seen.append)
    t0 = k._t0
    link.counts = {"ATTITUDE": 27}  # 54 wall Hz over 0.5 s
    assert k.check(t0 + 0.5) == [] and link.sent == []
    link.counts = {"ATTITUDE": 31}  # 8 wall Hz
    assert k.check(t0 + 1.0) == ["ATTITUDE"] and seen[0][0][1] == pytest.approx(4.0)


class _ModeLink(_CountingLink):
    """A vehicle that never acks the mode switch."""

    def send_command(self, command, *params, confirmation=0):
        self.sent.append((command, *params))

    def take_ack(self, command):
        return None


def _switch_until_given_up(loss: float) -> tuple[float, int]:
    from gcs_regulator.errors import LinkTimeout
    from gcs_regulator.fly.phases import PhaseLimits, Phases
    from gcs_regulator.link.profiles import PX4

    link = _ModeLink()
    link.loss = loss
    ph = Phases(
        link,
        PX4(),
        PhaseLimits(t_end_s=10.0, hover_s=1.0, first_dwell_s=1.0, max_error_m=1.0),
        lambda *a: None,
    )
    ms = 0
    for tick in range(100_000):
        wall, ms = tick * 0.02, ms + 20
        try:
            ph.step(ms, wall, ph.mission_time(ms), 0.0)
        except LinkTimeout:
            return wall - ph.mode_first_wall, ph.tries
    raise AssertionError("the mode switch was never given up")


def test_the_offboard_switch_gets_the_tries_its_links_loss_needs_before_it_is_given_up():
    """Each try is a round trip: at loss p it fails with 1 − (1 − p)²; the switch is given up
    only when all its tries failing is at most 1e-4 likely (30 %: 0.51¹⁴ = 8e-5, 0.51¹³ = 1.6e-4)."""
    s0, tries0 = _switch_until_given_up(0.0)
    assert 3.0 < s0 < 3.6 and tries0 == 6
    s30, tries30 = _switch_until_given_up(0.3)
    assert tries30 == 14 and 0.51**14 <= 1e-4 < 0.51**13
    assert s30 == pytest.approx(14 * 0.52, abs=0.1)
