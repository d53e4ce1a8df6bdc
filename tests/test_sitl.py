"""Opt-in flights against a real ArduCopter SITL and a real PX4 SIH (``pytest -m sitl``),
skipped unless ``ARDUCOPTER_SITL`` / ``PX4_SITL`` name the binaries.  The SITLs open their
sockets on every interface, so they run only inside a new network namespace with nothing but
loopback (``unshare -n``, root: :func:`_in_namespace`), and are stopped by their id.
"""

from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from pathlib import Path

import pytest

from conftest import ROOT

pytestmark = [pytest.mark.sitl, pytest.mark.network]
SITL = os.environ.get("ARDUCOPTER_SITL")


def _in_namespace(
    start: str, ready: str, commands: str, tmp_path: Path, timeout_s: float
) -> subprocess.CompletedProcess:
    """``commands`` (shell) in ``tmp_path`` inside a new network namespace with only loopback,
    beside an autopilot started by ``start`` and awaited by ``ready``; the autopilot is stopped by
    its id afterwards, and the commands' exit code is the script's."""
    script = f"""
ip link set lo up
cd {shlex.quote(str(tmp_path))}
{start} &
SP=$!
{ready}
{commands}
RC=$?
kill $SP; wait $SP 2>/dev/null
exit $RC
"""
    return subprocess.run(
        ["unshare", "-n", "bash", "-c", script], timeout=timeout_s, capture_output=True, text=True
    )


ARDUCOPTER_URL = "tcp:127.0.0.1:5760"


def _arducopter(binary: str) -> tuple[str, str]:
    """The start and ready lines of an ArduCopter SITL (quad "+", default copter parameters)."""
    parm = Path(binary).resolve().parents[3] / "Tools" / "autotest" / "default_params" / "copter.parm"
    start = f"{shlex.quote(binary)} --model + --speedup 1 --defaults {shlex.quote(str(parm))} -I0 -w > sitl.log 2>&1"
    return (
        start,
        "for i in $(seq 50); do (exec 3<>/dev/tcp/127.0.0.1/5760) 2>/dev/null && break; sleep 0.2; done",
    )


def _cli(*args: str) -> str:
    return " ".join(shlex.quote(a) for a in [sys.executable, "-m", "gcs_regulator.cli", *args])


def _fly_in_namespace(binary: str, fly_args: list[str], tmp_path: Path, timeout_s: float = 400.0) -> dict:
    proc = _in_namespace(
        *_arducopter(binary),
        _cli("fly", *fly_args, "--connect", ARDUCOPTER_URL, "--json", "--quiet") + " > fly.json 2> fly.err",
        tmp_path,
        timeout_s,
    )
    out = (tmp_path / "fly.json").read_text()
    assert out, (tmp_path / "fly.err").read_text()[-2000:] + proc.stderr
    return json.loads(out)


@pytest.mark.skipif(
    not SITL, reason="set ARDUCOPTER_SITL to an ArduCopter SITL binary (see docs/autopilots.md)"
)
def test_short_hop_on_a_real_arducopter_sitl(tmp_path, capsys):
    """From the ground (spool-up, the regulator's take-off, a checked lead-in from the measured
    hover), with the disturbance model and the SITL airframe's identified drag: completed,
    every waypoint within 5 cm (the plain regulator misses by 0.22–0.28 m on this vehicle: its
    hover throttle is not MOT_THST_HOVER), the largest error after the first dwell below
    0.1 m, and replay finds the flight in agreement with the check."""
    from gcs_regulator.cli import main

    log = str(tmp_path / "hop.mcap")
    s = _fly_in_namespace(
        SITL,
        [
            str(ROOT / "missions" / "short_hop.toml"),
            "--autopilot",
            "ardupilot",
            "--set-params",
            "--vehicle",
            str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml"),
            "--log",
            log,
        ],
        tmp_path,
    )
    assert s["completed"], s
    assert (
        s["started_on_ground"]
        and s["takeoff_s"] is not None
        and s["lead_in_s"] is not None
        and s["clipped_ticks"] == 0
    )
    assert max(s["waypoint_errors_m"]) < 0.05, s["waypoint_errors_m"]
    assert s["max_error_after_dwell_m"] < 0.1
    assert s["d_hat_final_m_s2"][2] > 0.2  # it flies with a hover-throttle error: 0.39 believed, ~0.37 true
    assert main(["replay", log]) == 0
    out = capsys.readouterr().out
    assert "the flight agrees with the check" in out, out


@pytest.mark.skipif(
    not SITL, reason="set ARDUCOPTER_SITL to an ArduCopter SITL binary (see docs/autopilots.md)"
)
def test_a_plan_uploaded_to_a_real_arducopter_and_flown_from_it(tmp_path):
    """`mission upload` of a QGroundControl plan to the real ArduCopter (its home item 0
    added), `mission download` back, `fly --from-vehicle`: completed from the ground, landed
    (the plan ends with RTL), every waypoint within 5 cm."""
    from gcs_regulator.mission.qgc_plan import read_plan, simple_items

    plan = str(ROOT / "missions" / "cmac_box.plan")
    url = ARDUCOPTER_URL
    ready = (
        "from gcs_regulator.link.gcs import GroundLink; from gcs_regulator.link.mavlink import mavlink; "
        f"l = GroundLink({url!r}); l.wait_heartbeat(30); l.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, 5); "
        "l.wait_for(('LOCAL_POSITION_NED',), timeout=120); l.close()"
    )
    # --force: the verdict holds the box at 2 m/s to 2.1 cm, the plan asks 2; this is about the transfer
    commands = f"""{shlex.quote(sys.executable)} -c {shlex.quote(ready)} 2> ready.err
{_cli("mission", "upload", plan, "--connect", url, "--json")} > up.json 2> up.err
{_cli("mission", "download", "--connect", url, "-o", "down.plan", "--json")} > down.json 2> down.err
{
        _cli(
            "fly",
            "--from-vehicle",
            "--connect",
            url,
            "--speed",
            "2",
            "--autopilot",
            "ardupilot",
            "--set-params",
            "--force",
            "--json",
            "--quiet",
            "--vehicle",
            str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml"),
            "--log",
            "plan.mcap",
        )
    } > fly.json 2> fly.err"""
    proc = _in_namespace(*_arducopter(SITL), commands, tmp_path, 600)
    for name in ("up", "down", "fly"):
        assert (tmp_path / f"{name}.json").read_text(), (tmp_path / f"{name}.err").read_text()[
            -2000:
        ] + proc.stderr
    up, down, s = (json.loads((tmp_path / f"{n}.json").read_text()) for n in ("up", "down", "fly"))
    assert up["stored_items"] == up["items"] + 1 == down["stored_items"]  # ArduPilot's home item 0
    sent, back = (
        simple_items(read_plan(plan), plan),
        simple_items(read_plan(str(tmp_path / "down.plan")), "down"),
    )
    assert [(a.command, round(a.lat_deg, 6), round(a.lon_deg, 6), a.alt_m) for a in sent] == [
        (b.command, round(b.lat_deg, 6), round(b.lon_deg, 6), b.alt_m) for b in back
    ]
    assert s["completed"] and s["started_on_ground"], s
    assert max(s["waypoint_errors_m"]) < 0.05, s["waypoint_errors_m"]


PX4 = os.environ.get("PX4_SITL")


def _fly_px4_in_namespace(
    binary: str, fly_args: list[str], tmp_path: Path, name: str, timeout_s: float = 300.0
) -> dict:
    """One flight against a fresh PX4 SIH (airframe 10040) in a loopback-only namespace: the
    steps a PX4 SITL start needs (rootfs, ready for take-off, offboard link)."""
    build = Path(binary).resolve().parents[1]
    root = tmp_path / f"{name}-rootfs"
    root.mkdir()
    start = (
        f"cd {shlex.quote(str(root))}; PX4_SYS_AUTOSTART=10040 PX4_SIMULATOR=sihsim PX4_SIM_MODEL=sihsim_quadx "
        f"exec {shlex.quote(str(Path(binary).resolve()))} -d -w . {shlex.quote(str(build / 'etc'))} > console.log 2>&1"
    )
    ready = f'for i in $(seq 120); do grep -q "Ready for takeoff" {shlex.quote(str(root / "console.log"))} && break; sleep 0.5; done'
    fly = _cli(
        "fly",
        *fly_args,
        "--connect",
        "udpin:127.0.0.1:14540",
        "--autopilot",
        "px4",
        "--set-params",  # the failsafes for --on-loss (PX4 ships NAV_DLL_ACT 0: refused without)
        "--json",
        "--quiet",
    )
    proc = _in_namespace(f"({start})", ready, f"{fly} > {name}.json 2> {name}.err", tmp_path, timeout_s)
    out = (tmp_path / f"{name}.json").read_text()
    assert out, (tmp_path / f"{name}.err").read_text()[-2000:] + proc.stderr
    return json.loads(out)


@pytest.mark.skipif(
    not PX4, reason="set PX4_SITL to a PX4 SITL binary (build-px4.sh: build/px4_sitl_default/bin/px4)"
)
def test_short_hop_on_a_real_px4_sih_beats_px4s_own_position_control(tmp_path):
    """short_hop on PX4 v1.16 SIH from the ground, with the SIH airframe's drag: completed and
    landed, its RMS error after the first dwell (in SIH's estimate) below 0.15 m and below what
    PX4's own position controller fed the same p, v, a achieves on a fresh SIH.  Measured with
    the velocity fed back the position's rate below 5 rad/s (SIH's estimated
    velocity is not its position's rate: docs/autopilots.md): RMS 0.072–0.086 m, waypoints
    0.04–0.11 m, against PX4's own 0.40–0.50 m (at 0.5 rad/s: 0.29 m)."""
    hop, veh = str(ROOT / "missions" / "short_hop.toml"), str(ROOT / "missions" / "vehicles" / "px4_sih.toml")
    # --force: the verdict refuses short_hop's 2 cm on SIH (its estimate's floor); this is about tracking
    s = _fly_px4_in_namespace(PX4, [hop, "--vehicle", veh, "--land", "--force"], tmp_path, "regulator")
    assert s["completed"] and s["started_on_ground"], s
    base = _fly_px4_in_namespace(
        PX4, [hop, "--vehicle", veh, "--land", "--setpoints", "position", "--force"], tmp_path, "baseline"
    )
    assert base["completed"], base
    assert s["rms_error_after_dwell_m"] < 0.15, s["rms_error_after_dwell_m"]
    assert s["rms_error_after_dwell_m"] < base["rms_error_after_dwell_m"], (
        s["rms_error_after_dwell_m"],
        base["rms_error_after_dwell_m"],
    )


def _fault_campaign(stack: str, binary: str, fault: str, tmp_path: Path) -> dict:
    """``campaign missions/square.toml --fault FAULT`` on a fresh SITL in a loopback-only
    namespace: the square from the ground, the fault at its second segment, the vehicle watched
    on the stack's second link; the flight's row."""
    vehicle = {"ardupilot": "missions/vehicles/arducopter_sitl.toml", "px4": "missions/vehicles/px4_sih.toml"}
    args = [
        "missions/square.toml",
        "--sitl",
        f"{stack}:{binary}",
        "--vehicle",
        vehicle[stack],
        *fault.split(),
    ]
    (row,) = _campaign_json(args, tmp_path / "rows.jsonl")["flights"]
    return row


def _campaign_json(args: list[str], out: Path) -> dict:
    """``campaign ARGS --out OUT --json`` in a loopback-only namespace (the campaign starts and
    stops its SITL instances itself); its JSON summary."""
    cmd = " ".join(
        shlex.quote(a)
        for a in [
            sys.executable,
            "-m",
            "gcs_regulator.cli",
            "campaign",
            *args,
            "--out",
            str(out),
            "--json",
            "--quiet",
        ]
    )
    p = subprocess.run(
        ["unshare", "-n", "bash", "-c", f"ip link set lo up; cd {shlex.quote(str(ROOT))}; {cmd}"],
        timeout=900,
        capture_output=True,
        text=True,
    )
    assert p.returncode == 0, p.stderr[-2000:]
    return json.loads(p.stdout)


@pytest.mark.parametrize(
    "stack, fault",
    [
        ("ardupilot", "--fault sigkill --station"),
        ("px4", "--fault sigkill --station"),
        ("ardupilot", "--fault gps-loss"),
        ("px4", "--fault gps-loss"),
    ],
)
def test_a_fault_on_a_real_stack_ends_in_its_safe_mode_within_the_limits(tmp_path, stack, fault):
    """fly killed beside a QGroundControl-like station (system 255 heartbeating): the stack's own
    failsafe, set by --set-params, lands it; the GPS lost: fly brakes on its dead reckoning and
    hands over.  Each within 5 s of the fault, < 2 m of drift in the simulator's truth, a
    landing's touch-down, disarmed at the end."""
    binary = {"ardupilot": SITL, "px4": PX4}[stack]
    if not binary:
        pytest.skip(f"set {'ARDUCOPTER_SITL' if stack == 'ardupilot' else 'PX4_SITL'} to the SITL binary")
    row = _fault_campaign(stack, binary, fault, tmp_path)
    assert row["fired"] and row["within_limits"], row


def _campaign_in_namespace(stack: str, binary: str, tmp_path: Path) -> dict:
    """``campaign --random 1`` with the real stack, in a loopback-only namespace."""
    return _campaign_json(
        ["--random", "1", "--seed", "11", "--sitl", f"{stack}:{binary}"], tmp_path / "r.jsonl"
    )


@pytest.mark.skipif(not SITL, reason="set ARDUCOPTER_SITL to an ArduCopter SITL binary")
def test_campaign_flies_a_random_mission_on_a_real_arducopter(tmp_path):
    s = _campaign_in_namespace("ardupilot", SITL, tmp_path)
    (row,) = s["flights"]
    assert row["completed"], row["reason"]
    assert row["verdict"] in ("FEASIBLE", "INFEASIBLE") and row["agrees"] is not None


@pytest.mark.skipif(not PX4, reason="set PX4_SITL to a PX4 SITL binary")
def test_campaign_flies_a_random_mission_on_a_real_px4(tmp_path):
    s = _campaign_in_namespace("px4", PX4, tmp_path)
    (row,) = s["flights"]
    assert row["completed"], row["reason"]


@pytest.mark.skipif(not SITL, reason="set ARDUCOPTER_SITL to an ArduCopter SITL binary (build-arducopter.sh)")
def test_short_hop_over_a_sik_like_radio_on_a_real_arducopter_flies_at_25_hz(tmp_path):
    """ArduCopter's SERIAL1 on one pty of ``sim.radio --profile sik`` (57 600 baud, 40 ms, 2 %
    burst loss), fly on the other: the budget picks 25 Hz, the check runs at it, the hop at
    ε_s = 40 mm completes within it.  SERIAL0's TCP port is held open (ArduCopter waits for it)."""
    import re

    from gcs_regulator.fly import stop_process

    mission = tmp_path / "hop.toml"
    text = (ROOT / "missions" / "short_hop.toml").read_text()
    mission.write_text(text.replace("permissible_error_m = 0.02", "permissible_error_m = 0.04"))
    radio = subprocess.Popen(
        [sys.executable, "-m", "sim.radio", "--profile", "sik"], cwd=ROOT, stdout=subprocess.PIPE, text=True
    )
    try:
        a, b = re.search(r"A (\S+)\s+B (\S+)", radio.stdout.readline()).groups()
        start, ready = _arducopter(SITL)
        fly = _cli(
            "fly", str(mission), "--connect", f"serial:{b}:57600", "--autopilot", "ardupilot", "--set-params",
            "--vehicle", str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml"), "--land", "--json", "--quiet",
        )  # fmt: skip
        _in_namespace(
            start.replace(" -w ", f" -w --serial1=uart:{a}:57600 "),
            ready,
            f"exec 3<>/dev/tcp/127.0.0.1/5760; cat <&3 >/dev/null & {fly} > fly.json 2> fly.err; RC=$?; kill %1; (exit $RC)",
            tmp_path,
            400.0,
        )
        out = (tmp_path / "fly.json").read_text()
        assert out, (tmp_path / "fly.err").read_text()[-2000:]
        s = json.loads(out)
    finally:
        stop_process(radio)
    assert s["loop_rate_planned_hz"] == 25.0 and s["link_capacity_bps"] == 57600
    assert s["completed"], s["reason"]
    assert max(s["waypoint_errors_m"]) <= 0.04
