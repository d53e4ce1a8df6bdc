"""Safe when the ground side fails (docs/safety.md), on the built-in vehicle's faces.

Every way out of ``fly`` hands the vehicle over to the ``--on-loss`` mode, confirmed from its
HEARTBEAT; the stacks' own failsafes are set (or refused) before arming; the GCS heartbeat
stops when the loop stops; the guards end a flight on a lost fix, a failed estimator, a fence
breach, a tracking error or a disturbance outside the certified box.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from gcs_regulator.fly import FlyOptions, fly
from gcs_regulator.fly.guards import Fence, Guards, default_abort_error_m, estimator_fault
from gcs_regulator.fly.handover import Watchdog
from gcs_regulator.link import failsafes
from gcs_regulator.link.mavlink import mavlink
from gcs_regulator.mission.toml_file import load_mission

from simtools import vehicle_for_fly

HOP = "missions/short_hop.toml"
pytestmark = pytest.mark.network


# ---------------------------------------------------------------------------------- pure rules
def test_unsafe_failsafes_name_the_parameter_and_its_value():
    assert "FS_GCS_ENABLE = 0" in failsafes.ardupilot_unsafe({"FS_GCS_ENABLE": 0, "FS_OPTIONS": 0})
    assert "FS_OPTIONS = 16" in failsafes.ardupilot_unsafe({"FS_GCS_ENABLE": 5, "FS_OPTIONS": 16})
    assert failsafes.ardupilot_unsafe({"FS_GCS_ENABLE": 5, "FS_OPTIONS": 8}) is None
    assert "NAV_DLL_ACT = 0" in failsafes.px4_unsafe({"NAV_DLL_ACT": 0, "COM_OF_LOSS_T": 1.0})
    assert failsafes.px4_unsafe({"NAV_DLL_ACT": 3, "COM_OF_LOSS_T": 1.0}) is None
    # FS_OPTIONS keeps the bits it does not own (3: continue landing) and clears 1 and 4
    assert failsafes.ardupilot_fs_options(16 | 8 | 2) == 8


def test_policies_map_to_the_stacks_values():
    ap = {s.name: s.value for s in failsafes.ardupilot_settings("rtl")}
    assert ap["FS_GCS_ENABLE"] == 1 and ap["FS_GCS_TIMEOUT"] == 0.5 and ap["GUID_TIMEOUT"] == 1.0
    px = {s.name: s.value for s in failsafes.px4_settings("hold")}
    assert px["COM_OBL_RC_ACT"] == 5 and px["NAV_DLL_ACT"] == 3  # hold, then land on the link loss
    assert px["EKF2_NOAID_TOUT"] == 1e6  # a lost GPS: the position invalid after 1 s, PX4 lands level


def test_fence_box_and_floor():
    f = Fence.around([[0, 0, 0], [4, -2, 3]], 3.0, 1.0)
    assert f.lo_m == (-3.0, -5.0, -3.0) and f.hi_m == (7.0, 3.0, 6.0) and f.floor_m == 0.5
    assert f.breach((0, 0, 2), True) is None
    assert "fence box" in f.breach((7.5, 0, 2), True)
    assert "clearance" in f.breach((0, 0, 0.2), True) and f.breach((0, 0, 0.2), False) is None
    radius, ceiling = failsafes.fence_box(f.lo_m, f.hi_m)
    assert radius == pytest.approx((7.0**2 + 5.0**2) ** 0.5) and ceiling == 6.0


def test_default_abort_error():
    assert default_abort_error_m(0.02) == 1.0 and default_abort_error_m(0.1) == 2.0


class _Msg:
    def __init__(self, **kw):
        self.__dict__.update(kw)


def test_estimator_guard_fires_only_after_the_report_was_good_and_the_fault_persists():
    now = [0.0]
    g = Guards(None, (0.5, 0.5, 0.6), clock=lambda: now[0])
    bad = {"GPS_RAW_INT": _Msg(fix_type=1, satellites_visible=0)}
    assert g.check(bad, (0, 0, 2), (0, 0, 0), "mission", True) is None  # never good: not a loss
    good = {"GPS_RAW_INT": _Msg(fix_type=3, satellites_visible=12)}
    assert g.check(good, (0, 0, 2), (0, 0, 0), "mission", True) is None
    now[0] = 1.0
    assert g.check(bad, (0, 0, 2), (0, 0, 0), "mission", True) is None  # not yet persistent
    now[0] = 1.6
    assert "GPS fix lost" in g.check(bad, (0, 0, 2), (0, 0, 0), "mission", True)
    ekf = _Msg(
        flags=mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ,
        velocity_variance=0.1,
        pos_horiz_variance=0.1,
        compass_variance=0.1,
    )
    assert "flags" in estimator_fault({"EKF_STATUS_REPORT": ekf})


def test_disturbance_guard_warns_outside_the_box_and_aborts_outside_twice_it():
    now = [0.0]
    g = Guards(None, (0.5, 0.5, 0.6), clock=lambda: now[0])
    for t in (0.0, 0.5, 0.9, 1.05, 3.0):
        now[0] = t
        assert g.check({}, (0, 0, 2), (0.7, 0, 0), "mission", True) is None  # 1.4 x the box
    assert len(g.warnings) == 1 and "does not cover" in g.warnings[0]
    assert g.outside_box_s == pytest.approx(3.0)
    for t in (3.1, 3.6, 4.15):
        now[0] = t
        fault = g.check({}, (0, 0, 2), (0, 1.1, 0), "mission", True)  # 2.2 x the box
    assert fault is not None and "2 x the certified box" in fault


def test_watchdog_withholds_the_heartbeat_when_the_loop_stops():
    now = [0.0]
    w = Watchdog(1.0, clock=lambda: now[0])
    assert w.alive()  # before the loop: the heartbeat says "connected"
    w.arm()
    now[0] = 0.9
    assert w.alive()
    now[0] = 1.1
    assert not w.alive()
    w.feed()
    assert w.alive()


# ---------------------------------------------------------------------------------- flights
def _fly_subprocess(args, kill_after_line=None, sig=None, timeout=240, repeat=1):
    """``gcs-regulator fly`` as a subprocess; optionally signalled (``repeat`` times, 50 ms
    apart) once stderr shows a line."""
    cmd = [sys.executable, "-m", "gcs_regulator.cli", "fly", *args, "--json"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    err_lines: list[str] = []

    def read_err():
        sent = False
        for line in proc.stderr:
            err_lines.append(line)
            if (
                kill_after_line
                and kill_after_line in line
                and sig is not None
                and not sent
                and proc.poll() is None
            ):
                for k in range(repeat):
                    os.kill(proc.pid, sig)
                    time.sleep(0.05)
                sent = True

    # stderr is read by the thread alone (communicate() would read it too, and the line the
    # signal waits for could go to it); stdout, the small JSON summary, once the process ends
    th = threading.Thread(target=read_err, daemon=True)
    th.start()
    try:
        proc.wait(timeout=timeout)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(5)
    out = proc.stdout.read()
    th.join(5)
    return proc.returncode, out, "".join(err_lines)


@pytest.mark.parametrize(
    "sig",
    [
        signal.SIGTERM,
        pytest.param(signal.SIGINT, marks=pytest.mark.slow),
        pytest.param(signal.SIGHUP, marks=pytest.mark.slow),
    ],
)
def test_a_signal_mid_mission_hands_the_vehicle_over_to_land(tmp_path, sig):
    rc, out, err = _fly_subprocess(
        [HOP, "--sim", "--sim-speed", "4", "--log", str(tmp_path / "f.mcap")],
        kill_after_line="mission   seg 2",
        sig=sig,
    )
    assert out.strip(), (rc, err[-3000:])
    s = json.loads(out)
    assert rc == 3 and s["reason"] == f"interrupted ({sig.name})", err[-2000:]
    assert s["exit_action"]["mode"] == "LAND" and s["exit_action"]["confirmed"] is True
    assert s["exit_action"]["how"] == "confirmed by HEARTBEAT"
    assert s["failsafe"]["policy"] == "land" and s["failsafe"]["parameters"]["GCS_TIMEOUT"] == 0.5
    assert "Traceback" not in err


@pytest.mark.slow
def test_a_second_signal_does_not_cut_the_hand_over_short(tmp_path):
    """Ctrl-C pressed three times: the first ends the flight, the others are only noted; the
    vehicle is still handed over and the summary printed."""
    rc, out, err = _fly_subprocess(
        [HOP, "--sim", "--sim-speed", "4", "--log", str(tmp_path / "f.mcap")],
        kill_after_line="mission   seg 2",
        sig=signal.SIGINT,
        repeat=3,
    )
    assert rc == 3 and "Traceback" not in err, err[-2000:]
    s = json.loads(out)
    assert s["reason"] == "interrupted (SIGINT)" and s["exit_action"]["confirmed"] is True


@pytest.mark.parametrize(
    ("autopilot", "fault", "mode", "speed"),
    [
        ("builtin", "gps-at", "LAND", "4"),
        pytest.param("ardupilot", "gps-at", "LAND", "1", marks=pytest.mark.slow),
        pytest.param("px4", "estimator-at", "AUTO.LAND", "1", marks=pytest.mark.slow),
    ],
)
def test_a_lost_fix_or_a_failed_estimator_aborts_to_land(tmp_path, autopilot, fault, mode, speed):
    """The fault at vehicle time 24 s (mid-mission after the take-off): the guard sees it and the
    loop brakes on the dead reckoning (fly.brake), then the vehicle lands — handed over by fly
    after the brake, or, on the ArduPilot and PX4 faces, by the stack's own estimator failsafe
    (1 s of vehicle time: sooner than the real stacks', which let the brake finish) during it."""
    rc, out, err = _fly_subprocess(
        [
            HOP,
            "--sim",
            "--sim-speed",
            speed,
            "--autopilot",
            autopilot,
            "--set-params",
            "--sim-args",
            f"--fail {fault} 24",
            "--log",
            str(tmp_path / "f.mcap"),
        ]
    )
    s = json.loads(out)
    assert rc == 3, err[-3000:]
    why = "GPS fix lost" if fault == "gps-at" else "estimator degraded"
    assert f"{why} (" in err and "dead-reckoned" in err, err[-2500:]  # the guard saw it: reckoning, brake
    own = (
        autopilot != "builtin"
        and s["aborted"] == f"the vehicle left offboard (mode {mode}: its own failsafe?)"
    )
    assert s["aborted"] is not None and (why in s["aborted"] or own), (s["aborted"], s["reason"], err[-2500:])
    assert s["exit_action"]["mode"] == mode and s["exit_action"]["confirmed"] is True


def test_unsafe_failsafe_is_refused_before_arming_and_flown_when_accepted(tmp_path, capsys):
    """The PX4 face as PX4 ships (NAV_DLL_ACT 0): without --set-params one line naming the
    parameter and its value, exit 1, never armed; --accept-unsafe-failsafe flies it."""
    from gcs_regulator.cli import main

    with vehicle_for_fly(speed=4.0, autopilot="px4") as (url, veh):
        rc = main(["fly", HOP, "--connect", url, "--json", "--log", str(tmp_path / "a.mcap")])
        assert veh.counters["armed"] == 0
    err = capsys.readouterr().err
    assert rc == 1 and "NAV_DLL_ACT = 0" in err and "--accept-unsafe-failsafe" in err
    plain = tmp_path / "plain.toml"  # a vehicle file: no unidentified PX4's floors assumed
    plain.write_text("[vehicle]\nmass_kg = 1.0\n")
    with vehicle_for_fly(speed=4.0, autopilot="px4") as (url, veh):
        rc = main(
            [
                "fly",
                HOP,
                "--connect",
                url,
                "--vehicle",
                str(plain),
                "--json",
                "--quiet",
                "--accept-unsafe-failsafe",
                "--log",
                str(tmp_path / "b.mcap"),
            ]
        )
    out = capsys.readouterr().out
    s = json.loads(out)
    assert rc == 0 and s["failsafe"]["accepted_unsafe"] is True and "NAV_DLL_ACT" in s["failsafe"]["unsafe"]


@pytest.mark.slow
@pytest.mark.parametrize(("autopilot", "mode"), [("ardupilot", "LAND"), ("px4", "AUTO.LAND")])
def test_sigkill_leaves_the_vehicle_to_the_failsafes_fly_set(tmp_path, autopilot, mode):
    """fly killed with SIGKILL mid-mission: nothing of fly runs any more; the stack's own
    failsafes, set by --set-params before arming, land the vehicle (ArduPilot: FS_GCS_ENABLE 5
    after FS_GCS_TIMEOUT; PX4: COM_OBL_RC_ACT 4 after COM_OF_LOSS_T) and it disarms on the ground."""
    plain = tmp_path / "plain.toml"  # a vehicle file: no unidentified stack's floors assumed
    plain.write_text("[vehicle]\nmass_kg = 1.0\n")
    with vehicle_for_fly(speed=2.0, autopilot=autopilot) as (url, veh):
        rc, out, err = _fly_subprocess(
            [
                HOP,
                "--connect",
                url,
                "--autopilot",
                autopilot,
                "--vehicle",
                str(plain),
                "--set-params",
                "--log",
                str(tmp_path / "f.mcap"),
            ],
            kill_after_line="mission   seg 2",
            sig=signal.SIGKILL,
        )
        assert rc == -signal.SIGKILL, err[-2000:]
        killed = time.monotonic()
        while veh.mode != mode and time.monotonic() - killed < 10.0:
            time.sleep(0.05)
        to_safe_s = time.monotonic() - killed
        assert veh.mode == mode, (veh.mode, err[-2000:])
        # ArduPilot: FS_GCS_TIMEOUT 0.5 s (vehicle time; the face's 2.5 s wall floor) after the last
        # heartbeat; PX4: COM_OF_LOSS_T 0.5 s after the last setpoint
        assert to_safe_s < 3.5
        while veh.armed and time.monotonic() - killed < 40.0:
            time.sleep(0.1)
        assert not veh.armed and veh.on_ground()


@pytest.mark.slow
def test_a_hung_loop_stops_the_heartbeat_and_the_vehicle_lands(tmp_path):
    """The control loop stalls for 6 s (here: inside its own event printer) — the GCS heartbeat
    stops after LIVENESS_S, the built-in vehicle's GCS failsafe (GCS_ACTION land, set by fly)
    lands it; when the loop wakes it sees the vehicle out of offboard and hands over."""
    stalled = []
    seen = {}

    def say(line: str) -> None:
        if "mission complete" in line and not stalled:
            stalled.append(time.monotonic())
            time.sleep(6.0)
            seen.update(mode=veh.mode, gcs_failsafes=veh.counters["gcs_failsafe"], armed=veh.armed)

    with vehicle_for_fly(speed=4.0) as (url, veh):
        opts = FlyOptions(connect=url, set_params=True, quiet=True, log_path=str(tmp_path / "h.mcap"))
        s = fly(load_mission(HOP), opts, say)
    assert stalled and s.heartbeats_withheld >= 2
    # the setpoint loss (SP_TIMEOUT 0.5 s) held it first; the GCS loss (0.5 s) then landed it
    # (landed and disarmed within the stall: the builtin face is back in MANUAL, nothing to hand over)
    assert seen["gcs_failsafes"] == 1 and seen["mode"] in ("LAND", "MANUAL"), seen
    assert s.reason == "vehicle left offboard" and "left offboard" in s.aborted
    assert s.exit_action is None or s.exit_action["confirmed"]


@pytest.mark.slow
def test_a_gust_beyond_the_vehicles_authority_aborts_to_land(tmp_path):
    """A 6 N gust on the 1 kg built-in vehicle from vehicle time 24 s (6 m/s², beyond the certified
    box ±0.5 m/s² and beyond its tilt-limited authority to hold): a guard ends the flight — the
    disturbance estimate outside its box for 1 s, the tracking error or the fence, whichever comes
    first — and the
    vehicle is handed over to LAND."""
    rc, out, err = _fly_subprocess(
        [
            HOP,
            "--sim",
            "--sim-speed",
            "4",
            "--sim-args",
            "--wind-gust 24,60,0,6,0",
            "--log",
            str(tmp_path / "g.mcap"),
        ]
    )
    s = json.loads(out)
    assert rc == 3, err[-3000:]
    guards = ("x the certified box", "fence", "tracking error")
    assert s["aborted"] is not None and any(g in s["aborted"] for g in guards), s["aborted"]
    assert s["exit_action"]["mode"] == "LAND" and s["exit_action"]["confirmed"] is True


@pytest.mark.slow
def test_on_loss_hold_holds_then_lands_and_rtl_returns(tmp_path):
    """--on-loss hold: SIGTERM mid-mission holds (HOLD), then lands after HOLD_THEN_LAND_S of
    vehicle time; --on-loss rtl at the normal end: RTL, confirmed."""
    rc, out, err = _fly_subprocess(
        [HOP, "--sim", "--sim-speed", "4", "--on-loss", "hold", "--log", str(tmp_path / "h.mcap")],
        kill_after_line="mission   seg 2",
        sig=signal.SIGTERM,
    )
    s = json.loads(out)
    assert rc == 3, err[-2000:]
    assert s["exit_action"]["mode"] == "HOLD" and s["exit_action"]["confirmed"]
    assert s["exit_action"]["then"]["mode"] == "LAND" and s["exit_action"]["then"]["confirmed"]
    assert s["failsafe"]["parameters"]["GCS_ACTION"] == 1.0
    rc, out, err = _fly_subprocess(
        [
            HOP,
            "--sim",
            "--sim-speed",
            "4",
            "--on-loss",
            "rtl",
            "--hover",
            "1",
            "--log",
            str(tmp_path / "r.mcap"),
        ]
    )
    s = json.loads(out)
    assert rc == 0 and s["completed"], err[-2000:]
    assert (
        s["exit_action"]["mode"] == "RTL"
        and s["exit_action"]["confirmed"]
        and s["exit_action"]["policy"] == "rtl"
    )


class _ArmingLink:
    """A link whose vehicle answers the first arms with ``answers`` (then ACCEPTED)."""

    def __init__(self, answers):
        self.answers, self.asked, self.polled = list(answers), 0, 0.0
        self.heartbeat, self.latest = None, {}
        self.statustexts = ["Preflight Fail: ekf2 missing data"]

    def command(self, command, *params, timeout=3.0):
        self.asked += 1
        return self.answers.pop(0) if self.answers else mavlink.MAV_RESULT_ACCEPTED

    def last_statustext(self):
        return self.statustexts[-1]

    def poll(self, s):
        self.polled += s


def test_an_arm_temporarily_rejected_is_asked_again_and_any_other_refusal_ends_it():
    """PX4 right after boot answers an arm with TEMPORARILY_REJECTED while its preflight checks
    run (measured on a fresh SIH): fly asks again once a second, saying so once, and arms when
    the vehicle accepts; a DENIED is the vehicle's answer and ends it at once, naming it."""
    from types import SimpleNamespace

    from gcs_regulator.errors import LinkError
    from gcs_regulator.fly.session import Flight

    said, events = [], []
    rej = mavlink.MAV_RESULT_TEMPORARILY_REJECTED
    f = SimpleNamespace(link=_ArmingLink([rej, rej, rej]), say=said.append, event=lambda *a: events.append(a))
    Flight.arm(f)
    assert f.link.asked == 4 and f.link.polled == 3.0 and events[-1][0] == "armed"
    assert len(said) == 1 and "temporarily rejected" in said[0] and "ekf2 missing data" in said[0]
    f = SimpleNamespace(link=_ArmingLink([rej, mavlink.MAV_RESULT_DENIED]), say=said.append, event=None)
    with pytest.raises(LinkError, match="arming refused: DENIED"):
        Flight.arm(f)
    assert f.link.asked == 2


def test_a_health_report_silent_as_long_as_the_links_loss_explains_is_not_a_fault():
    import numpy as np

    from gcs_regulator.fly.guards import HEALTH_STALE_INTERVALS, Guards, stale_intervals
    from gcs_regulator.link.gcs import GIVE_UP_PROBABILITY

    # independent: the fewest losses in a row whose chance at 30 % loss is at most P
    n = next(k for k in range(1, 100) if 0.3**k <= GIVE_UP_PROBABILITY)
    assert stale_intervals(0.3) == n and stale_intervals(0.0) == HEALTH_STALE_INTERVALS
    for loss, faulted in ((0.0, True), (0.3, False)):
        g = Guards(None, (0.5, 0.5, 0.5))
        g.good_once.add("ESTIMATOR_STATUS")
        for age in np.arange(0.0, 2.0, 0.02):  # a 2 Hz report, heard every 0.5 s
            g._stale({"ESTIMATOR_STATUS": age % 0.5}, 0.02, loss)
        # then silent 3.5 s: past HEALTH_STALE_S, within what 30 % loss explains at 2 Hz
        assert (g._stale({"ESTIMATOR_STATUS": 3.5}, 0.02, loss) is not None) is faulted, loss


def test_an_arm_refused_for_a_gcs_failsafe_that_clears_by_itself_is_asked_again():
    """ArduCopter refuses an arm with FAILED, "Arm: GCS failsafe on", when the previous flight's
    station left and this one's heartbeats have not yet been seen (a campaign's reused SITL:
    9 of 160 flights, one of them read after "GCS Failsafe Cleared"): fly asks again as for a temporary rejection; another FAILED ends it."""
    from types import SimpleNamespace

    from gcs_regulator.errors import LinkError
    from gcs_regulator.fly.session import Flight

    failed = mavlink.MAV_RESULT_FAILED
    link = _ArmingLink([failed, failed])
    link.statustexts = ["Arm: GCS failsafe on"]
    f = SimpleNamespace(link=link, say=lambda s: None, event=lambda *a: None)
    Flight.arm(f)
    assert link.asked == 3
    link = _ArmingLink([failed])
    link.statustexts = ["GCS Failsafe Cleared"]
    Flight.arm(SimpleNamespace(link=link, say=lambda s: None, event=lambda *a: None))
    assert link.asked == 2
    link = _ArmingLink([failed])
    link.statustexts = ["PreArm: Throttle below failsafe"]
    f = SimpleNamespace(link=link, say=lambda s: None, event=None)
    with pytest.raises(LinkError, match="arming refused: FAILED"):
        Flight.arm(f)
