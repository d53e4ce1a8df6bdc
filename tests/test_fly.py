"""End-to-end flights against the built-in vehicle on loopback."""

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from conftest import PAPER_MISSION, ROOT
from gcs_regulator.theory.design import design
from gcs_regulator.fly import FlyOptions, fly, stop_process
from gcs_regulator.log.reader import ReadStatus, read_messages
from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.theory.plants import make_plant
from gcs_regulator.verdict.simulate import simulate

pytestmark = pytest.mark.network


def _ticks(path):
    return [
        m
        for topic, _, m in read_messages(path, topics={"/regulator/tick"})
        if m["phase"] in ("mission", "hover")
    ]


def _assert_tracks(summary, path, mission, bound_m=0.05):
    assert summary.completed, summary.reason
    assert len(summary.waypoint_errors_m) == mission.n_segments
    assert max(summary.waypoint_errors_m) < bound_m
    ticks = _ticks(path)
    tau = summary.dwell_exact_s[0]
    after = [
        t["position_error_m"]
        for t in ticks
        if t["t_mission_s"] > tau + 1.0 and t["t_mission_s"] <= mission.times_s[-1]
    ]
    assert max(after) < bound_m
    return ticks


def _compare_with_simulation(ticks, mission, rate_hz):
    """The flight's error trace against the in-process nonlinear simulation of the same design and rate."""
    d = design(make_plant("attitude", mission.vehicle))
    mission = mission.in_vehicle_frame()  # the ticks are in the vehicle's local frame
    x0 = np.array(ticks[0]["x"])
    r = simulate(mission, d, x0, dt=1e-3, control_rate_hz=rate_hz)
    t = np.array([k["t_mission_s"] for k in ticks])
    flown = np.array([k["position_error_m"] for k in ticks])
    sel = t <= mission.times_s[-1]
    simulated = np.interp(t[sel], r.t_s, r.position_error_norm)
    return float(np.sqrt(np.mean((flown[sel] - simulated) ** 2)))


@pytest.fixture(scope="module")
def paper_flight(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("fly") / "paper.mcap")
    mission = load_mission(PAPER_MISSION)
    s = fly(mission, FlyOptions(sim=True, sim_speed=4.0, log_path=path, quiet=True, sim_start="air"))
    return mission, s, path


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_paper_mission_from_x01_at_speed_4(paper_flight):
    mission, s, path = paper_flight
    ticks = _assert_tracks(s, path, mission)
    assert s.loop_rate_hz == pytest.approx(50.0, rel=0.02)
    assert np.allclose(ticks[0]["x"][0:5:2], [9, 7, -1 + 7], atol=0.05)  # flown from x01, 7 m up (origin_m)
    rms = _compare_with_simulation(ticks, mission, 50.0)
    assert rms < 0.02, rms
    # nothing beyond the tilt limit is sent: the first ticks of this start ask for 66° and are clipped
    from gcs_regulator.theory.frames import quaternion_to_euler

    limit = mission.vehicle.tilt_limit_rad
    sent = np.array([quaternion_to_euler(t["q_wxyz_ned_frd"])[:2] for t in ticks])
    assert np.max(np.arccos(np.cos(sent[:, 0]) * np.cos(sent[:, 1]))) <= limit + 1e-3
    assert max(np.hypot(*t["u_unclipped"][1:3]) for t in ticks) > limit
    assert s.clipped_ticks > 0


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_flight_log_is_complete_mcap(paper_flight):
    from mcap.reader import make_reader

    mission, s, path = paper_flight
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        assert summary is not None
        for ch in summary.channels.values():
            assert ch.schema_id in summary.schemas and summary.schemas[ch.schema_id].encoding == "jsonschema"
        topics = {ch.topic for ch in summary.channels.values()}
        assert {
            "/regulator/tick",
            "/vehicle/pose",
            "/mission/path",
            "/mavlink/raw/in",
            "/mavlink/raw/out",
            "/mavlink/out/SET_ATTITUDE_TARGET",
            "/mavlink/in/LOCAL_POSITION_NED",
            "/events",
            "/flight/summary",
        } <= topics
        assert (
            summary.schemas[
                [c for c in summary.channels.values() if c.topic == "/vehicle/pose"][0].schema_id
            ].name
            == "foxglove.PoseInFrame"
        )
        names = {a.name for a in reader.iter_attachments()}
        assert {"mission.toml", "check.json"} <= names
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert np.array(json.loads(meta["design"]["K"])).shape == (4, 12)
    st = ReadStatus(path, 0)
    n_out = sum(1 for _ in read_messages(path, st, topics={"/mavlink/out/SET_ATTITUDE_TARGET"}))
    assert st.complete and n_out == s.ticks + sum(
        1
        for _ in read_messages(path, topics={"/regulator/tick"})
        if _[2]["phase"] not in ("mission", "hover")
    )


@pytest.mark.slow
def test_loss_and_delay_still_completes(tmp_path, capsys):
    path = str(tmp_path / "lossy.mcap")
    mission = load_mission(str(ROOT / "missions" / "square.toml"))
    s = fly(
        mission,
        FlyOptions(
            sim=True,
            sim_speed=4.0,
            sim_loss=0.10,
            sim_delay_ms=20.0,
            log_path=path,
            quiet=True,
            sim_start="air",
        ),
    )
    assert s.completed, s.reason
    with capsys.disabled():
        print(
            f"\n[loss 10 %, delay 20 ms] waypoint errors {np.round(s.waypoint_errors_m, 4).tolist()} m, "
            f"max after dwell {s.max_error_after_dwell_m:.4f} m, rms {s.rms_error_after_dwell_m:.4f} m, misses {s.deadline_misses}"
        )
    assert max(s.waypoint_errors_m) < 0.05


def _free_port():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    p = s.getsockname()[1]
    s.close()
    return p


def _sim_process(port, *args):
    return subprocess.Popen(
        [sys.executable, "-m", "sim", "--connect", f"udpout:127.0.0.1:{port}", "--quiet", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_telemetry_cut_mid_flight_holds_and_logs_why(tmp_path):
    port = _free_port()
    mission = load_mission(str(ROOT / "missions" / "survey_open.toml"))
    proc = _sim_process(port, "--time-factor", "4", "--start", "0,0,8,0", "--ground-z", "0")
    path = str(tmp_path / "cut.mcap")
    result = {}

    def run():
        result["s"] = fly(
            mission,
            FlyOptions(
                connect=f"udpin:127.0.0.1:{port}", sim_speed=4.0, log_path=path, quiet=True, set_params=True
            ),
        )

    th = threading.Thread(target=run)
    th.start()
    try:
        # stop the vehicle (SIGSTOP: telemetry stops dead) 10 s of mission time in
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and th.is_alive():
            time.sleep(0.2)
            if os.path.exists(path) and os.path.getsize(path) > 200_000:
                break
        time.sleep(2.0)
        os.kill(proc.pid, signal.SIGSTOP)
        th.join(30)
    finally:
        os.kill(proc.pid, signal.SIGCONT)
        stop_process(proc)
    s = result["s"]
    assert not s.completed and s.reason == "telemetry lost"
    events = [m for topic, _, m in read_messages(path, topics={"/events"})]
    fs = [e for e in events if e["kind"] == "failsafe"]
    assert fs and "telemetry lost" in fs[0]["text"] and "handing the vehicle over" in fs[0]["text"]
    assert (
        s.exit_action is not None and s.exit_action["mode"] == "LAND"
    )  # commanded (the vehicle was stopped)
    ticks = _ticks(path)
    # the last tick's telemetry was fresh; the failsafe fired on the age limit (0.3 s of vehicle time)
    assert ticks[-1]["telemetry_age_ms"] < 300
    age = float(fs[0]["text"].split("position is ")[1].split(" s old")[0])
    assert age > 0.3


def test_infeasible_mission_refused_before_arming(tmp_path):

    mission = load_mission(str(ROOT / "missions" / "tight_sprint.toml"))
    from gcs_regulator.link.gcs import GroundLink  # noqa: F401

    port = _free_port()
    from sim.vehicle import SimConfig, SimVehicle

    veh = SimVehicle(SimConfig(url=f"udpout:127.0.0.1:{port}", speed=2.0, start_nwu=(-30, 0, 0, 0)))
    th = threading.Thread(target=veh.run, daemon=True)
    th.start()
    try:
        s = fly(
            mission,
            FlyOptions(
                connect=f"udpin:127.0.0.1:{port}",
                log_path=str(tmp_path / "r.mcap"),
                quiet=True,
                set_params=True,
            ),
        )
    finally:
        veh.stop()
        th.join(5)
    assert s.refused and not s.completed
    assert veh.counters["cmd_400"] == 0 and not veh.armed
    assert veh.counters["commands"] > 0  # it did talk to the vehicle (message intervals)


def test_cli_fly_json_and_sigkill_leaves_readable_log(tmp_path):
    """SIGKILL the flying process: the log opens, missing at most about the last second."""
    path = str(tmp_path / "killed.mcap")
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs_regulator.cli",
            "fly",
            PAPER_MISSION,
            "--sim",
            "--sim-speed",
            "4",
            "--log",
            path,
            "--quiet",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and (not os.path.exists(path) or os.path.getsize(path) < 300_000):
            time.sleep(0.1)
        time.sleep(1.3)
        killed_ns = time.time_ns()
        os.killpg(proc.pid, signal.SIGKILL)  # the flight and the vehicle it started
        proc.wait(10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(10)
    st = ReadStatus(path, 0)
    last = 0
    n = 0
    for _, t_ns, _ in read_messages(path, st, decode=False):
        last = max(last, t_ns)
        n += 1
    assert not st.complete and n > 1000
    # how much is lost is the writer's flush period (tests/test_log.py, on a simulated clock)
    assert last > 0 and killed_ns > last


def test_cli_fly_refuses_without_connection(capsys):
    from gcs_regulator.cli import main

    assert main(["fly", PAPER_MISSION]) == 2
    assert "--connect" in capsys.readouterr().err


@pytest.mark.slow
def test_paper_mission_real_time(tmp_path):
    path = str(tmp_path / "rt.mcap")
    mission = load_mission(PAPER_MISSION)
    s = fly(mission, FlyOptions(sim=True, sim_speed=1.0, log_path=path, quiet=True, sim_start="air"))
    ticks = _assert_tracks(s, path, mission)
    assert _compare_with_simulation(ticks, mission, 50.0) < 0.02


def test_fly_plan_flies_the_retimed_mission(tmp_path):
    path = str(tmp_path / "planned.mcap")
    mission = load_mission(str(ROOT / "missions" / "short_hop.toml"))
    s = fly(
        mission,
        FlyOptions(
            sim=True, sim_speed=4.0, log_path=path, quiet=True, plan=True, hover_s=1.0, sim_start="air"
        ),
    )
    assert s.completed and max(s.waypoint_errors_m) < 0.05
    from gcs_regulator import replay

    log = replay.load(path)
    assert "plan.toml" in log.status.attachments
    planned = log.mission()
    assert planned.duration_s < mission.duration_s
    assert any(e["kind"] == "planned" for e in log.events)


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_fly_land_lands_and_disarms(tmp_path):
    path = str(tmp_path / "land.mcap")
    s = fly(
        load_mission(str(ROOT / "missions" / "short_hop.toml")),
        FlyOptions(sim=True, sim_speed=4.0, log_path=path, quiet=True, hover_s=1.0, land=True),
    )
    assert s.completed
    events = [m["kind"] for _, _, m in read_messages(path, topics={"/events"})]
    assert "exit" in events and "disarmed" in events and s.exit_action["mode"] == "LAND"
    hb = [m for _, _, m in read_messages(path, topics={"/mavlink/in/HEARTBEAT"})][-1]
    from gcs_regulator.link.mavlink import mavlink

    assert not hb["base_mode"] & mavlink.MAV_MODE_FLAG_SAFETY_ARMED


def test_the_attitude_age_is_the_stamps_difference_wrapped_and_bounded():
    """time_boot_ms is a uint32 ms clock: the age across its wrap is the short way round; a
    stream more than two periods behind is carried no further than ATTITUDE_ALIGN_MAX_S."""
    from gcs_regulator.fly.state import ATTITUDE_ALIGN_MAX_S, attitude_age_s

    assert attitude_age_s(71914, 71896) == pytest.approx(0.018)
    assert attitude_age_s(71914, 71916) == pytest.approx(-0.002)
    assert attitude_age_s(3, 2**32 - 15) == pytest.approx(0.018)
    assert attitude_age_s(2**32 - 15, 3) == pytest.approx(-0.018)
    assert (
        attitude_age_s(10_000, 9_000) == ATTITUDE_ALIGN_MAX_S
        and attitude_age_s(9_000, 10_000) == -ATTITUDE_ALIGN_MAX_S
    )


def test_a_ground_start_follows_the_stacks_landed_state():
    """PX4's estimate put a landed vehicle at z = +0.34 m at boot and -0.71 m after a flight:
    the stack's EXTENDED_SYS_STATE says it is on the ground, and that decides within 1 m."""
    from gcs_regulator.fly.state import started_on_ground
    from gcs_regulator.link.mavlink import mavlink

    low = np.zeros(12)
    low[4] = -0.71
    assert not started_on_ground(low)  # no landed state: only near home's height
    assert started_on_ground(low, mavlink.MAV_LANDED_STATE_ON_GROUND)
    high = np.zeros(12)
    high[4] = 0.34
    assert not started_on_ground(high) and started_on_ground(high, mavlink.MAV_LANDED_STATE_ON_GROUND)
    assert started_on_ground(np.zeros(12)) and not started_on_ground(
        np.zeros(12), mavlink.MAV_LANDED_STATE_IN_AIR
    )
    moving = low.copy()
    moving[1] = 1.5
    assert not started_on_ground(moving, mavlink.MAV_LANDED_STATE_ON_GROUND)
    drifting = np.zeros(12)
    drifting[[1, 3, 4, 5]] = [0.02, 0.14, -0.26, -0.07]  # a landed PX4 SIH's estimate after a flight
    assert started_on_ground(drifting, mavlink.MAV_LANDED_STATE_ON_GROUND) and not started_on_ground(drifting)
    drifting[[0, 1, 2, 3, 4, 5]] = [
        -0.50,
        -0.17,
        -0.84,
        -0.28,
        -0.55,
        -0.19,
    ]  # after another (NED -> NWU): 0.55 m below home, sinking
    assert started_on_ground(drifting, mavlink.MAV_LANDED_STATE_ON_GROUND) and not started_on_ground(drifting)
    pad = np.zeros(12)
    pad[4] = 7.0  # the built-in vehicle's pad for an air start: the mission starts from there, no take-off
    assert not started_on_ground(pad, mavlink.MAV_LANDED_STATE_ON_GROUND)


def test_a_flight_that_never_heard_its_vehicle_leaves_no_log(tmp_path):
    """No heartbeat on the link: nothing of a vehicle to keep, so no file in flights/ (a --log
    the user names is kept, as it was asked for)."""
    import subprocess
    import sys

    hop = str(ROOT / "missions" / "short_hop.toml")
    base = [sys.executable, "-m", "gcs_regulator.cli", "fly", hop, "--connect", "udpin:127.0.0.1:9",
            "--heartbeat-timeout", "0.1", "--quiet"]  # fmt: skip
    p = subprocess.run(base, cwd=tmp_path, capture_output=True, text=True, timeout=120)
    assert p.returncode != 0 and "no vehicle heartbeat" in p.stderr
    assert list((tmp_path / "flights").glob("*.mcap")) == []
    p = subprocess.run(
        base + ["--log", "named.mcap"], cwd=tmp_path, capture_output=True, text=True, timeout=120
    )
    assert (tmp_path / "named.mcap").exists()
