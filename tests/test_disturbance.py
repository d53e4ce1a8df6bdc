"""The internal model of constant disturbances (docs/theory.md §7): Francis, rejection,
the observer, and the robust dwell time over a box."""

from __future__ import annotations

import itertools
import tomllib

import numpy as np
import pytest
import scipy.linalg as sla
from numpy.testing import assert_allclose

from conftest import X01
from gcs_regulator.verdict.check import run_check
from gcs_regulator.theory.design import design
from gcs_regulator.theory.disturbance import (
    DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S,
    DisturbanceObserver,
    VelocityBiasEstimator,
    box_vertices,
    control,
    disturbance_input,
    disturbance_model,
    error_system,
    model_acceleration,
)
from gcs_regulator.theory.dwell import Modes, dwell_times
from gcs_regulator.errors import InputError
from gcs_regulator.mission.toml_file import mission_from_dict, mission_to_toml
from gcs_regulator.theory.plants import make_plant
from gcs_regulator.theory.vehicle import Vehicle

OTHER = Vehicle(mass_kg=1.7, inertia_xx_kg_m2=0.02, inertia_zz_kg_m2=0.03, arm_length_m=0.3)


@pytest.mark.parametrize("plant", ["rotor", "attitude"])
@pytest.mark.parametrize("vehicle", [Vehicle(), OTHER])
def test_augmented_francis_residuals(plant, vehicle):
    d = design(make_plant(plant, vehicle))
    dm = disturbance_model(d)
    A, B, C = d.plant.A, d.plant.B, d.plant.C
    assert np.linalg.norm(A @ dm.Pi_d + B @ dm.Gamma_d + dm.E) < 1e-9
    assert np.linalg.norm(C @ dm.Pi_d) < 1e-9
    assert_allclose(dm.L_d, dm.Gamma_d + d.K @ dm.Pi_d, atol=0)


@pytest.mark.parametrize("plant,gain", [("rotor", "lqr"), ("attitude", "lqr"), ("rotor", "paper")])
def test_exact_estimate_rejects_any_constant_disturbance(plant, gain):
    """With d̂ = d the linear closed loop (hover target, w = 0) settles with zero output error:
    simulated by the matrix exponential over 60 s, from rest at the origin."""
    d = design(make_plant(plant), gain)
    dm = disturbance_model(d)
    A1, B, C, E = d.A1, d.plant.B, d.plant.C, dm.E
    rng = np.random.default_rng(7)
    for dist in rng.uniform(-1, 1, size=(5, 3)):
        forcing = E @ dist + B @ dm.L_d @ dist  # u − u0 = −K x + L_d d
        Z = sla.expm(np.block([[A1, forcing[:, None]], [np.zeros((1, 13))]]) * 60.0)
        x = Z[:12, 12]  # x(60) from x(0) = 0
        assert np.linalg.norm(C @ x) < 1e-9
        # without the internal model it settles off the path: −C A1⁻¹ E d
        assert np.linalg.norm(C @ np.linalg.solve(A1, E @ dist)) > 1e-3


def test_observer_converges_on_the_linear_plant():
    """50 Hz samples of the linear plant under a constant d, the regulator holding hover:
    the sampled observer's estimate reaches d within 1e-6 m/s² once the loop has settled (10 s)."""
    d = design(make_plant("attitude"))
    dm = disturbance_model(d, (2.0, 3.0, 4.0))
    obs = DisturbanceObserver(dm, model_acceleration(d))
    dist = np.array([0.3, -0.2, 0.5])
    A, B, E, u0 = d.plant.A, d.plant.B, dm.E, d.plant.u_trim
    h = 0.02
    x = np.zeros(12)
    w = np.zeros(16)
    Ad = sla.expm(np.block([[A, B, E], [np.zeros((7, 19))]]) * h)
    for k in range(int(10.0 / h)):
        dh = obs.update(k * h, x)
        u = control(d, dm, x, w, dh)
        obs.applied(k * h, x, u)
        z = Ad @ np.concatenate([x, u - u0, dist])  # exact zero-order hold over h
        x = z[:12]
    assert_allclose(obs.update(10.0, x), dist, atol=1e-6)
    assert np.linalg.norm(d.plant.C @ x) < 1e-4  # and the error goes with it


def test_observer_frozen_holds_the_estimate():
    d = design(make_plant("attitude"))
    dm = disturbance_model(d)
    obs = DisturbanceObserver(dm, model_acceleration(d))
    x = np.zeros(12)
    obs.update(0.0, x)
    obs.applied(
        0.0, x, d.plant.u_trim + np.array([1.0, 0, 0, 0])
    )  # 1 N more thrust, but on the ground: no climb
    assert_allclose(obs.update(0.02, x, frozen=True), 0.0)
    assert obs.update(0.04, x)[2] != 0.0  # not frozen: the missing climb reads as a disturbance


@pytest.fixture(scope="module")
def attitude_design():
    return design(make_plant("attitude"))


def test_robust_dwell_is_the_max_over_vertices_and_no_interior_d_exceeds_it(paper_mission, attitude_design):
    d = attitude_design
    box = (0.5, 0.5, 0.6)
    r = run_check(paper_mission, d, X01, disturbance_m_s2=box)
    dm = disturbance_model(d, paper_mission.design.estimator_bandwidth_rad_s)
    Aa, Ca, M = error_system(d, dm)
    modes = Modes.of(Aa, Ca)
    eps_s = paper_mission.permissible_error_m
    eps0 = X01 - d.Pi @ paper_mission.exosystem().w0[0]
    xi = np.concatenate([eps0, np.zeros(3)])
    vertex = dwell_times(modes, Ca, xi + box_vertices(box) @ M.T, eps_s).exact_s
    assert r.segments[0].dwell_time_robust_s == pytest.approx(float(np.max(vertex)), abs=1e-12)
    grid = np.array(list(itertools.product(*(np.linspace(-a, a, 7) for a in box))))
    inner = dwell_times(modes, Ca, xi + grid @ M.T, eps_s).exact_s
    assert np.max(inner) <= r.segments[0].dwell_time_robust_s + 1e-9
    assert r.segments[0].dwell_time_robust_s > r.segments[0].dwell_time_exact_s


def test_robust_at_least_exact_and_equal_for_a_zero_box(paper_mission, attitude_design):
    r = run_check(paper_mission, attitude_design, X01)
    z = run_check(paper_mission, attitude_design, X01, disturbance_m_s2=(0, 0, 0))
    for s, s0 in zip(r.segments, z.segments):
        assert s.dwell_time_robust_s >= s.dwell_time_exact_s - 1e-12
        assert s0.dwell_time_robust_s == s0.dwell_time_exact_s
        assert s0.dwell_time_exact_s == s.dwell_time_exact_s


def test_plain_regulator_robust_dwell_is_infinite_when_its_steady_error_reaches_eps(
    paper_mission, attitude_design
):
    """Without the internal model a 0.6 m/s² box holds the error off the path for ever (the
    verdict says so); a box small enough to stay under eps_s gets a finite, exact answer."""
    d = attitude_design
    r = run_check(paper_mission, d, X01, disturbance_model=False)
    assert not r.feasible and all(np.isinf(s.dwell_time_robust_s) for s in r.segments)
    tiny = (1e-4, 1e-4, 1e-4)
    r2 = run_check(paper_mission, d, X01, disturbance_m_s2=tiny, disturbance_model=False)
    s = r2.segments[0]
    assert np.isfinite(s.dwell_time_robust_s) and s.dwell_time_robust_s >= s.dwell_time_exact_s
    # independent: dense time grid of the exact affine response at the vertices, last crossing
    E = disturbance_input(12)
    A1, C = d.A1, d.plant.C
    eps0 = X01 - d.Pi @ paper_mission.exosystem().w0[0]
    t = np.arange(0.0, 20.0, 1e-3)
    worst = 0.0
    for v in box_vertices(tiny):
        f = np.linalg.solve(A1, E @ v)
        y = np.array([C @ (sla.expm(A1 * tk) @ (eps0 + f) - f) for tk in t[::20]])
        above = np.nonzero(np.linalg.norm(y, axis=1) >= paper_mission.permissible_error_m)[0]
        worst = max(worst, t[::20][above[-1]] if len(above) else 0.0)
    assert abs(s.dwell_time_robust_s - worst) < 0.02 + 1e-9  # the 20 ms grid of the reference


def _fly_mismatched(mission_path: str, path: str, hover_error: float):
    from gcs_regulator.fly import FlyOptions, fly
    from gcs_regulator.mission.toml_file import load_mission

    m = load_mission(mission_path)
    s = fly(
        m,
        FlyOptions(
            sim=True,
            sim_speed=4.0,
            log_path=path,
            quiet=True,
            hover_s=2.0,
            sim_extra=("--hover-param-error", repr(hover_error), "--wind-force", "0.3,-0.2,0"),
        ),
    )
    return m, s


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
@pytest.mark.network
def test_mismatched_vehicle_tracks_with_the_internal_model(tmp_path):
    """The built-in vehicle with its hover-thrust parameter 6 % off and a steady wind: every
    waypoint within eps_s, the estimate equals the wind (1 kg: N = m/s²), replay agrees."""
    from gcs_regulator import replay

    from conftest import ROOT

    path = str(tmp_path / "mismatch.mcap")
    m, s = _fly_mismatched(str(ROOT / "missions" / "short_hop.toml"), path, 0.06)
    assert s.completed and s.disturbance_model
    assert max(s.waypoint_errors_m) < m.permissible_error_m, s.waypoint_errors_m
    assert_allclose(s.d_hat_final_m_s2[:2], [0.3, -0.2], atol=0.01)
    # thrust sent is 6 % high: an upward acceleration of 0.06 × the commanded thrust per kg
    assert 0.5 < s.d_hat_final_m_s2[2] < 0.6
    r = replay.analyse(replay.load(path))
    assert r["flags"] == [], r["flags"]


@pytest.mark.slow
@pytest.mark.network
def test_a_wandering_velocity_bias_is_removed_at_the_default_bandwidth(tmp_path):
    """The built-in ArduPilot face with the velocity bias a real ArduCopter SITL's estimate has
    (−15 / −12 mm/s against its position's rate, wandering ±3 mm/s over 2 s: sim/estimate.py):
    the square flown with the velocity-bias estimate at its default 5 rad/s misses its waypoints
    by well under half what the former 0.5 rad/s left, on average over the five (measured 0.9
    mm against 3.3–3.4 mm; the worst one, a single draw of the wander, 1.0–1.6 mm against
    3.0–6.4 mm over eight pairs of flights), and agrees with the check."""
    import dataclasses

    from gcs_regulator import replay
    from gcs_regulator.fly import FlyOptions, fly
    from gcs_regulator.mission.toml_file import load_mission

    from conftest import ROOT

    m = load_mission(str(ROOT / "missions" / "square.toml"))
    assert m.design.velocity_bias_bandwidth_rad_s == 5.0
    worst, mean = {}, {}
    for bandwidth in (0.5, 5.0):
        flown = dataclasses.replace(
            m, design=dataclasses.replace(m.design, velocity_bias_bandwidth_rad_s=bandwidth)
        )
        path = str(tmp_path / f"wander_{bandwidth}.mcap")
        s = fly(
            flown,
            FlyOptions(
                sim=True,
                sim_speed=2.0,  # at 4 a loaded machine's stalls, not the bias, set the error
                autopilot="ardupilot",
                set_params=True,
                log_path=path,
                quiet=True,
                hover_s=2.0,
                sim_extra=("--velocity-bias", "-0.015,-0.012,0", "--velocity-wander", "0.003", "--seed", "3"),
            ),
        )
        assert s.completed
        # the square's own waypoints: the first is the lead-in's end, whose error the lead-in the
        # gate chose for eps_s sets (from the survey's settled hover it is short), not the bias
        own = s.waypoint_errors_m[1:]
        worst[bandwidth], mean[bandwidth] = max(own), float(np.mean(own))
        r = replay.analyse(replay.load(path))
        # at the default the flight agrees with the check; at 0.5 rad/s the bias it leaves can
        # make a waypoint's arrival later than the verdict's (1.88 s against 1.72 s, once)
        assert r["flags"] == [] if bandwidth == 5.0 else all("arrival" in f for f in r["flags"]), r["flags"]
        # replay tells what the estimate removed: the bias the vehicle was given, and its wander
        vb = r["velocity_bias"]
        assert vb["bandwidth_rad_s"] == bandwidth
        assert_allclose(vb["mean_m_s"], [-0.015, -0.012, 0.0], atol=0.004)
        if bandwidth == 5.0:  # (at 0.5 rad/s the estimate follows only the slowest part of the wander)
            assert all(0.001 < v < 0.005 for v in vb["std_m_s"]), vb
    assert mean[5.0] < 0.5 * mean[0.5], (mean, worst)
    assert worst[5.0] < 0.3 * m.permissible_error_m, worst


@pytest.mark.slow
@pytest.mark.network
def test_plain_regulator_misses_on_the_same_vehicle(tmp_path):
    """The paper's regulator (--no-disturbance-model) on the same mismatched vehicle is refused
    by the robust check, and flown with --force it settles off the path by far more than eps_s."""
    from gcs_regulator.fly import FlyOptions, fly
    from gcs_regulator.mission.toml_file import load_mission

    from conftest import ROOT

    m = load_mission(str(ROOT / "missions" / "short_hop.toml"))
    opts = dict(
        sim=True,
        sim_speed=4.0,
        quiet=True,
        hover_s=2.0,
        disturbance_model=False,
        sim_extra=("--hover-param-error", "0.06", "--wind-force", "0.3,-0.2,0"),
    )
    refused = fly(m, FlyOptions(log_path=str(tmp_path / "r.mcap"), **opts))
    assert refused.refused and not refused.completed
    forced = fly(m, FlyOptions(log_path=str(tmp_path / "f.mcap"), force=True, **opts))
    assert forced.completed and max(forced.waypoint_errors_m) > 5 * m.permissible_error_m


@pytest.mark.slow
@pytest.mark.network
@pytest.mark.parametrize("hover_error", [0.06, -0.06])
def test_paper_mission_on_a_mismatched_vehicle(tmp_path, hover_error):
    from gcs_regulator import replay

    from conftest import PAPER_MISSION

    path = str(tmp_path / "paper.mcap")
    m, s = _fly_mismatched(PAPER_MISSION, path, hover_error)
    assert s.completed
    assert max(s.waypoint_errors_m) < m.permissible_error_m, s.waypoint_errors_m
    # a 6 % hover-thrust error sits at the edge of the box (0.59 of 0.6 m/s²): the estimate may
    # leave it in transients and the segments arrive a little after the verdict's times — never
    # by more than 0.5 s — while no waypoint misses eps_s
    r = replay.analyse(replay.load(path))
    allowed = ("later than the verdict", "outside the certified box")
    assert not [f for f in r["flags"] if not any(a in f for a in allowed)], r["flags"]
    assert all(sg["prediction_error_s"] is None or sg["prediction_error_s"] < 0.5 for sg in r["segments"])


@pytest.mark.parametrize("bandwidth", [0.5, 3.0])
def test_velocity_bias_estimate_converges_as_its_first_order_law(bandwidth):
    """A position quadratic in time (the trapezoid is then exact) measured with its true
    velocity plus a constant bias b: the estimate is b (1 − e^{−λ t}) at every sample, and
    the corrected velocity is the true one less b e^{−λ t}."""
    b = np.array([0.02, -0.015, 0.004])
    a, v0, p0 = np.array([0.3, -0.2, 0.1]), np.array([0.5, 0.0, -0.4]), np.array([1.0, 2.0, 3.0])
    est = VelocityBiasEstimator(bandwidth)
    t = np.arange(0.0, 4.0, 0.02) + 0.37
    for k, tk in enumerate(t):
        s = tk - t[0]
        x = np.zeros(12)
        x[[0, 2, 4]] = p0 + v0 * s + 0.5 * a * s**2
        x[[1, 3, 5]] = v0 + a * s + b
        corrected = est.correct(tk, x)
        assert_allclose(est.bias, b * (1.0 - np.exp(-bandwidth * s)), atol=1e-12)
        assert_allclose(corrected[[1, 3, 5]], v0 + a * s + b * np.exp(-bandwidth * s), atol=1e-12)


def test_the_velocity_bias_bandwidth_is_a_design_key(tmp_path):
    doc = {
        "mission": {"continuity": "c2"},
        "design": {"velocity_bias_bandwidth_rad_s": 4},
        "waypoints": [{"position_m": [0, 0, 2], "time_s": 0}, {"position_m": [1, 0, 2], "time_s": 5}],
    }
    m = mission_from_dict(doc)
    assert m.design.velocity_bias_bandwidth_rad_s == 4.0
    assert mission_from_dict(tomllib.loads(mission_to_toml(m))).design.velocity_bias_bandwidth_rad_s == 4.0
    del doc["design"]
    assert (
        mission_from_dict(doc).design.velocity_bias_bandwidth_rad_s == DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S
    )
    for bad in (0, -1, "fast", float("nan")):
        doc["design"] = {"velocity_bias_bandwidth_rad_s": bad}
        with pytest.raises(InputError, match=r"\[design\] velocity_bias_bandwidth_rad_s"):
            mission_from_dict(doc, source="m.toml")
