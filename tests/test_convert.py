"""``mission convert`` among .toml, .plan and .waypoints: what is written reads back as the same
mission (the project's readers, and pymavlink's own waypoint loader for what MAVProxy reads)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ROOT
from gcs_regulator.cli import main
from gcs_regulator.mission.geodesy import geodetic_to_nwu
from gcs_regulator.mission.qgc_plan import load_plan, read_plan
from gcs_regulator.mission.toml_file import load_mission

HOME = (-35.363261, 149.165230, 584.0)
HOME_ARG = ",".join(f"{v}" for v in HOME)


@pytest.mark.parametrize("name", ["paper_example", "square", "short_hop"])
def test_a_toml_mission_as_a_plan_reads_back_as_the_same_waypoints_and_times(name, tmp_path, capsys):
    src = ROOT / "missions" / f"{name}.toml"
    m = load_mission(str(src))
    out = tmp_path / f"{name}.plan"
    assert main(["mission", "convert", str(src), str(out), "--home", HOME_ARG, "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["waypoints"] == len(m.waypoints_m) and any("permissible_error_m" in w for w in r["not_carried"])
    back = load_plan(str(out))
    here = m.waypoints_m + (0 if m.origin_m is None else m.origin_m)
    # a zero-length segment is the hold of the waypoint it stays at: the same places and times
    np.testing.assert_allclose(back.waypoints_m, here, atol=1e-3)
    np.testing.assert_allclose(back.times_s, m.times_s, atol=1e-3)
    # each waypoint item where the geodesy (an independent pymap3d round trip) puts it
    doc = read_plan(str(out))
    wps = [it for it in doc["mission"]["items"] if it["command"] == 16]
    assert len(wps) == len({tuple(p) for p in np.round(here, 9)}) or len(wps) <= len(here)
    for it in wps:
        lat, lon, alt = it["params"][4:7]
        p = geodetic_to_nwu(lat, lon, HOME[2] + alt, HOME)
        assert np.min(np.linalg.norm(here - p, axis=1)) < 1e-3


def test_a_plan_as_waypoints_loads_in_pymavlink_as_the_same_items(tmp_path, capsys):
    from pymavlink import mavwp

    plan = ROOT / "missions" / "cmac_box.plan"
    wpl = tmp_path / "box.waypoints"
    assert main(["mission", "convert", str(plan), str(wpl)]) == 0
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(wpl))
    # the items our reader sees in it (the plan's own, and its timing as a DO_CHANGE_SPEED)
    items = read_plan(str(wpl))["mission"]["items"]
    assert n == len(items) + 1  # line 0 is home, as MAVProxy writes it
    assert [it["command"] for it in items if it["command"] != 178] == [
        it["command"] for it in read_plan(str(plan))["mission"]["items"]
    ]
    for k, it in enumerate(items, start=1):
        w = loader.wp(k)
        assert w.command == it["command"]
        if it["command"] in (16, 21, 22):
            assert (w.x, w.y, w.z) == pytest.approx(tuple(it["params"][4:7]), abs=1e-6)
    again = load_plan(str(wpl))
    m = load_plan(str(plan))
    np.testing.assert_allclose(again.waypoints_m, m.waypoints_m, atol=0.02)
    np.testing.assert_allclose(again.times_s, m.times_s, atol=0.01)


def test_a_plan_as_toml_flies_the_same_timed_mission(tmp_path, capsys):
    plan = ROOT / "missions" / "cmac_box.plan"
    toml = tmp_path / "box.toml"
    assert main(["mission", "convert", str(plan), str(toml), "--speed", "2"]) == 0
    m, back = load_plan(str(plan), speed_m_s=2.0), load_mission(str(toml))
    np.testing.assert_allclose(back.waypoints_m, m.waypoints_m, atol=1e-9)
    np.testing.assert_allclose(back.times_s, m.times_s, atol=1e-9)
    assert "-35.3632610" in toml.read_text().splitlines()[0]  # the planned home kept in a comment


@pytest.mark.parametrize(
    ("argv", "why"),
    [
        (["missions/short_hop.toml", "{tmp}/x.plan"], "--home"),
        (["missions/short_hop.toml", "{tmp}/x.plan", "--home", "91,0,0"], "--home"),
        (["missions/short_hop.toml", "{tmp}/x.plan", "--home", "1,2"], "LAT,LON,ALT"),
        (["missions/short_hop.toml", "{tmp}/x.csv"], ".csv"),
        (["missions/short_hop.toml"], "IN OUT"),
        (["missions/none.toml", "{tmp}/x.toml"], "none.toml"),
        (["missions/short_hop.toml", "{tmp}/x.toml", "--speed", "2"], "--speed"),
        (["missions/cmac_box.plan", "{tmp}/x.toml", "--speed", "-1"], "--speed"),
    ],
)
def test_bad_conversions_are_one_line_and_exit_2(argv, why, tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(ROOT)
    assert main(["mission", "convert", *[a.format(tmp=tmp_path) for a in argv]]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and why in err[0], err
    assert not list(tmp_path.iterdir())  # nothing half-written


def test_upload_and_download_still_need_a_vehicle(capsys):
    assert main(["mission", "download", "-o", "x.plan"]) == 2
    assert "--connect" in capsys.readouterr().err
