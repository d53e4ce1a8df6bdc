"""Fault campaigns: the kinds parsed, the row measured from what a second link watched (drift
against an independent great-circle computation), the limits judged, the summary, the relay
that cuts a link, and the CLI's refusals."""

from __future__ import annotations

import json
import math
import socket
import subprocess
import sys
import time

import pytest

from conftest import ROOT
from gcs_regulator.scale import faults
from gcs_regulator.scale.faultflight import Relay

LAT0, LON0 = -35.363261, 149.165230


def _haversine_m(lat1, lon1, lat2, lon2) -> float:
    r = 6371008.8  # mean Earth radius: within 0.5 % of the ellipsoid's distance at this scale
    p1, p2 = math.radians(lat1), math.radians(lat2)
    a = (
        math.sin((p2 - p1) / 2) ** 2
        + math.cos(p1) * math.cos(p2) * math.sin(math.radians(lon2 - lon1) / 2) ** 2
    )
    return 2 * r * math.asin(math.sqrt(a))


def _watched(drift_north_m=1.2, drift_east_m=0.5, land_at=2.0, disarm_at=12.0, hit=0.45):
    dlat = drift_north_m / 111_132.0
    dlon = drift_east_m / (111_320.0 * math.cos(math.radians(LAT0)))
    modes = [(t, "GUIDED", True) for t in (8.0, 9.0, 10.0)]
    modes += [(10.0 + land_at, "LAND", True)]
    if disarm_at is not None:
        modes += [(10.0 + disarm_at, "LAND", False), (10.0 + disarm_at + 1, "LAND", False)]
    truth = [(10.0 + 0.1 * k, LAT0 + dlat * k / 100, LON0 + dlon * k / 100, None, None) for k in range(101)]
    pos = [(0.0, 0.0, 0.0, 0.0, 0.0)] + [
        (10.0 + 0.1 * k, 0.01 * k, 0.0, -3.0 + 0.03 * k, 0.3) for k in range(101)
    ]
    return {"modes": modes, "truth": truth, "position": pos, "hits": [(21.5, hit)] if hit else []}


def test_a_fault_is_a_kind_and_a_segment():
    assert faults.parse_fault("sigkill") == ("sigkill", 2)
    assert faults.parse_fault("link-cut@3") == ("link-cut", 3)
    for bad in ("sigkil", "gps-loss@0", "wind@x", "sigint@-1"):
        with pytest.raises(ValueError):
            faults.parse_fault(bad)


def test_the_row_is_measured_from_the_fault_on_the_vehicle_clock():
    w = _watched()
    row = faults.measure(w, "ardupilot", 10.0, {"LAND", "RTL", "BRAKE"})
    assert row["fired"] and row["safe_mode"] == "LAND"
    assert row["time_to_safe_mode_s"] == pytest.approx(2.0)
    expect = _haversine_m(w["truth"][0][1], w["truth"][0][2], w["truth"][-1][1], w["truth"][-1][2])
    assert row["drift_truth_m"] == pytest.approx(expect, rel=5e-3)
    assert row["drift_truth_m"] == pytest.approx(math.hypot(1.2, 0.5), rel=5e-3)
    assert row["drift_estimate_m"] == pytest.approx(1.0, abs=1e-9)  # x went 0 → 1 m
    assert row["touchdown_m_s"] == pytest.approx(0.45)  # the simulator's own report first
    assert row["final_armed"] is False and row["final_mode"] == "LAND"
    assert [m[1:] for m in row["modes"]] == [["GUIDED", True], ["LAND", True], ["LAND", False]]
    row.update(fault="sigkill")
    assert faults.outside_limits(row) == []


def test_without_a_report_the_touchdown_comes_from_the_truth_then_the_estimate():
    w = _watched(hit=None)
    assert faults.measure(w, "ardupilot", 10.0, {"LAND"})["touchdown_m_s"] == pytest.approx(0.3)
    w["truth"] = [
        (10.0 + k, LAT0, LON0, 600.0 + max(0.0, (4 - k) * 0.5), 0.8 if k < 4 else 0.0) for k in range(8)
    ]
    w["truth"].insert(0, (0.0, LAT0, LON0, 600.0, 0.0))
    assert faults.measure(w, "px4", 10.0, {"AUTO.LAND"})["touchdown_m_s"] == pytest.approx(0.8)


def test_every_limit_is_judged():
    base = faults.measure(_watched(), "ardupilot", 10.0, {"LAND"}) | {"fault": "sigkill"}
    late = faults.measure(_watched(land_at=5.5), "ardupilot", 10.0, {"LAND"}) | {"fault": "sigkill"}
    far = faults.measure(_watched(drift_north_m=2.5), "ardupilot", 10.0, {"LAND"})
    hard = faults.measure(_watched(hit=1.4), "ardupilot", 10.0, {"LAND"}) | {"fault": "sigint"}
    armed = faults.measure(_watched(disarm_at=None), "ardupilot", 10.0, {"LAND"}) | {"fault": "sigint"}
    assert faults.outside_limits(base) == []
    assert faults.outside_limits(late) == ["safe mode after 5.50 s"]
    assert faults.outside_limits(far | {"fault": "gps-loss"}) == ["drift 2.55 m"]
    assert faults.outside_limits(far | {"fault": "wind"}) == []  # beyond authority: drift excepted
    assert faults.outside_limits(hard) == ["touch-down 1.40 m/s"]
    assert faults.outside_limits(armed) == ["not disarmed"]
    assert faults.outside_limits({"fired": False}) == ["the fault never fired"]
    never = faults.measure(_watched(), "ardupilot", 10.0, {"RTL"}) | {"fault": "sigkill"}
    assert faults.outside_limits(never) == ["no safe mode"]


def test_the_summary_gives_worst_and_median_per_stack_and_fault():
    rows = []
    for k, t in enumerate((1.0, 2.0, 6.0)):
        r = faults.measure(_watched(land_at=t), "ardupilot", 10.0, {"LAND"})
        r |= {"stack": "ardupilot", "fault": "sigkill", "station": k > 0, "mission": f"m{k}"}
        r["outside"] = faults.outside_limits(r)
        r["within_limits"] = not r["outside"]
        rows.append(r)
    s = faults.summarise(rows, 60.0, "local", 2)
    alone, beside = s["groups"]
    assert (alone["station"], alone["flights"], alone["within_limits"]) == (False, 1, 1)
    assert (beside["flights"], beside["within_limits"], beside["outside_limits"]) == (2, 1, 1)
    assert beside["time_to_safe_mode_s"] == {"median": 4.0, "worst": 6.0, "n": 2}
    assert s["within_limits"] == 2 and s["flights_per_min"] == pytest.approx(3.0)


def test_the_tcp_relay_carries_both_ways_until_cut():
    srv = socket.create_server(("127.0.0.1", 0))
    srv.settimeout(5.0)
    relay = Relay(f"tcp:127.0.0.1:{srv.getsockname()[1]}")
    relay.start()
    try:
        c = socket.create_connection(("127.0.0.1", int(relay.url.rsplit(":", 1)[1])), timeout=5.0)
        v, _ = srv.accept()
        v.settimeout(5.0)
        c.sendall(b"to the vehicle")
        assert v.recv(100) == b"to the vehicle"
        v.sendall(b"to fly")
        assert c.recv(100) == b"to fly"
        relay.close()
        assert c.recv(100) == b""  # fly's side sees the link gone
    finally:
        relay.close()
        srv.close()


def test_the_udp_relay_carries_both_ways_until_cut():
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(5.0)
    probe = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    probe.bind(("127.0.0.1", 0))
    gcs_port = probe.getsockname()[1]  # the port the vehicle sends to (PX4's 14540 + i)
    probe.close()
    relay = Relay(f"udpin:127.0.0.1:{gcs_port}")
    relay.start()
    fly = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    fly.bind(("127.0.0.1", int(relay.url.rsplit(":", 1)[1])))
    fly.settimeout(5.0)
    try:
        vehicle.sendto(b"telemetry", ("127.0.0.1", gcs_port))
        data, relay_addr = fly.recvfrom(100)
        assert data == b"telemetry"
        fly.sendto(b"setpoint", relay_addr)
        assert vehicle.recvfrom(100)[0] == b"setpoint"
        relay.close()
        time.sleep(0.2)
        vehicle.sendto(b"lost", ("127.0.0.1", gcs_port))
        fly.settimeout(0.5)
        with pytest.raises(TimeoutError):
            fly.recvfrom(100)
    finally:
        relay.close()
        for s in (vehicle, fly):
            s.close()


def _campaign(*args):
    return subprocess.run(
        [sys.executable, "-m", "gcs_regulator.cli", "campaign", *args],
        capture_output=True, text=True, cwd=ROOT, timeout=60,
    )  # fmt: skip


@pytest.mark.parametrize(
    "args, says",
    [
        (["--sitl", "builtin", "--fault", "sigkill"], "needs a real SITL"),
        (["--sitl", "px4:/bin/true", "--fault", "wind"], "px4 cannot inject wind"),
        (["--sitl", "ardupilot:/bin/true", "--fault", "sigkil"], "unknown fault 'sigkil'"),
        (["--sitl", "ardupilot:/bin/true", "--fault", "sigkill@9"], "has 3 segments, no segment 9"),
        (["--sitl", "ardupilot:/bin/true", "--station"], "--station: only with --fault"),
        (
            ["--sitl", "ardupilot:/bin/true", "--fault", "sigint", "--setpoints", "position"],
            "--setpoints attitude",
        ),
    ],
)
def test_a_bad_fault_campaign_is_one_line_and_exit_2(tmp_path, args, says):
    out = tmp_path / "rows.jsonl"
    p = _campaign("--random", "1", "--out", str(out), *args)
    assert p.returncode == 2, p.stderr
    assert says in p.stderr and len(p.stderr.strip().splitlines()) == 1, p.stderr
    assert not out.exists()


def test_a_fault_row_has_every_column_even_when_the_flight_never_happened():
    from gcs_regulator.scale.flights import fault_row

    job = {"mission": "m", "setpoints": "attitude", "seed": 3}
    cfg = {"stack": "px4", "fault": {"kind": "gps-loss", "segment": 2, "station": False}}
    row = fault_row(job, cfg, {}, "RuntimeError: the SITL did not start", 1.0)
    assert set(row) == set(faults.COLUMNS)
    assert row["within_limits"] is False and row["outside"] == ["the fault never fired"]
    json.dumps(row, allow_nan=False)


def test_the_watcher_listens_to_each_instances_own_system_id():
    from gcs_regulator.scale.sitl import Instance

    # PX4's SITL rcS: param set MAV_SYS_ID $((px4_instance+1)); ArduCopter -I i keeps SYSID_THISMAV 1
    assert [Instance("px4", i, "", "", None).system_id for i in range(3)] == [1, 2, 3]
    assert [Instance("ardupilot", i, "", "", None).system_id for i in range(3)] == [1, 1, 1]
