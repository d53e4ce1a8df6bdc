"""The MAVLink mission protocol: our client against the built-in vehicle's server, on a lossy
link, through the CLI, and with third-party ground software (MAVProxy ``wp load``, MAVSDK
``mission_raw``), then flown with ``fly --from-vehicle``."""

from __future__ import annotations

import dataclasses
import json
import math
import os
import socket
import subprocess
import sys
import threading
import time

import pytest

from gcs_regulator.cli import main
from gcs_regulator.errors import LinkTimeout
from gcs_regulator.fly import stop_process
from gcs_regulator.link import missions
from gcs_regulator.mission.qgc_plan import read_plan, simple_items
from simtools import spawn_mavproxy, vehicle_in_thread
from sim.vehicle import SimConfig, SimVehicle

PLAN = os.path.join(os.path.dirname(__file__), "..", "missions", "cmac_box.plan")


def _items():
    return simple_items(read_plan(PLAN), PLAN)


def _same(a, b):
    """Items equal as MAVLink carries them: lat/lon to 1e-7 deg, the rest exactly (NaN = NaN)."""
    assert len(a) == len(b)
    for x, y in zip(a, b):
        assert (x.command, x.frame, x.autocontinue) == (y.command, y.frame, y.autocontinue)
        for p, q in zip(x.params, y.params):
            assert (math.isnan(p) and math.isnan(q)) or p == pytest.approx(q, abs=1e-6)
        assert abs(x.lat_deg - y.lat_deg) <= 1e-7 and abs(x.lon_deg - y.lon_deg) <= 1e-7
        assert x.alt_m == pytest.approx(y.alt_m, abs=1e-4)


def _nan_as_zero(items):
    """The items as a tool that writes no NaN (a waypoint file, MAVSDK) sends them."""
    return [
        dataclasses.replace(it, params=tuple(0.0 if math.isnan(v) else v for v in it.params)) for it in items
    ]


def _free_udp_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


@pytest.mark.parametrize("loss", [0.0, 0.1])
def test_upload_then_download_gives_the_same_items_even_on_a_lossy_link(loss):
    items = _items()
    with vehicle_in_thread(loss=loss, seed=7) as (link, veh):
        missions.upload(link, items, timeout_s=30)
        assert len(veh.missions.lists[0]) == len(items)
        got = missions.download(link, timeout_s=30)
    _same(got, items)


def test_an_upload_that_stalls_fails_clearly_and_the_vehicle_keeps_its_mission():
    items = _items()
    with vehicle_in_thread(seed=3) as (link, veh):
        missions.upload(link, items[:3])
        before = list(veh.missions.lists[0])
        veh.wire.config = dataclasses.replace(veh.wire.config, loss=0.85)  # the link now drops 85 % both ways
        with pytest.raises(LinkTimeout, match="mission upload: not acknowledged"):
            missions.upload(link, items, timeout_s=2.0)
        assert veh.missions.lists[0] == before  # never half-stored
        deadline = time.monotonic() + 10
        while veh.missions.upload is not None and time.monotonic() < deadline:
            time.sleep(0.1)
        assert (
            veh.missions.upload is None and veh.missions.lists[0] == before
        )  # the stalled upload was cancelled


def _vehicle(port, **kw):
    v = SimVehicle(SimConfig(url=f"udpout:127.0.0.1:{port}", **kw))
    th = threading.Thread(target=v.run, daemon=True)
    th.start()
    return v, th


def test_mission_cli_uploads_and_downloads_a_plan(tmp_path, capsys):
    port = _free_udp_port()
    v, th = _vehicle(port)
    try:
        assert main(["mission", "upload", PLAN, "--connect", f"udpin:127.0.0.1:{port}", "--json"]) == 0
        up = json.loads(capsys.readouterr().out)
        assert up["items"] == len(_items()) == len(v.missions.lists[0])
        out = tmp_path / "down.plan"
        assert (
            main(["mission", "download", "--connect", f"udpin:127.0.0.1:{port}", "-o", str(out), "--json"])
            == 0
        )
        down = json.loads(capsys.readouterr().out)
    finally:
        v.stop()
        th.join(5)
    assert down["items"] == up["items"]
    _same(simple_items(read_plan(str(out)), str(out)), _items())
    assert down["home_lat_lon_alt"] == pytest.approx(
        [v.config.home_lat_deg, v.config.home_lon_deg, v.config.home_alt_m], abs=1e-6
    )


def test_mission_cli_bad_input_is_one_line_and_exit_2(tmp_path, capsys):
    bad = tmp_path / "x.plan"
    bad.write_text(
        json.dumps(
            {
                "fileType": "Plan",
                "mission": {
                    "items": [{"type": "ComplexItem", "complexItemType": "survey"}],
                    "plannedHomePosition": [0, 0, 0],
                },
            }
        )
    )
    assert main(["mission", "upload", str(bad), "--connect", "udpin:127.0.0.1:0"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "survey" in err


def _sim_process(port, *args):
    return subprocess.Popen(
        [sys.executable, "-m", "sim", "--connect", f"udpout:127.0.0.1:{port}", "--quiet", *args],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )


def _fly_from_vehicle(port, tmp_path, name, *extra):
    plain = tmp_path / "plain.toml"  # a vehicle file: no unidentified stack's floors assumed
    plain.write_text("[vehicle]\nmass_kg = 1.0\n")
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "gcs_regulator.cli",
            "fly",
            "--from-vehicle",
            "--connect",
            f"udpin:127.0.0.1:{port}",
            "--set-params",
            "--json",
            "--speed",
            "2",
            "--log",
            str(tmp_path / f"{name}.mcap"),
            "--vehicle",
            str(plain),
            *extra,
        ],
        capture_output=True,
        text=True,
        timeout=240,
    )
    assert out.returncode == 0, out.stderr[-3000:]
    return json.loads(out.stdout)


def _download(port):
    from gcs_regulator.cli.mission import connect_vehicle

    link = connect_vehicle(f"udpin:127.0.0.1:{port}", None)
    try:
        return missions.download(link)
    finally:
        link.close()


@pytest.mark.slow
def test_mavproxy_wp_load_then_fly_from_vehicle(tmp_path):
    pytest.importorskip("pexpect")
    pytest.importorskip("MAVProxy")
    items = _items()
    home = read_plan(PLAN)["mission"]["plannedHomePosition"]
    wpl = [
        "QGC WPL 110",
        f"0\t1\t0\t16\t0\t0\t0\t0\t{home[0]:.7f}\t{home[1]:.7f}\t{home[2]:.3f}\t1",
    ]  # line 0: home, as MAVProxy writes
    for k, it in enumerate(items, start=1):
        p = [0.0 if math.isnan(v) else v for v in it.params]
        wpl.append(
            f"{k}\t0\t{it.frame}\t{it.command}\t{p[0]:g}\t{p[1]:g}\t{p[2]:g}\t{p[3]:g}\t{it.lat_deg:.7f}\t{it.lon_deg:.7f}\t{it.alt_m:.3f}\t1"
        )
    path = tmp_path / "box.txt"
    path.write_text("\n".join(wpl) + "\n")
    port = _free_udp_port()
    proc = _sim_process(port, "--autopilot", "ardupilot", "--time-factor", "2")
    child = spawn_mavproxy(port, tmp_path)
    try:
        child.expect("online system 1", timeout=30)
        child.sendline(f"wp load {path}")
        child.expect(r"Sent all (\d+) waypoints", timeout=30)
        assert int(child.match.group(1)) == len(items) + 1
        child.sendline("exit")
        child.close(force=True)
        got = _download(port)  # ArduPilot's face: item 0 is home
        _same(got[1:], _nan_as_zero(items))
        s = _fly_from_vehicle(port, tmp_path, "mavproxy", "--set-params")
    finally:
        child.close(force=True)
        stop_process(proc)
    assert s["completed"] and max(s["waypoint_errors_m"]) < 0.01 and len(s["waypoint_errors_m"]) == 5


@pytest.mark.slow
def test_mavsdk_mission_raw_upload_then_fly_from_vehicle(tmp_path):
    mavsdk = pytest.importorskip("mavsdk")
    from mavsdk.plugins.mission_raw import MissionItem, MissionRaw

    items = _items()
    port = _free_udp_port()
    proc = _sim_process(port, "--time-factor", "2")
    m = mavsdk.Mavsdk(mavsdk.Configuration.create_with_component_type(mavsdk.ComponentType.GROUND_STATION))
    try:
        assert m.add_any_connection(f"udpin://127.0.0.1:{port}") == mavsdk.ConnectionResult.SUCCESS
        system = m.first_autopilot(15.0)
        assert system is not None
        raw = MissionRaw(system)
        raw.upload_mission(
            [
                MissionItem(
                    k,
                    it.frame,
                    it.command,
                    1 if k == 0 else 0,
                    it.autocontinue,
                    *[0.0 if math.isnan(v) else v for v in it.params],
                    int(round(it.lat_deg * 1e7)),
                    int(round(it.lon_deg * 1e7)),
                    it.alt_m,
                    0,
                )
                for k, it in enumerate(items)
            ]
        )
        back = raw.download_mission()
        assert [(b.command, b.x, b.y) for b in back] == [
            (it.command, int(round(it.lat_deg * 1e7)), int(round(it.lon_deg * 1e7))) for it in items
        ]
    finally:
        m.destroy()
    try:
        _same(_download(port), _nan_as_zero(items))
        s = _fly_from_vehicle(port, tmp_path, "mavsdk")
    finally:
        stop_process(proc)
    assert s["completed"] and max(s["waypoint_errors_m"]) < 0.01 and len(s["waypoint_errors_m"]) == 5
