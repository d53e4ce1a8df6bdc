"""QGroundControl plans and geodetic missions: the conversion against an independent computation,
the check of a plan against the equivalent local mission, the written plan's round trip, bad input."""

from __future__ import annotations

import json
import math
import os

import numpy as np
import pytest

from conftest import ROOT
from gcs_regulator.cli import main
from gcs_regulator.mission.geodesy import geodetic_to_nwu, nwu_to_geodetic
from gcs_regulator.mission.qgc_plan import load_plan

# WGS84, for the tests' own geodetic -> ENU (closed form: geodetic -> ECEF, then the ENU rotation)
A_M = 6378137.0
F = 1 / 298.257223563
E2 = F * (2 - F)
#: a real field: the ArduPilot SITL's home (Canberra Model Aircraft Club)
HOME = (-35.363261, 149.165230, 584.0)


def ecef(lat, lon, h):
    la, lo = math.radians(lat), math.radians(lon)
    n = A_M / math.sqrt(1 - E2 * math.sin(la) ** 2)
    return np.array(
        [
            (n + h) * math.cos(la) * math.cos(lo),
            (n + h) * math.cos(la) * math.sin(lo),
            (n * (1 - E2) + h) * math.sin(la),
        ]
    )


def enu(lat, lon, h, ref):
    la, lo = math.radians(ref[0]), math.radians(ref[1])
    d = ecef(lat, lon, h) - ecef(*ref)
    r = np.array(
        [
            [-math.sin(lo), math.cos(lo), 0.0],
            [-math.sin(la) * math.cos(lo), -math.sin(la) * math.sin(lo), math.cos(la)],
            [math.cos(la) * math.cos(lo), math.cos(la) * math.sin(lo), math.sin(la)],
        ]
    )
    return r @ d


@pytest.mark.parametrize("lat0", [0.0, 47.0, 70.0])
def test_geodesy_against_a_second_computation_within_a_millimetre_at_a_kilometre(lat0):
    ref = (lat0, 8.5, 400.0)
    rng = np.random.default_rng(int(lat0))
    for bearing in np.linspace(0, 2 * np.pi, 8, endpoint=False):
        # a point ~1 km away in this direction, 30 m up: its coordinates from the second computation's inverse-free forward map
        dlat = 1000.0 * math.cos(bearing) / 111_000.0
        dlon = 1000.0 * math.sin(bearing) / (111_000.0 * math.cos(math.radians(lat0)))
        lat, lon, h = lat0 + dlat, 8.5 + dlon, 430.0 + rng.uniform(-5, 5)
        want = enu(lat, lon, h, ref)
        assert 900 < np.hypot(want[0], want[1]) < 1100
        got = geodetic_to_nwu(lat, lon, h, ref)
        assert np.abs(got - np.array([want[1], -want[0], want[2]])).max() < 1e-3
        back = nwu_to_geodetic(got, ref)
        assert abs(back[0] - lat) < 1e-9 and abs(back[1] - lon) < 1e-9 and abs(back[2] - h) < 1e-3


def _item(cmd, lat, lon, alt, hold=0.0, frame=3, jump=1):
    return {
        "type": "SimpleItem",
        "command": cmd,
        "frame": frame,
        "autoContinue": True,
        "doJumpId": jump,
        "AMSLAltAboveTerrain": None,
        "Altitude": alt,
        "AltitudeMode": 1,
        "params": [hold, 0, 0, None, lat, lon, alt],
    }


def _offset(north_m, west_m):
    """lat/lon of a point north_m north and west_m west of HOME (to well within 1e-9 deg), by Newton on the second computation."""
    lat, lon = HOME[0], HOME[1]
    for _ in range(5):
        e = enu(lat, lon, HOME[2], HOME)
        lat += (north_m - e[1]) / 111_000.0
        lon += (-west_m - e[0]) / (111_000.0 * math.cos(math.radians(lat)))
    return lat, lon


def qgc_plan(points_nw_h, speed=3.0, extra_items=()):
    """A plan as QGroundControl writes one: take-off, the waypoints, RTL; relative altitudes."""
    items = [_item(22, 0, 0, points_nw_h[0][2], jump=1)]
    for k, (n, w, h) in enumerate(points_nw_h[1:], start=2):
        lat, lon = _offset(n, w)
        items.append(_item(16, lat, lon, h, jump=k))
    items += list(extra_items)
    items.append(
        {
            "type": "SimpleItem",
            "command": 20,
            "frame": 2,
            "autoContinue": True,
            "doJumpId": len(items) + 1,
            "params": [0, 0, 0, 0, 0, 0, 0],
        }
    )
    return {
        "fileType": "Plan",
        "groundStation": "QGroundControl",
        "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": 3,
            "globalPlanAltitudeMode": 1,
            "hoverSpeed": speed,
            "plannedHomePosition": list(HOME),
            "vehicleType": 2,
            "version": 2,
            "items": items,
        },
    }


POINTS = [(0.0, 0.0, 5.0), (20.0, 0.0, 5.0), (20.0, 15.0, 8.0), (0.0, 15.0, 8.0), (-5.0, 5.0, 6.0)]


def _equivalent_toml(points, speed):
    """The same mission in metres from home, timed like the plan (distance / speed, at least 1 s), RTL back above home."""
    pts = [np.array(p) for p in points] + [np.array([0.0, 0.0, points[-1][2]])]
    times = [0.0]
    for a, b in zip(pts, pts[1:]):
        times.append(times[-1] + max(np.linalg.norm(b - a) / speed, 1.0))
    lines = ["[mission]", 'name = "local"', 'continuity = "c2"']
    for p, t in zip(pts, times):
        lines += [
            "[[waypoints]]",
            f"position_m = [{float(p[0])!r}, {float(p[1])!r}, {float(p[2])!r}]",
            f"time_s = {float(t)!r}",
        ]
    return "\n".join(lines) + "\n"


def test_a_plan_checks_like_the_equivalent_local_mission(tmp_path, capsys):
    plan = tmp_path / "field.plan"
    plan.write_text(json.dumps(qgc_plan(POINTS), indent=4))
    local = tmp_path / "local.toml"
    local.write_text(_equivalent_toml(POINTS, 3.0))
    main(["check", str(plan), "--json", "--at-first-waypoint"])
    a = json.loads(capsys.readouterr().out)
    main(["check", str(local), "--json", "--at-first-waypoint"])
    b = json.loads(capsys.readouterr().out)
    assert a["source"] == "qgc-plan" and b["source"] == "toml"
    assert len(a["segments"]) == len(b["segments"]) == 5
    for sa, sb in zip(a["segments"], b["segments"]):
        assert np.abs(np.array(sa["control_points_m"]) - np.array(sb["control_points_m"])).max() < 1e-3
        assert sa["t_end_s"] == pytest.approx(sb["t_end_s"], abs=1e-9)
        assert sa["dwell_time_exact_s"] == pytest.approx(sb["dwell_time_exact_s"], abs=1e-3)
        assert set(sa) - set(sb) == {"lat_lon_alt"}
    # each segment's end waypoint as coordinates: the plan's own (the last is RTL: above home)
    doc = json.loads(plan.read_text())
    for seg, it in zip(a["segments"], doc["mission"]["items"][1:5]):
        assert seg["lat_lon_alt"] == pytest.approx(
            [it["params"][4], it["params"][5], it["params"][6]], abs=1e-9
        )
    assert a["segments"][-1]["lat_lon_alt"] == pytest.approx([HOME[0], HOME[1], POINTS[-1][2]], abs=1e-9)
    assert set(b) <= set(a)


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_plan_output_round_trips_the_items_and_the_new_timing(tmp_path, capsys):
    doc = qgc_plan(POINTS, speed=2.0)
    doc["mission"]["items"][2]["params"][0] = 3.0  # a 3 s hold at the second waypoint
    doc["mission"]["items"][2]["MyToolsField"] = {"kept": True}
    src = tmp_path / "in.plan"
    src.write_text(json.dumps(doc, indent=4))
    m = load_plan(str(src))
    assert m.land_at_end and m.continuity == "c2"
    assert (
        np.count_nonzero(np.diff(m.times_s) == 3.0) == 1 and len(m.waypoints_m) == 7
    )  # the hold: its waypoint twice
    out = tmp_path / "out.plan"
    code = main(["plan", str(src), "-o", str(out), "--json"])
    r = json.loads(capsys.readouterr().out)
    assert code == 0 and r["output"] == str(out)
    new = json.loads(out.read_text())
    items = [it for it in new["mission"]["items"] if it.get("command") != 178]
    assert len(items) == len(doc["mission"]["items"])
    for a, b in zip(
        items, doc["mission"]["items"]
    ):  # every item kept, every field but the hold time untouched
        a2, b2 = dict(a), dict(b)
        a2["params"], b2["params"] = a["params"][1:], b["params"][1:]
        assert a2 == b2
        assert a["params"][4:6] == b["params"][4:6]  # coordinates exactly (well within 1e-7 deg)
    assert {k: v for k, v in new.items() if k != "mission"} == {
        k: v for k, v in doc.items() if k != "mission"
    }
    back = load_plan(str(out))
    retimed = load_plan(str(src))
    np.testing.assert_allclose(back.waypoints_m, retimed.waypoints_m, atol=1e-9)
    assert np.abs(np.diff(back.times_s) - np.array(r["durations_new_s"])).max() < 1e-6
    assert not np.allclose(back.times_s, m.times_s)  # the plan's timing did change


@pytest.mark.parametrize(
    "mutate, needle",
    [
        (lambda d: d.update(fileType="Fence"), "fileType"),
        (
            lambda d: d["mission"]["items"].insert(
                2, {"type": "ComplexItem", "complexItemType": "survey", "version": 5}
            ),
            "survey",
        ),
        (
            lambda d: d["mission"]["items"][2]["params"].__setitem__(
                4, d["mission"]["items"][2]["params"][4] + 0.45
            ),
            "km from home",
        ),
        (lambda d: d["mission"]["items"][3]["params"].__setitem__(5, float("nan")), "finite"),
        (lambda d: d["mission"].update(plannedHomePosition=[91.0, 0.0, 0.0]), "latitude"),
    ],
)
def test_bad_plans_get_one_line_and_exit_2(tmp_path, capsys, mutate, needle):
    doc = qgc_plan(POINTS)
    mutate(doc)
    path = tmp_path / "bad.plan"
    path.write_text(json.dumps(doc))
    assert main(["check", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and needle in err and str(path) in err


def test_unsupported_items_are_skipped_only_when_asked(tmp_path, capsys):
    doc = qgc_plan(POINTS, extra_items=[_item(206, 0, 0, 0, frame=2)])  # DO_SET_CAM_TRIGG_DIST
    path = tmp_path / "cam.plan"
    path.write_text(json.dumps(doc))
    assert main(["check", str(path)]) == 2
    assert "MAV_CMD 206" in capsys.readouterr().err
    assert main(["check", str(path), "--skip-unsupported", "--json"]) in (0, 1)
    io = capsys.readouterr()
    assert "skipping unsupported items" in io.err and json.loads(io.out)["source"] == "qgc-plan"


def test_speed_override_times_the_plan(tmp_path):
    path = tmp_path / "s.plan"
    path.write_text(json.dumps(qgc_plan(POINTS, speed=2.0)))
    slow, fast = load_plan(str(path)), load_plan(str(path), speed_m_s=4.0)
    d = np.linalg.norm(np.diff(slow.waypoints_m, axis=0), axis=1)
    np.testing.assert_allclose(np.diff(slow.times_s), np.maximum(d / 2.0, 1.0))
    np.testing.assert_allclose(np.diff(fast.times_s), np.maximum(d / 4.0, 1.0))


def test_shipped_example_plan_checks(capsys):
    path = os.path.join(os.path.dirname(__file__), "..", "missions", "cmac_box.plan")
    assert main(["check", path, "--json"]) in (0, 1)
    out = json.loads(capsys.readouterr().out)
    assert out["source"] == "qgc-plan" and all("lat_lon_alt" in s for s in out["segments"])


def test_toml_waypoints_as_coordinates_are_the_plans_positions(tmp_path, capsys):
    plan = tmp_path / "p.plan"
    plan.write_text(json.dumps(qgc_plan(POINTS)))
    m = load_plan(str(plan))
    items = json.loads(plan.read_text())["mission"]["items"]
    lines = [
        "[mission]",
        'name = "geo"',
        'continuity = "c2"',
        f"home_lat_lon_alt = [{HOME[0]!r}, {HOME[1]!r}, {HOME[2]!r}]",
        'altitude = "amsl"',
    ]
    lines += ["[[waypoints]]", f"position_m = [0.0, 0.0, {POINTS[0][2]!r}]", "time_s = 0.0"]
    for it, t in zip(items[1:5], m.times_s[1:5]):
        lines += [
            "[[waypoints]]",
            f"lat_lon_alt = [{it['params'][4]!r}, {it['params'][5]!r}, {it['params'][6] + HOME[2]!r}]",
            f"time_s = {float(t)!r}",
        ]
    path = tmp_path / "geo.toml"
    path.write_text("\n".join(lines) + "\n")
    assert main(["check", str(path), "--json", "--at-first-waypoint"]) in (0, 1)
    out = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(
        np.array([s["control_points_m"][-1] for s in out["segments"]]), m.waypoints_m[1:5], atol=1e-9
    )
    assert out["source"] == "toml" and out["segments"][0]["lat_lon_alt"] == pytest.approx(
        items[1]["params"][4:7], abs=1e-9
    )
    path.write_text("\n".join(lines).replace("home_lat_lon_alt", "# no home") + "\n")
    assert main(["check", str(path)]) == 2
    assert "home_lat_lon_alt" in capsys.readouterr().err


def test_waypoint_files_round_trip_with_pymavlink(tmp_path):
    """QGC WPL 110 (.waypoints), the format MAVProxy's `wp save` / `wp load` (pymavlink's
    MAVWPLoader) and Mission Planner use: a plan written as one reads back to the same mission
    (within the format's 1e-8°), pymavlink's loader reads ours item for item, and a file
    pymavlink writes (%f: 1e-6°, comment lines) reads as the same mission within 0.12 m."""
    from pymavlink import mavutil, mavwp

    from gcs_regulator.mission.qgc_plan import load_plan, write_plan

    box = str(ROOT / "missions" / "cmac_box.plan")
    m = load_plan(box)
    ours = tmp_path / "box.waypoints"
    write_plan(m, str(ours))
    back = load_plan(str(ours))
    assert np.allclose(back.waypoints_m, m.waypoints_m, atol=2e-3) and np.allclose(
        back.times_s, m.times_s, atol=1e-3
    )
    loader = mavwp.MAVWPLoader()
    n = loader.load(str(ours))
    assert n == loader.count() == 1 + sum(1 for _ in open(ours)) - 2  # home + the items
    theirs = tmp_path / "mavproxy.txt"
    w = mavwp.MAVWPLoader()
    for k in range(loader.count()):
        p = loader.wp(k)
        w.add(mavutil.mavlink.MAVLink_mission_item_message(
            0, 0, k, p.frame, p.command, 1 if k == 0 else 0, p.autocontinue,
            p.param1, p.param2, p.param3, p.param4, p.x, p.y, p.z))  # fmt: skip
    w.wpoints[1].comment = "written by pymavlink's MAVWPLoader.save, as MAVProxy's wp save"
    w.save(str(theirs))
    assert open(theirs).readline().strip() == "QGC WPL 110"
    again = load_plan(str(theirs))
    assert np.allclose(again.waypoints_m, m.waypoints_m, atol=0.12) and np.allclose(
        again.times_s, m.times_s, atol=0.05
    )


def test_bad_waypoint_files_are_one_line(tmp_path):
    from gcs_regulator.errors import InputError
    from gcs_regulator.mission.qgc_plan import load_plan

    bad = tmp_path / "bad.waypoints"
    bad.write_text(
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.3\t149.1\t584\t1\n1\t0\t3\t16\tx\t0\t0\t0\t-35.3\t149.1\t5\t1\n"
    )
    with pytest.raises(InputError, match="line 3: not numbers"):
        load_plan(str(bad))
    bad.write_text(
        "QGC WPL 110\n0\t1\t0\t16\t0\t0\t0\t0\t-35.3\t149.1\t584\t1\n1\t0\t3\t16\t0\t0\t0\t0\t95.0\t149.1\t5\t1\n"
    )
    with pytest.raises(InputError, match="latitude"):
        load_plan(str(bad))
