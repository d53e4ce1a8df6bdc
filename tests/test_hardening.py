"""Hardened on the wire and at the prompt: one test per failure found by trying the tool as a
new user would (loopback only, bounded loops, every process stopped by its id)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from conftest import PAPER_MISSION, ROOT
from gcs_regulator.cli import main
from gcs_regulator.link.mavlink import mavlink
from simtools import arm_offboard, stream_attitude, vehicle_in_thread

HOP = str(ROOT / "missions" / "short_hop.toml")


# ---------------------------------------------------------------- bad input: one line, exit 2
@pytest.mark.parametrize(
    "argv, names",
    [
        (["replay", "nonexistent.mcap"], "nonexistent.mcap"),
        (["fly", HOP, "--connect", "udpin:127.0.0.1:70000"], "70000"),
        (["fly", HOP, "--connect", "udpout:127.0.0.1:-5"], "-5"),
        (["replay", "x.mcap", "--stream", "udpout:127.0.0.1:99999"], None),
        (["sim", "--listen", "udpin:127.0.0.1:65536"], "65536"),
        (["fly", HOP, "--sim", "--log", "no/such/folder/x.mcap"], "no/such/folder"),
        (["fly", HOP, "--sim", "--log", "."], "is a folder"),
        (["plan", HOP, "-o", "no/such/folder/p.toml"], "no/such/folder"),
        (["fly", HOP, "--sim", "--sim-loss", "2"], "--sim-loss"),
        (["fly", HOP, "--sim", "--sim-speed", "-1"], "--sim-speed"),
        (["fly", HOP, "--sim", "--sim-args", "--wind-force abc"], "--wind-force"),
        (["fly", HOP, "--sim", "--sim-args", '"'], "No closing quotation"),
        (["fly", HOP, "--sim", "--telemetry-timeout", "-1"], "--telemetry-timeout"),
        (["fly", HOP, "--sim", "--max-error", "0"], "--max-error"),
        (["fly", HOP, "--sim", "--hover", "-5"], "--hover"),
        (["fly", HOP, "--sim", "--heartbeat-timeout", "0"], "--heartbeat-timeout"),
        (["fly", HOP, "--sim", "--connect", "udpin:127.0.0.1:14550"], "--connect"),
        (["check", HOP, "--start", "1,2"], "--start"),
        (["check"], "mission"),
        (["check", HOP, "--bogus"], "--bogus"),
        (["check", HOP, "--gust", "0.1,-1,0"], "--gust"),
        (["check", HOP, "--gust", "0.1,nan,0"], "--gust"),
        (["check", HOP, "--noise-sigma", "0"], "--noise-sigma"),
        (["check", HOP, "--rate", "0.5"], "--rate"),
        (["check", HOP, "--nonlinear", "--linear-only"], "--linear-only"),
        (["check", HOP, "--vehicle", "noisy.toml"], "position_noise_m"),
        (["sim", "--turbulence", "1,-1,0"], "--turbulence"),
        (["campaign", "--random", "2", "--sitl", "nonsense", "--out", "r.jsonl"], "--sitl"),
        (
            ["campaign", "--random", "2", "--sitl", "ardupilot:/no/such/bin", "--out", "r.jsonl"],
            "/no/such/bin",
        ),
        (["campaign", "--random", "0", "--sitl", "builtin", "--out", "r.jsonl"], "--random"),
        (["campaign", "--random", "2", "--sitl", "builtin", "--out", "r.txt"], "--out"),
        (["campaign", HOP, "--sitl", "px4:/bin/true", "--wind", "3", "--out", "r.jsonl"], "--wind"),
        (["sim", "--velocity-noise", "-1"], "--velocity-noise"),
        (["check", "far.toml"], "max_range_m"),
        (["check", "long.toml"], "time_s"),
        (["plan", "long.toml"], "time_s"),
        (["fly", "far.toml", "--sim"], "max_range_m"),
        (["mission", "upload", "lat91.plan", "--connect", "udpin:127.0.0.1:0"], "latitude"),
        (["sweep", HOP, "--seed", "-1"], "--seed"),
        (["reproduce", "--dt", "0"], "--dt"),
        (["reproduce", "--dt", "-1"], "--dt"),
        (["sim", "--duration", "-1"], "--duration"),
        (["fly", HOP, "--connect", "udpout:no-such-host.invalid:14550"], "cannot resolve host"),
        (["replay", "x.mcap", "--stream", "udpout:no-such-host.invalid:14550"], "cannot resolve host"),
        (["fly", HOP, "--sim", "--fence-margin-m", "-1"], "--fence-margin-m"),
        (["fly", HOP, "--sim", "--on-loss", "crash"], "--on-loss"),
        (["check", HOP, "--plot", "no/such/folder/c.png"], "no/such/folder"),
        (["fly", HOP, "--sim", "--log", "x" * 300 + ".mcap"], "too long"),
        (["fly", HOP, "--connect", "bogus://x"], "pymavlink"),
        (["sim", "--time-factor=--"], "expected a value"),
        (["sweep", HOP, "--samples", "4", "--scheduler", "bogus:x"], "--scheduler"),
        (["mission", "upload", "lonnull.plan", "--connect", "udpin:127.0.0.1:0"], "params[5]"),
        (["sweep", HOP, "--spec", "neg.toml"], "half-width"),
        (["sim", "--connect", "udpout:no-such-host.invalid:14550"], "cannot resolve host"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(argv, names, capsys, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    if argv[0] == "replay" and "--stream" in argv:
        (tmp_path / "x.mcap").write_bytes(b"")
    wp = "[[waypoints]]\nposition_m = [0, 0, 2]\ntime_s = 0\n[[waypoints]]\nposition_m = [{x}, 0, 2]\ntime_s = {t}\n"
    (tmp_path / "far.toml").write_text("[mission]\nname = 'far'\n" + wp.format(x="1e308", t="10"))
    (tmp_path / "long.toml").write_text("[mission]\nname = 'long'\n" + wp.format(x="1", t="1e308"))
    plan = json.loads((ROOT / "missions" / "cmac_box.plan").read_text())
    next(i for i in plan["mission"]["items"] if i.get("command") == 16)["params"][4] = 91.0
    (tmp_path / "lat91.plan").write_text(json.dumps(plan))
    plan = json.loads((ROOT / "missions" / "cmac_box.plan").read_text())
    next(i for i in plan["mission"]["items"] if i.get("command") == 16)["params"][5] = (
        None  # never coerced to 0
    )
    (tmp_path / "lonnull.plan").write_text(json.dumps(plan))
    (tmp_path / "neg.toml").write_text("[parameters]\nmass_pct = -50\n")
    (tmp_path / "noisy.toml").write_text("[vehicle]\nposition_noise_m = [0.001, -0.001, 0.001]\n")
    rc = _run(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "error" in err[0] and "Traceback" not in err[0], err
    if names:
        assert names in err[0], err


def _run(argv) -> int:
    """main's exit code, whether it returns it or argparse exits with it."""
    try:
        return main(argv)
    except SystemExit as exc:
        return int(exc.code)


def test_a_negative_start_reaches_its_flag(capsys):
    """``--start -30,0,2`` is a value, not an option (argparse would read it as one)."""
    assert main(["check", HOP, "--start", "-30,0,2", "--json"]) in (0, 1)
    r = json.loads(capsys.readouterr().out)
    assert r["start_state"][0] == -30.0 and r["start_state"][4] == 2.0


def test_help_states_every_default_and_the_exit_codes(capsys):
    with pytest.raises(SystemExit):
        main(["fly", "--help"])
    out = capsys.readouterr().out
    assert "--heartbeat-timeout" in out and "default: 15.0" in out and "default: 0.3" in out
    assert "exit codes: 0 completed, 1 refused by the check, 2 bad input, 3 not completed" in out
    for cmd in ("check", "plan", "replay", "design", "sim", "reproduce"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert "exit codes:" in capsys.readouterr().out, cmd


# ---------------------------------------------------------------- machine-readable output
def _no_nonfinite(text: str) -> None:
    json.loads(text, parse_constant=lambda c: pytest.fail(f"JSON holds {c}"))


def test_json_never_holds_infinity_or_nan(capsys, tmp_path):
    assert main(["check", PAPER_MISSION, "--json", "--start", "5,3,8"]) in (
        0,
        1,
    )  # on the path: unbounded initial-error answer
    _no_nonfinite(capsys.readouterr().out)
    assert (
        main(["plan", str(ROOT / "missions" / "tight_sprint.toml"), "--json"]) == 1
    )  # no feasible timing: no total
    _no_nonfinite(capsys.readouterr().out)


# ---------------------------------------------------------------- the ground station
@pytest.mark.network
def test_the_vehicle_exits_when_fly_is_killed(tmp_path):
    """SIGKILL ``fly --sim`` (not its process group): its built-in vehicle goes with it."""
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs_regulator.cli",
            "fly",
            HOP,
            "--sim",
            "--log",
            str(tmp_path / "k.mcap"),
            "--quiet",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        child = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and child is None:
            kids = subprocess.run(
                ["pgrep", "-P", str(proc.pid)], capture_output=True, text=True
            ).stdout.split()
            child = int(kids[0]) if kids else None
            time.sleep(0.1)
        assert child is not None, "fly started no vehicle"
        time.sleep(1.0)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        # (its SIGTERM is handled between bytecodes: a vehicle still compiling its kernels on a
        # cold numba cache — the first run after they change — answers only when that is done)
        deadline = time.monotonic() + 40
        while time.monotonic() < deadline and _alive(child):
            time.sleep(0.1)
        assert not _alive(child), "the built-in vehicle outlived its parent"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split()[2] != "Z"
    except FileNotFoundError:
        return False


@pytest.mark.network
@pytest.mark.parametrize(
    "autopilot, failsafe_mode", [("builtin", 2), ("ardupilot", 9), ("px4", (4 << 16) | (3 << 24))]
)
def test_gcs_loss_failsafe(autopilot, failsafe_mode):
    """The built-in vehicle's GCS-loss failsafe (on with --gcs-timeout; off by default like the
    stacks): a ground station that streams setpoints but no HEARTBEAT loses the vehicle to its
    failsafe mode after the timeout; with the heartbeat it stays in offboard."""
    with vehicle_in_thread(speed=1.0, gcs_timeout_s=1.5, autopilot=autopilot, start_nwu=(0, 0, 5, 0)) as (
        link,
        veh,
    ):
        if autopilot == "ardupilot":
            link.param_set("GUID_OPTIONS", 8)
            link.param_set("SIM_EKF_ORIGIN_S", 0)  # the face's EKF origin at once
        hover = (
            1.05 * veh.personality.reported_hover_thrust
        )  # off its pad: a landed vehicle is disarmed instead
        offboard = {"builtin": (1, 1, 0), "ardupilot": (1, 4, 0), "px4": (1, 6, 0)}[autopilot]
        link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
        stream_attitude(link, 0.8, (1, 0, 0, 0), hover)
        link.command_ok(mavlink.MAV_CMD_DO_SET_MODE, *offboard, what="offboard")
        stream_attitude(link, 1.6, (1, 0, 0, 0), hover)  # with the heartbeat
        assert veh.personality.behaviour(veh.mode) == "offboard" and veh.counters["gcs_failsafe"] == 0
        link.heartbeat_period_s = float("inf")  # the ground station stops its heartbeat, not its setpoints
        stream_attitude(link, 2.2, (1, 0, 0, 0), hover)
        assert veh.counters["gcs_failsafe"] == 1
        assert veh.personality.modes[veh.mode][0] == failsafe_mode
        assert any("GCS heartbeat lost" in t for t in link.statustexts)


@pytest.mark.network
def test_no_gcs_failsafe_by_default():
    with vehicle_in_thread(speed=4.0, start_nwu=(0, 0, 5, 0)) as (link, veh):
        link.heartbeat_period_s = float("inf")
        arm_offboard(link, thrust=veh.personality.reported_hover_thrust)
        stream_attitude(link, 2.0, (1, 0, 0, 0), veh.personality.reported_hover_thrust)
        assert veh.counters["gcs_failsafe"] == 0 and veh.personality.behaviour(veh.mode) == "offboard"


@pytest.mark.network
def test_the_childs_own_error_is_reported_at_once(capsys):
    """A vehicle that cannot start (a bad vehicle file) is reported with its own message, not
    after the 15 s heartbeat wait."""
    t0 = time.monotonic()
    rc = main(["fly", HOP, "--sim", "--quiet", "--sim-args", "--vehicle /nonexistent/vehicle.toml"])
    assert rc in (2, 3)
    assert time.monotonic() - t0 < 10.0
    assert "vehicle.toml" in capsys.readouterr().err


@pytest.mark.network
def test_long_statustext_goes_out_in_chunks_and_is_joined():
    """PX4's refusal "OFFBOARD refused: no offboard setpoint within COM_OF_LOSS_T" is 59 bytes: two
    STATUSTEXT chunks with one id and chunk_seq 0, 1 (MAVLink 2), joined by the ground link."""
    raw = []
    with vehicle_in_thread(speed=4.0, autopilot="px4") as (link, veh):
        link.on_message = lambda d, m: raw.append(m) if d == "in" and m.get_type() == "STATUSTEXT" else None
        link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arm")
        res = link.command(mavlink.MAV_CMD_DO_SET_MODE, 1, 6, 0)
        assert res == mavlink.MAV_RESULT_TEMPORARILY_REJECTED
        deadline = time.monotonic() + 2
        while time.monotonic() < deadline and not any("setpoint" in t for t in link.statustexts):
            link.poll(0.05)
    want = "OFFBOARD refused: no offboard setpoint within COM_OF_LOSS_T"
    assert want in link.statustexts
    chunks = [m for m in raw if m.id]
    assert len(chunks) == 2 and len({m.id for m in chunks}) == 1 and [m.chunk_seq for m in chunks] == [0, 1]


@pytest.mark.network
def test_a_failed_flight_still_prints_its_json(capsys):
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nothing listens there
    assert (
        main(
            [
                "fly",
                HOP,
                "--connect",
                f"tcp:127.0.0.1:{port}",
                "--json",
                "--quiet",
                "--heartbeat-timeout",
                "1",
            ]
        )
        == 3
    )
    out = capsys.readouterr().out
    r = json.loads(out)  # only the summary on stdout (pymavlink's "Connection refused sleeping" kept off it)
    assert r["completed"] is False and "Connection refused" in r["reason"]


@pytest.mark.slow
@pytest.mark.network
def test_cold_start_flies_on_the_first_run(tmp_path):
    """An empty numba cache (a fresh machine): the README's command still completes — the
    vehicle compiles before its first HEARTBEAT and fly waits for that, not a fixed 3 s."""
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "empty_cache"))
    os.makedirs(env["NUMBA_CACHE_DIR"])
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "gcs_regulator.cli",
            "fly",
            HOP,
            "--sim",
            "--sim-speed",
            "4",
            "--json",
            "--quiet",
            "--log",
            str(tmp_path / "cold.mcap"),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        env=env,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert json.loads(proc.stdout)["completed"]
    assert os.listdir(env["NUMBA_CACHE_DIR"])  # it did compile from nothing


def _fly_with_flood(tmp_path, flood: bool):
    """fly --connect udpin:127.0.0.1:PORT against ``python -m sim``, optionally with 10 000
    garbage datagrams from 1 000 other source ports while it flies; returns the summary and
    how many datagrams the flooders received back."""
    import socket
    import threading

    from gcs_regulator.fly import FlyOptions, fly
    from gcs_regulator.mission.toml_file import load_mission

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "sim",
            "--connect",
            f"udpout:127.0.0.1:{port}",
            "--quiet",
            "--time-factor",
            "2",
            "--start=0,0,2,0",
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    flooders = []
    stop = threading.Event()

    def flood_once():
        time.sleep(2.0)  # the flight is under way
        for _ in range(1000):
            f = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            f.bind(("127.0.0.1", 0))
            f.setblocking(False)
            flooders.append(f)
        for k in range(10):
            for i, f in enumerate(flooders):
                f.sendto(b"\xfd\x09garbage" + bytes([k]) * 20, ("127.0.0.1", port))
                if i % 100 == 99 and stop.wait(0.01):  # paced: the kernel's receive buffer would drop a burst
                    return

    th = threading.Thread(target=flood_once, daemon=True)
    try:
        if flood:
            th.start()
        summary = fly(
            load_mission(HOP),
            FlyOptions(
                connect=f"udpin:127.0.0.1:{port}",
                set_params=True,
                log_path=str(tmp_path / f"flood{int(flood)}.mcap"),
                quiet=True,
                hover_s=1.0,
            ),
        )
    finally:
        stop.set()
        if flood:
            th.join(10)
        from gcs_regulator.fly import stop_process

        stop_process(proc)
    back = 0
    for f in flooders:
        while True:
            try:
                f.recv(65535)
                back += 1
            except BlockingIOError:
                break
        f.close()
    return summary, back


@pytest.mark.slow
@pytest.mark.network
def test_a_garbage_flood_from_1000_ports_reaches_nobody(tmp_path, capsys):
    """udpin locks onto the vehicle at its first heartbeat: 10 000 datagrams from 1 000 other
    source ports during the flight are dropped and counted, none of them gets a single setpoint
    back, and the flight completes as the clean one does."""
    clean, _ = _fly_with_flood(tmp_path, False)
    flooded, back = _fly_with_flood(tmp_path, True)
    with capsys.disabled():
        print(
            f"\n[flood] clean: misses {clean.deadline_misses}, p50 {clean.latency_p50_ms:.2f} ms, p99 {clean.latency_p99_ms:.2f} ms; "
            f"flooded: {flooded.foreign_datagrams} datagrams from {flooded.foreign_peers} ports ignored, misses {flooded.deadline_misses}, "
            f"p50 {flooded.latency_p50_ms:.2f} ms, p99 {flooded.latency_p99_ms:.2f} ms, datagrams back to the flooders {back}"
        )
    assert clean.completed and flooded.completed, flooded.reason
    assert back == 0
    assert flooded.foreign_datagrams >= 9000 and flooded.foreign_peers >= 900
    assert max(flooded.waypoint_errors_m) < 0.05


def _fly_hop_at_speed_8(log_path, hover_s: float):
    """short_hop on the built-in vehicle from the air at --sim-speed 8, flown in this process."""
    from gcs_regulator.fly import FlyOptions, fly
    from gcs_regulator.mission.toml_file import load_mission

    opts = FlyOptions(
        sim=True, sim_speed=8.0, sim_start="air", log_path=str(log_path), quiet=True, hover_s=hover_s
    )
    return fly(load_mission(HOP), opts)


@pytest.mark.slow
@pytest.mark.network
def test_telemetry_limit_holds_at_speed_8_on_a_loaded_machine(tmp_path):
    """``--telemetry-timeout 0.3`` is vehicle time — 37 ms of wall time at --sim-speed 8 — but
    never shorter than 0.25 s of wall time: with every core kept busy by other processes the
    flight still completes instead of aborting on a scheduling hiccup."""
    from gcs_regulator.fly import stop_process

    burners = [
        subprocess.Popen([sys.executable, "-c", "import time\nt=time.time()\nwhile time.time()-t<40: pass"])
        for _ in range(os.cpu_count() or 2)
    ]
    try:
        s = _fly_hop_at_speed_8(tmp_path / "fast.mcap", hover_s=1.0)
    finally:
        for b in burners:
            stop_process(b)
    assert s.completed, s.reason


@pytest.mark.network
def test_the_full_garbage_pass_comes_before_arming(tmp_path, monkeypatch):
    """A full collection holds the interpreter (a large heap's pass takes a good part of a
    second): run after arming it silenced the GCS heartbeat thread long enough for the built-in
    vehicle's GCS-loss failsafe (0.5 s; 4 s of vehicle time at --sim-speed 8) to disarm it on its
    pad, late in the slow test run. It runs before the vehicle is armed, and only once."""
    import gc

    from gcs_regulator.fly import connect, loop

    seen = []
    real_arm, real_collect = connect.arm, gc.collect

    def arm(flight):
        seen.append("arm")
        return real_arm(flight)

    def collect(*generation):
        if not generation:
            seen.append("full pass")
        return real_collect(*generation)

    monkeypatch.setattr(connect, "arm", arm)
    monkeypatch.setattr(loop.gc, "collect", collect)
    s = _fly_hop_at_speed_8(tmp_path / "gc.mcap", hover_s=0.5)
    assert s.completed, s.reason
    assert seen[: seen.index("arm") + 1] == ["full pass", "arm"] and seen.count("full pass") == 1, seen


def test_garbage_before_the_vehicle_is_heard_earns_no_reply():
    """Before the link locks onto the vehicle, a sender becomes a recipient only by sending
    valid MAVLink: garbage (even behind a MAVLink 2 magic byte) gets no heartbeat back."""
    import socket

    from gcs_regulator.link.gcs import GroundLink
    from gcs_regulator.link.mavlink import local_port

    link = GroundLink("udpin:127.0.0.1:0")
    junk = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    junk.bind(("127.0.0.1", 0))
    junk.settimeout(0.3)
    try:
        junk.sendto(b"\xfd\x09garbage" + bytes(20), ("127.0.0.1", local_port(link.conn)))
        time.sleep(0.1)
        link.poll(0.1)
        assert link.peer_lock.last_addr == junk.getsockname()  # it was read
        link.gcs_heartbeat()
        with pytest.raises(socket.timeout):
            junk.recvfrom(1024)
    finally:
        junk.close()
        link.close()


@pytest.mark.parametrize(
    "args",
    [
        ["check", "missions/short_hop.toml", "--plot", "/sys/kernel/x.png"],
        ["plan", "missions/short_hop.toml", "-o", "/sys/kernel/x.toml"],
        ["reproduce", "--out", "/sys/kernel/r"],
        ["sweep", "missions/short_hop.toml", "--out", "/sys/kernel/s.csv"],
    ],
)
def test_an_output_path_that_cannot_be_written_is_one_line_and_exit_2_before_the_work(args):
    """/sys/kernel refuses new files even to root (where os.access says yes): the path is
    tried before the work, so the refusal is one line naming the flag, never a traceback."""
    import subprocess
    import sys

    p = subprocess.run([sys.executable, "-m", "gcs_regulator.cli", *args], cwd=ROOT, capture_output=True,
                       text=True, timeout=120)  # fmt: skip
    assert p.returncode == 2, p.stderr
    lines = p.stderr.strip().splitlines()
    assert len(lines) == 1 and "cannot write" in lines[0] and "/sys/kernel" in lines[0], p.stderr
    assert "Traceback" not in p.stderr


def test_version_is_the_installed_packages():
    import subprocess
    import sys
    from importlib.metadata import version

    import gcs_regulator

    p = subprocess.run([sys.executable, "-m", "gcs_regulator.cli", "--version"], capture_output=True, text=True,
                       timeout=60)  # fmt: skip
    assert p.returncode == 0 and p.stdout.strip() == f"gcs-regulator {version('gcs_regulator')}"
    assert gcs_regulator.__version__ == version("gcs_regulator")
