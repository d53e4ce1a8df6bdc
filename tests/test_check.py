import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose
from scipy.integrate import solve_ivp
from scipy.interpolate import CubicSpline

from conftest import PAPER_MISSION, ROOT, X01
from gcs_regulator.verdict.check import run_check
from gcs_regulator.cli import main
from gcs_regulator.theory.design import design
from gcs_regulator.theory.dwell import Modes, dwell_times, paper_dwell_time
from gcs_regulator.mission.toml_file import mission_from_dict
from gcs_regulator.theory.bezier import build_segments
from gcs_regulator.theory.plants import attitude_plant

F = lambda a, b: a / b  # noqa: E731

PRINTED_W0 = {
    # docs/theory.md §9: y(0), z(0) start with 3 and 1 (printed 5); z(0)'s last entry is 3/2000.
    1: [5, -3 / 5, 3 / 50, 0, 3, -3 / 20, 3 / 40, -9 / 1000, 1, 3 / 20, 0, 3 / 2000],
    2: [5, 3 / 5, -7 / 150, -1 / 2250, 3, -9 / 20, -2 / 75, 1 / 360, 6, 9 / 20, -1 / 30, -1 / 1000],
    3: [0, -1, 49 / 400, -147 / 32000, -10, 0, 21 / 400, -35 / 12043, 0, -1, 89 / 800, -33 / 8000],
}


def test_paper_w0_equal_printed(paper_mission):
    w0 = paper_mission.exosystem().w0
    for j, printed in PRINTED_W0.items():
        # -35/12043 is the paper's rounding of -93/32000 (equal to 6 significant digits)
        assert_allclose(w0[j - 1][:12], printed, rtol=2e-6, atol=1e-15)
        assert_allclose(w0[j - 1][12:], 0.0)


def test_initial_error_and_table1(paper_mission, paper_design):
    r = run_check(paper_mission, paper_design, X01)
    assert r.segments[0].initial_error_norm == pytest.approx(6.083, abs=5e-4)
    table1 = {6.083: 7.4107, 10.1: 7.92, 17.41: 8.4622, 86.27: 10.0627, 913.5: 12.4225}
    for norm, tau in table1.items():
        assert round(float(paper_dwell_time(norm, 0.01, 1.0)), 4) == pytest.approx(
            tau, abs=1.1e-4 if tau != 7.92 else 3e-3
        )
    assert r.segments[0].dwell_time_exact_s == pytest.approx(8.842, abs=1e-3)
    assert r.segments[0].dwell_time_bound_s == pytest.approx(9.004, abs=1e-3)
    peaks = [s.peak_error_m for s in r.segments[1:]]
    assert_allclose(
        peaks, [0.016, 0.022, 0.019], atol=1e-3
    )  # docs/theory.md §6: C1 joins climb back above eps_s


def test_bound_is_an_upper_bound_and_exact_is_last_crossing(paper_design):
    modes = Modes.of(paper_design.A1, paper_design.plant.C)
    rng = np.random.default_rng(5)
    eps0 = rng.normal(size=(20, 12))
    res = dwell_times(modes, paper_design.plant.C, eps0, 0.01)
    t = np.linspace(0, 15, 3001)
    err = modes.error(t, eps0)
    assert np.all(modes.bound(t, eps0) >= err - 1e-12)
    for i in range(20):
        after = t > res.exact_s[i] + 1e-6
        assert np.all(err[i, after] < 0.01)
        assert res.exact_s[i] <= res.bound_s[i] + 1e-9


def _brute_force_exact(d, eps0, eps_s):
    A1, C = d.A1, d.plant.C
    sol = solve_ivp(
        lambda t, x: A1 @ x, (0, 30), eps0, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True
    )
    t = np.arange(0, 30, 1e-4)
    e = np.linalg.norm(C @ sol.sol(t), axis=0)
    idx = np.nonzero(e >= eps_s)[0]
    return 0.0 if idx.size == 0 else t[idx[-1]]


def test_exact_dwell_matches_brute_force_paper_mission(paper_mission, paper_design):
    r = run_check(paper_mission, paper_design, X01)
    eps0 = X01 - paper_design.Pi @ paper_mission.exosystem().w0[0]
    assert abs(_brute_force_exact(paper_design, eps0, 0.01) - r.segments[0].dwell_time_exact_s) < 1e-3


@settings(max_examples=12, deadline=None)
@given(st.integers(0, 10_000))
def test_exact_dwell_matches_brute_force_random_missions(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 4))
    wp = rng.uniform(-10, 10, size=(n + 1, 3))
    times = np.cumsum(np.r_[0, rng.uniform(8, 25, size=n)])
    doc = {
        "mission": {
            "continuity": "c2",
            "permissible_error_m": 0.01,
            "start_state": list(np.r_[wp[0] + rng.normal(scale=3, size=3), 0, 0, 0][[0, 3, 1, 4, 2, 5]])
            + [0] * 6,
        },
        "waypoints": [{"position_m": list(p), "time_s": float(t)} for p, t in zip(wp, times)],
    }
    doc["mission"]["start_state"] = [float(v) for v in doc["mission"]["start_state"]]
    m = mission_from_dict(doc)
    d = design(attitude_plant())
    r = run_check(m, d)
    eps0 = m.start_state - d.Pi @ m.exosystem().w0[0]
    assert abs(_brute_force_exact(d, eps0, 0.01) - r.segments[0].dwell_time_exact_s) < 1e-3


@pytest.mark.parametrize("closed", [True, False])
def test_c2_agrees_with_cubic_spline(closed):
    rng = np.random.default_rng(3)
    wp = rng.uniform(-5, 5, size=(5, 3))
    if closed:
        wp[-1] = wp[0]
    t = np.array([0.0, 7.0, 15.0, 26.0, 33.0])
    segs = build_segments(wp, t, closed=closed, continuity="c2")
    cs = CubicSpline(t, wp, bc_type="periodic" if closed else "clamped", axis=0)
    for s in segs:
        d = s.derivatives_at_start()  # value and three derivatives at the join
        for k in range(4):
            assert_allclose(d[k], cs(s.t_start_s + 1e-300 * 0, k) if k < 3 else cs(s.t_start_s, 3), atol=1e-9)
        mid = 0.5 * (s.t_start_s + s.t_end_s)
        assert_allclose(s.position(np.array([mid]))[0], cs(mid), atol=1e-9)


def test_exosystem_reproduces_bezier(paper_mission):
    exo = paper_mission.exosystem()
    for s in paper_mission.segments():
        t = np.linspace(s.t_start_s, s.t_end_s - 1e-9, 50)
        w = exo(t)
        assert_allclose(w[:, [0, 4, 8]], s.position(t), atol=1e-9)
    assert_allclose(exo(np.array([500.0]))[0][[0, 4, 8]], [5, 3, 1])
    assert exo.timer(np.array([10.0]))[0] == pytest.approx(0.5)


def test_check_cli_json(capsys):
    rc = main(["check", PAPER_MISSION, "--json", "--plant", "rotor", "--gain", "paper"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0 and out["feasible"] is True
    seg = out["segments"][0]
    for key in (
        "index",
        "t_start_s",
        "t_end_s",
        "control_points_m",
        "w0",
        "initial_error_norm",
        "initial_state_error_norm",
        "dwell_time_paper_s",
        "dwell_time_bound_s",
        "dwell_time_exact_s",
        "available_s",
        "feasible",
        "peak_tilt_rad",
    ):
        assert key in seg
    assert seg["index"] == 1 and len(seg["w0"]) == 16 and np.array(seg["control_points_m"]).shape == (4, 3)
    assert set(out["max_initial_error_m"]) == {"paper", "exact"}
    assert out["design"] == {"plant": "rotor", "gain": "paper"}


def test_check_infeasible_mission_exit_1(capsys):
    from conftest import ROOT

    rc = main(["check", str(ROOT / "missions" / "tight_sprint.toml")])
    assert rc == 1
    assert "INFEASIBLE" in capsys.readouterr().out


def test_check_start_override_and_plot(tmp_path, capsys):
    png = tmp_path / "c.png"
    rc = main(["check", PAPER_MISSION, "--start", "5,3,1", "--plot", str(png)])
    assert rc == 0 and png.stat().st_size > 10_000
    assert "FEASIBLE" in capsys.readouterr().out


GOOD = """
[mission]
name = "t"
continuity = "c1"
min_clearance_m = 0.5
[[waypoints]]
position_m = [0, 0, 1]
time_s = 0
[[waypoints]]
position_m = [5, 0, 1]
time_s = 10
[[segments]]
p1_m = [1, 0, 1]
p2_m = [4, 0, 1]
"""

BAD = [
    (GOOD.replace("time_s = 10", "time_s = 0"), "strictly increasing"),
    (GOOD.split("[[waypoints]]\nposition_m = [5")[0], "at least 2 waypoints"),
    (GOOD.replace("[0, 0, 1]", "[0, 0]"), "waypoints[1].position_m: expected 3 numbers"),
    (GOOD.replace("[0, 0, 1]", "[0, nan, 1]"), "finite"),
    (GOOD.replace('name = "t"', 'name = "t"\ncolour = 1'), "unknown key 'colour'"),
    (GOOD.replace('continuity = "c1"', 'continuity = "c2"'), "not allowed"),
    (GOOD.replace('continuity = "c1"', 'continuity = "c3"'), "continuity"),
    (GOOD.replace("p1_m = [1, 0, 1]\n", ""), "needs p1_m and p2_m"),
    (GOOD.replace('name = "t"', 'name = "t"\nclosed = true'), "closed mission must end"),
    (GOOD.replace('name = "t"', 'name = "t"\npermissible_error_m = -1'), "permissible_error_m"),
    (GOOD.replace('name = "t"', 'name = "t"\nstart_state = [1, 2]'), "start_state"),
    (GOOD + "[[segments]]\np2_m = [1, 1, 1]\n", "only 1 segments"),
    (GOOD + "[design]\nplant = 'wing'\n", "plant"),
    (GOOD.replace("time_s = 10", 'time_s = "ten"'), "time_s"),
    ("[mission\n", "not valid TOML"),
]


@pytest.mark.parametrize("content,msg", BAD)
def test_bad_mission_one_line_exit_2(tmp_path, capsys, content, msg):
    f = tmp_path / "m.toml"
    f.write_text(content)
    assert main(["check", str(f)]) == 2
    err = capsys.readouterr().err
    assert msg in err, err
    assert str(f) in err and err.count("\n") == 1


def test_missing_file_and_bad_start(tmp_path, capsys):
    assert main(["check", str(tmp_path / "none.toml")]) == 2
    assert "no such file" in capsys.readouterr().err
    assert main(["check", PAPER_MISSION, "--start", "1,2"]) == 2
    assert "--start" in capsys.readouterr().err


def test_good_mission_passes(tmp_path, capsys):
    f = tmp_path / "m.toml"
    f.write_text(GOOD)
    assert main(["check", str(f)]) == 0


def test_ned_frame_converts(tmp_path):
    f = tmp_path / "m.toml"
    f.write_text(GOOD.replace('name = "t"', 'name = "t"\nframe = "ned"'))
    from gcs_regulator.mission.toml_file import load_mission

    m = load_mission(str(f))
    assert_allclose(m.waypoints_m[0], [0, 0, -1])


def test_other_missions_load():
    from conftest import ROOT
    from gcs_regulator.mission.toml_file import load_mission

    for p in (ROOT / "missions").glob("*.toml"):
        load_mission(str(p))


def test_lowest_point_is_the_exact_minimum_of_each_segment(paper_mission):
    """The Bézier minimum (ends and roots of z′) against a dense sampling of the Bernstein form."""
    for seg in paper_mission.segments():
        t, z = seg.lowest_point()
        tt = np.linspace(seg.t_start_s, seg.t_end_s, 200_001)
        zz = seg.position(tt)[:, 2]
        assert z <= zz.min() + 1e-12 and z == pytest.approx(zz.min(), abs=1e-9)
        assert seg.position(np.array([t]))[0, 2] == pytest.approx(z, abs=1e-12)


def test_paper_mission_flies_into_the_ground_without_its_origin(tmp_path, capsys):
    """Home is z = 0: in the paper's own coordinates segment 3 dips 5.19 m below it at t = 61.4 s
    (and the start x01 is 1 m below it) — INFEASIBLE, naming where; the shipped origin_m
    (7 m up) makes it FEASIBLE with every segment at least min_clearance_m above the ground."""
    text = open(PAPER_MISSION).read()
    assert "origin_m = [0, 0, 7]" in text
    bare = tmp_path / "paper_bare.toml"
    bare.write_text(text.replace("origin_m = [0, 0, 7]\n", ""))
    assert main(["check", str(bare), "--at-first-waypoint", "--json"]) == 1
    r = json.loads(capsys.readouterr().out)
    s3 = r["segments"][2]
    assert s3["min_height_m"] == pytest.approx(-5.19, abs=0.01) and not s3["feasible"]
    assert main(["check", str(bare), "--at-first-waypoint"]) == 1
    out = capsys.readouterr().out
    assert "segment 3 comes to -5.19 m above the ground at t = 61.4 s (5.19 m below it)" in out
    # from its in-air start 5.8 m off the path the first segment commands 66° (beyond the tilt
    # limit): FEASIBLE only by the nonlinear simulation with the limits, which the check runs
    # itself where the linear prediction leaves them (--linear-only: INFEASIBLE)
    assert main(["check", PAPER_MISSION, "--at-first-waypoint", "--json", "--linear-only"]) == 1
    r = json.loads(capsys.readouterr().out)
    assert not r["within_limits"] and all(s["min_height_m"] >= 1.0 for s in r["segments"])
    assert r["nonlinear"] is None
    assert main(["check", PAPER_MISSION, "--at-first-waypoint", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert not r["within_limits"] and r["nonlinear"]["tracked"] and r["feasible"]
    assert r["min_clearance_m"] == 1.0
    assert min(min(s["min_height_m"], s["min_height_flown_m"]) for s in r["segments"]) >= 1.0
    assert r["segments"][2]["min_height_m"] == pytest.approx(7 - 5.19, abs=0.01)


DASH = """
[mission]
name = "dash"
frame = "nwu"
closed = false
continuity = "c2"
permissible_error_m = 0.02
[vehicle]
tilt_limit_rad = 0.35
[[waypoints]]
position_m = [0, 0, 3]
time_s = 0
[[waypoints]]
position_m = [2, 0, 3]
time_s = 8
"""


@pytest.mark.parametrize("start, tracks", [("8,0,3", True), ("30,0,3", False)])
def test_limits_are_verdicts_unless_the_nonlinear_simulation_tracks(tmp_path, capsys, start, tracks):
    """Timing and clearance hold (the exact dwell time fits), but the predicted tilt leaves the
    20° limit: INFEASIBLE by the linear check (--linear-only); by default the check then
    simulates with the limits and is FEASIBLE exactly when that simulation meets eps_s at the
    waypoint (8 m off: it does; 30 m: the 20° tilt cannot cover it in 8 s)."""
    f = tmp_path / "dash.toml"
    f.write_text(DASH)
    assert main(["check", str(f), "--start", start, "--json", "--linear-only"]) == 1
    r = json.loads(capsys.readouterr().out)
    seg = r["segments"][0]
    assert (
        seg["dwell_time_robust_s"] < seg["available_s"] and seg["min_height_flown_m"] >= 1.0
    )  # only the limits fail
    assert not seg["within_limits"] and any("tilt limit 20 deg" in v for v in seg["limit_violations"])
    assert r["nonlinear"] is None
    assert main(["check", str(f), "--start", start, "--json"]) == (0 if tracks else 1)
    r = json.loads(capsys.readouterr().out)
    nl = r["nonlinear"]
    assert nl["tracked"] is tracks and (nl["waypoint_errors_m"][0] < 0.02) is tracks
    assert nl["peak_tilt_rad"] <= 0.35 + 0.01  # the simulation applies the limit
    assert main(["check", str(f), "--start", start, "--nonlinear"]) == (0 if tracks else 1)
    out = capsys.readouterr().out
    assert (
        ("verdict: FEASIBLE" in out and "confirmed by the nonlinear simulation" in out)
        if tracks
        else "leave the vehicle's limits and the nonlinear simulation does not track" in out
    )


@pytest.mark.parametrize("closed", [False, True])
def test_the_c2_spline_velocities_are_scipys_cubic_spline(closed):
    """bezier.spline_velocities solves the spline's own linear system; scipy's CubicSpline
    (clamped / periodic) is the independent computation."""
    from scipy.interpolate import CubicSpline

    from gcs_regulator.theory.bezier import spline_velocities

    rng = np.random.default_rng(7)
    for n in (2, 3, 6, 11):
        t = np.concatenate([[0.0], np.cumsum(rng.uniform(0.4, 4.0, n))])
        P = rng.normal(size=(n + 1, 3)) * 5.0
        if closed:
            P[-1] = P[0]
        ref = CubicSpline(t, P, bc_type="periodic" if closed else "clamped", axis=0)(t, 1)
        np.testing.assert_allclose(
            spline_velocities(P, t, closed), ref, atol=1e-12 * max(1.0, abs(ref).max())
        )


def test_the_stated_minimum_does_not_depend_on_the_eps_s_asked():
    """The minimum ε_s and the settle test come from the segment's own samples (its cubic's
    continuation past the waypoint is never flown): over a scan of the ε_s asked the stated
    minimum is one number, and the check certifies exactly the ε_s above it."""
    import dataclasses

    import gcs_regulator as gr

    v = gr.load_vehicle(str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml"))
    m = gr.load_mission(str(ROOT / "missions" / "short_hop.toml"), vehicle=v)
    asked = np.linspace(0.008, 0.05, 15)
    reports = [gr.check_mission(dataclasses.replace(m, permissible_error_m=float(e))) for e in asked]
    minima = {round(r.min_permissible_error_m, 12) for r in reports}
    assert len(minima) == 1
    (minimum,) = minima
    assert [r.feasible for r in reports] == [bool(e > minimum) for e in asked]


def test_the_verdict_names_the_vehicle_it_is_for():
    def last_line(*extra):
        p = subprocess.run(
            [sys.executable, "-m", "gcs_regulator.cli", "check", str(ROOT / "missions" / "short_hop.toml"), *extra],
            capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        return p.stdout.strip().splitlines()[-1]

    assert "for the noise-free built-in vehicle" in last_line() and "--vehicle FILE" in last_line()
    vf = str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml")
    assert f"for the vehicle of {vf}" in last_line("--vehicle", vf)
    assert "for an unidentified px4 vehicle" in last_line("--autopilot", "px4")


@pytest.mark.slow
@pytest.mark.network
@pytest.mark.parametrize("name", ["short_hop", "square", "paper_example"])
@pytest.mark.parametrize("vehicle", [None, "missions/vehicles/arducopter_sitl.toml"])
def test_check_asks_what_flys_gate_asks(tmp_path, name, vehicle):
    """From the ground at home (where fly --sim's vehicle stands), stand-alone ``check`` and
    fly's gate (its check_preflight.json, from the predicted hover) give the same verdict, the
    same lead-in and the same dwell times and minima, built-in vehicle with and without a file."""
    from gcs_regulator import replay

    mission = str(ROOT / "missions" / f"{name}.toml")
    extra = ["--vehicle", str(ROOT / vehicle)] if vehicle else []
    p = subprocess.run([sys.executable, "-m", "gcs_regulator.cli", "check", mission, "--start", "0,0,0", "--json",
                        *extra], capture_output=True, text=True, timeout=300)  # fmt: skip
    mine = json.loads(p.stdout)
    log = tmp_path / "f.mcap"
    subprocess.run([sys.executable, "-m", "gcs_regulator.cli", "fly", mission, "--sim", "--sim-speed", "4", "--quiet",
                    "--log", str(log), *extra], capture_output=True, text=True, timeout=600)  # fmt: skip
    gate = json.loads(replay.load(str(log)).status.attachments["check_preflight.json"])
    assert mine["feasible"] == gate["feasible"] and mine["question"] == "from the ground"
    assert len(mine["segments"]) == len(gate["segments"])
    for a, b in zip(mine["segments"], gate["segments"]):
        assert a["available_s"] == pytest.approx(b["available_s"], abs=1e-6)  # the same lead-in
        for key in ("dwell_time_robust_sampled_s", "min_permissible_error_m"):
            if a[key] is None or b[key] is None:
                assert a[key] == b[key], key
            else:
                assert a[key] == pytest.approx(b[key], rel=1e-3, abs=1e-4), key
    assert mine["min_permissible_error_m"] == pytest.approx(
        gate["min_permissible_error_m"], rel=1e-3, abs=1e-4
    )


def test_the_largest_admissible_initial_error_is_a_true_maximum():
    """At the stated largest initial error along the start's direction, the exact error from
    the segment's end on peaks at ε_s — on a grid 50 times finer than the check's — and a hair
    more initial error exceeds it: the maximum is refined, not the best of a coarse grid."""
    from gcs_regulator.theory.dwell import max_initial_error

    d = design(attitude_plant())
    modes = Modes.of(d.A1, d.plant.C)
    direction = np.array(X01, float)
    eps, T = 0.01, 0.05  # its peak after T is inside the check's grid, not at T
    _, s = max_initial_error(modes, d.plant.C, direction, eps, T, d.alpha)
    u = direction / np.linalg.norm(d.plant.C @ direction)
    t = np.linspace(T, T + 4.0, 400_001)
    peak = float(np.max(modes.error(t, u))) * s
    assert peak <= eps * (1 + 1e-9)
    assert peak == pytest.approx(eps, rel=1e-6)


@pytest.mark.network
def test_check_connect_starts_from_the_vehicles_own_state():
    """``check --connect URL`` reads the vehicle's own state (the built-in vehicle standing at
    (1, 2) on the ground) and asks from there what ``--start`` asks of the same state."""
    import socket

    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    sim = subprocess.Popen(
        [sys.executable, "-m", "sim", "--connect", f"udpout:127.0.0.1:{port}", "--quiet", "--start", "1,2,0"],
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        mission = str(ROOT / "missions" / "short_hop.toml")
        run = [sys.executable, "-m", "gcs_regulator.cli", "check", mission, "--json"]
        p = subprocess.run(
            [*run, "--connect", f"udpin:127.0.0.1:{port}"], capture_output=True, text=True, timeout=120
        )
    finally:
        sim.terminate()
        sim.wait(10)
    assert p.returncode == 0, p.stderr[-2000:]
    measured = json.loads(p.stdout)
    q = subprocess.run([*run, "--start", "1,2,0"], capture_output=True, text=True, timeout=120)
    given = json.loads(q.stdout)
    assert measured["question"] == given["question"] == "from the ground"
    assert_allclose(measured["start_state"], given["start_state"], atol=2e-3)
    assert measured["min_permissible_error_m"] == pytest.approx(given["min_permissible_error_m"], rel=1e-3)
    assert [s["available_s"] for s in measured["segments"]] == pytest.approx(
        [s["available_s"] for s in given["segments"]], abs=1e-3
    )
