"""Guards with ages: each health report is good once on its own, and one that falls silent is
asked again after a second and ends the flight after three; the guards that do not read the
lost estimate still run while the brake stops the vehicle; a stopped stream another station
turned off comes back (docs/safety.md)."""

from __future__ import annotations

import json
import threading
import time
import types

import pytest

from conftest import ROOT
from gcs_regulator.fly.guards import HEALTH_STALE_S, Fence, Guards
from gcs_regulator.link.mavlink import mavlink
from gcs_regulator.link.streams import HEALTH_SILENT_S, StreamKeeper
from simtools import vehicle_for_fly

HOP = str(ROOT / "missions" / "short_hop.toml")
GOOD_EKF = types.SimpleNamespace(
    flags=mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_POS_HORIZ_ABS,
    velocity_variance=0.05,
    pos_horiz_variance=0.05,
    compass_variance=0.05,
)
BAD_EKF = types.SimpleNamespace(**(vars(GOOD_EKF) | {"flags": mavlink.ESTIMATOR_ATTITUDE}))
GOOD_FIX = types.SimpleNamespace(fix_type=3, satellites_visible=12)


def _guards():
    now = [0.0]
    return Guards(None, (0.5, 0.5, 0.6), clock=lambda: now[0]), now


def test_a_report_that_was_good_and_falls_silent_ends_the_flight_after_its_limit():
    g, now = _guards()
    latest = {"EKF_STATUS_REPORT": GOOD_EKF}
    assert g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {"EKF_STATUS_REPORT": 0.1}) is None
    now[0] = 2.0
    assert (
        g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {"EKF_STATUS_REPORT": HEALTH_STALE_S - 0.1})
        is None
    )
    fault = g.check(
        latest, (0, 0, 2), (0, 0, 0), "takeoff", True, {"EKF_STATUS_REPORT": HEALTH_STALE_S + 0.1}
    )
    assert fault is not None and "EKF_STATUS_REPORT silent" in fault  # in every phase, not the mission's only


def test_a_report_never_good_is_no_fault_and_each_report_is_good_on_its_own():
    g, now = _guards()
    # the EKF report bad from the start (never good), the fix good: the EKF's flags are no fault
    latest = {"EKF_STATUS_REPORT": BAD_EKF, "GPS_RAW_INT": GOOD_FIX}
    for t in (0.0, 0.6, 1.2):
        now[0] = t
        assert g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {}) is None
    assert g.good_once == {"GPS_RAW_INT"}
    # nor is a report that never came: no tick with no report makes it "good once"
    g2, _ = _guards()
    assert g2.check({}, (0, 0, 2), (0, 0, 0), "mission", True, {}) is None and not g2.good_once
    assert g2.check({}, (0, 0, 2), (0, 0, 0), "mission", True, {"EKF_STATUS_REPORT": 99.0}) is None
    # once good, its fault counts (after the persistence)
    latest = {"EKF_STATUS_REPORT": GOOD_EKF}
    g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {})
    latest = {"EKF_STATUS_REPORT": BAD_EKF}
    now[0] = 2.0
    assert g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {}) is None
    now[0] = 2.6
    assert "estimator degraded" in g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {})


class _Link:
    def __init__(self):
        self.counts, self.sent, self.latest_wall = {}, [], {}
        self.loss = 0.0

    def measured_loss(self):
        return self.loss

    def send_command(self, command, *params):
        self.sent.append((command, *params))


def test_a_silent_health_stream_is_asked_again_each_second_and_one_never_heard_is_not():
    link, said = _Link(), []
    k = StreamKeeper(
        link, (), 50.0, health=(("EKF_STATUS_REPORT", 5.0), ("ESTIMATOR_STATUS", 5.0)),
        on_silent=lambda name, s: said.append((name, round(s, 1))),
    )  # fmt: skip
    t0 = k._t0
    link.latest_wall = {"EKF_STATUS_REPORT": t0}
    k.check(t0 + 0.5)
    assert link.sent == []
    k.check(t0 + HEALTH_SILENT_S + 0.1)
    k.check(t0 + HEALTH_SILENT_S + 0.5)  # within a second of the last request: not again
    assert link.sent == [
        (mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, 200000.0)
    ]
    k.check(t0 + 2 * HEALTH_SILENT_S + 0.2)
    assert len(link.sent) == 2 and said[0] == ("EKF_STATUS_REPORT", 1.1) and k.health_requests == 2


def test_the_brake_still_ends_on_the_fence_the_log_and_the_tracking_error():
    from gcs_regulator.fly.loop import Loop

    fence = Fence((-5.0, -5.0, -1.0), (5.0, 5.0, 5.0), 0.5)
    flight = types.SimpleNamespace(
        log=types.SimpleNamespace(log_error=None), guards=types.SimpleNamespace(fence=fence)
    )
    lp = types.SimpleNamespace(flight=flight, opts=types.SimpleNamespace(max_error_m=1.0))
    s = types.SimpleNamespace(x=[0.0] * 12)
    assert Loop._braking_fault(lp, s, {"position_error_m": 0.2}) is None
    assert "from the brake's reference" in Loop._braking_fault(lp, s, {"position_error_m": 1.5})
    s.x = [6.0, 0, 0, 0, 2.0] + [0.0] * 7
    assert "fence" in Loop._braking_fault(lp, s, {"position_error_m": 0.2})
    flight.log.log_error = "disk full"
    assert "log failed" in Loop._braking_fault(lp, s, {"position_error_m": 0.2})


def test_a_box_with_a_zero_axis_is_refused(tmp_path):
    from gcs_regulator.errors import InputError
    from gcs_regulator.mission.toml_file import load_mission

    p = tmp_path / "m.toml"
    p.write_text(
        open(HOP).read().replace("[mission]", "[design]\ndisturbance_m_s2 = [0.5, 0.5, 0.0]\n\n[mission]", 1)
    )
    with pytest.raises(InputError, match="zero axis"):
        load_mission(str(p))


def _stop_stream_mid_mission(veh, msg_id, done, stubborn):
    """As another station does: the stream turned off once the vehicle is up; ``stubborn``:
    the vehicle then ignores every request to start it again."""
    while not done.is_set() and not (veh.armed and veh.x[4] > 1.5):
        time.sleep(0.05)
    time.sleep(1.0)
    veh.wire.set_interval(msg_id, -1, veh.t)
    if stubborn:
        original = veh.wire.set_interval
        veh.wire.set_interval = lambda mid, *a, **k: False if mid == msg_id else original(mid, *a, **k)


@pytest.mark.slow
@pytest.mark.network
@pytest.mark.parametrize("stubborn", [False, True])
def test_a_health_stream_turned_off_mid_flight_comes_back_or_ends_the_flight(stubborn, tmp_path, capsys):
    from gcs_regulator.cli import main

    done = threading.Event()
    with vehicle_for_fly(speed=2.0, autopilot="ardupilot") as (url, veh):
        th = threading.Thread(
            target=_stop_stream_mid_mission,
            args=(veh, mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT, done, stubborn),
        )
        th.start()
        try:
            plain = tmp_path / "plain.toml"  # a vehicle file: no unidentified stack's floors assumed
            plain.write_text("[vehicle]\nmass_kg = 1.0\n")
            argv = ["fly", HOP, "--connect", url, "--set-params", "--json", "--vehicle", str(plain)]
            rc = main([*argv, "--log", str(tmp_path / "f.mcap")])
        finally:
            done.set()
            th.join(10)
    out = capsys.readouterr()
    s = json.loads(out.out)
    assert "EKF_STATUS_REPORT silent for" in out.err and "asked again" in out.err
    if stubborn:
        assert rc == 3 and "EKF_STATUS_REPORT silent" in (s["aborted"] or ""), s["aborted"]
        assert s["exit_action"]["mode"] == "LAND" and s["exit_action"]["confirmed"]
    else:
        assert rc == 0 and s["completed"], s["reason"]


def test_a_slow_report_is_stale_only_after_several_of_its_own_intervals():
    """A 1 Hz report (the built-in plain face's) that misses two in a row over a lossy radio is
    not stale at 3 s; four of its intervals silent, it is."""
    g, now = _guards()
    latest = {"ESTIMATOR_STATUS": GOOD_EKF}
    for k in range(200):  # 10 s of 20 Hz ticks, a report every second: ages 0 … 0.95 s
        now[0] = k * 0.05
        assert (
            g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {"ESTIMATOR_STATUS": (k % 20) * 0.05})
            is None
        )
    t0 = now[0]
    for age in (1.0, 2.0, 3.05, 3.9):  # two (and a bit) missed: not yet
        now[0] = t0 + age
        assert g.check(latest, (0, 0, 2), (0, 0, 0), "mission", True, {"ESTIMATOR_STATUS": age}) is None
    now[0] = t0 + 4.1
    assert "ESTIMATOR_STATUS silent" in g.check(
        latest, (0, 0, 2), (0, 0, 0), "mission", True, {"ESTIMATOR_STATUS": 4.1}
    )
