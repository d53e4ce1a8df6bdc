"""The probable answer (gcs_regulator.verdict.probable) against Monte Carlos of the loop as flown.

Two independent steps:

* one random gust (Gauss–Markov per substep) and estimate-noise realisation flown through
  fly's own estimators and predictor on the linear plant (tests/test_flown.py's ``fly_linear``)
  and through the period map stepped sample by sample here — with the reference looked ahead
  from the exosystem itself, over every segment and jump — gives the same errors: the period
  map *is* the production loop for these inputs;
* many realisations stepped through the period map (vectorised), from a burn-in long enough
  for the loop and the processes to forget their start, with the constant disturbance drawn
  uniform in its box and switched on the survey's time before the mission: the fraction of
  runs whose error at each segment's last sample before its waypoint is within ε_s is the
  check's ``p_meet``, per segment and jointly.

None of probable.py's matrices (the augmentation, the Lyapunov solution, the joint
covariance) is used by the simulations.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.theory.design import flight_design
from gcs_regulator.verdict import flown
from gcs_regulator.verdict.check import _disturbance_model, run_check
from gcs_regulator.verdict.retime import hover_state
from test_flown import fly_linear

RATE_HZ, DELAY_S = 50.0, 0.03
#: the stochastic inputs: larger than a SITL's so that the answers are neither 0 nor 1
GUST_SIGMA, GUST_TAU = (0.06, 0.05, 0.04), (0.4, 0.6, 0.3)
COURSE_SIGMA, COURSE_TAU = (0.05, 0.04, 0.03), (8.0, 6.0, 10.0)
NOISE = (0.002, 0.002, 0.003, 0.006, 0.006, 0.008)
BOX = (0.3, 0.3, 0.2)
SETTLED_S = 5.0


def _mission(path: str):
    m = load_mission(path)
    v = m.vehicle.replace(
        loop_delay_s=DELAY_S,
        position_noise_m=NOISE[:3],
        velocity_noise_m_s=NOISE[3:],
        gust_m_s2=tuple(3 * g for g in GUST_SIGMA),
        gust_sigma_m_s2=GUST_SIGMA,
        gust_correlation_s=GUST_TAU,
        course_sigma_m_s2=COURSE_SIGMA,
        course_correlation_s=COURSE_TAU,
    )
    m = dataclasses.replace(m, vehicle=v, design=dataclasses.replace(m.design, disturbance_m_s2=BOX))
    d = flight_design(v)
    return m, d, _disturbance_model(d, m.design.estimator_bandwidth_rad_s)


def _start(m) -> np.ndarray:
    """At rest at the first waypoint (the hover the survey ends in)."""
    x = hover_state(dataclasses.replace(m, waypoints_m=m.waypoints_m[:1]))
    if m.start_yaw_rad is not None:
        x[10] = m.start_yaw_rad
    return x


def _gm_parts(rng, runs: int, parts: int, sigma, tau, ds: float) -> np.ndarray:
    """(parts, runs, 3): a stationary first-order Gauss–Markov process per axis, one value per part."""
    a = np.exp(-ds / np.asarray(tau, float))
    b = np.asarray(sigma, float) * np.sqrt(1.0 - a * a)
    out = np.empty((parts, runs, 3))
    g = rng.standard_normal((runs, 3)) * np.asarray(sigma, float)
    for i in range(parts):
        out[i] = g
        g = a * g + b * rng.standard_normal((runs, 3))
    return out


def _step_period_map(loop, m, design, x0, gust_parts, noise, dbar, burn_in: int, settled: int):
    """The period map stepped sample by sample, every run at once: ``gust_parts`` (periods ×
    substeps, runs, 3), ``noise`` (periods, runs, 6), ``dbar`` (runs, 3) switched on ``settled``
    periods before the mission's first sample; the reference looked ahead from the exosystem
    itself (ω_k = L w(t_k + τ)), zero before the mission (superposition: the reference's part
    starts at rest at ``x0``).  Returns the measured errors (mission samples, runs, p)."""
    nz, ss, h, tau = loop.n_z, loop.substeps, loop.period_s, loop.delay_s
    n = loop.n_x
    runs = dbar.shape[0]
    exo = m.exosystem()
    z = np.zeros((nz, runs))
    F, G_nu, G_om = loop.F, loop.G_nu, loop.G_omega
    out = []
    periods = noise.shape[0]
    for i in range(periods):
        k = i - burn_in  # the mission's sample index
        if k == -settled:
            z[loop.dbar_start : loop.dbar_start + 3] = dbar.T
        if k == 0:
            z[:n] += x0[:, None]
            z[n : 2 * n] += x0[:, None]
        omega = np.zeros(loop.L.shape[0]) if k < 0 else loop.L @ exo(np.array([k * h + tau]))[0]
        if k >= 0:
            e = loop.C_z @ z + loop.C_nu @ noise[i].T - (design.Q @ exo(np.array([k * h]))[0])[:, None]
            out.append(e.T)
        zn = F @ z + G_nu @ noise[i].T + (G_om @ omega)[:, None]
        for s in range(ss):
            zn += loop.gust[s] @ gust_parts[i * ss + s].T
        z = zn
    return np.array(out)


@pytest.fixture(scope="module")
def hop():
    return _mission("missions/short_hop.toml")


def test_the_period_map_flies_a_random_gust_and_noise_as_flys_own_loop_through_every_jump(hop):
    """One realisation of the gusts, the slow course and the noise, with a constant disturbance:
    fly's estimators and predictor on the linear plant give the period map's errors at every
    sample of every segment (to rounding)."""
    m, d, dm = hop
    loop = flown.sampled_loop(d, dm, RATE_HZ, DELAY_S, m.design.velocity_bias_bandwidth_rad_s)
    rng = np.random.default_rng(7)
    t_end = float(m.exosystem().t_jumps_s[-1])
    periods = int(round(t_end * RATE_HZ)) + 1
    ds = 1.0 / RATE_HZ / loop.substeps
    gp = _gm_parts(rng, 1, periods * loop.substeps, GUST_SIGMA, GUST_TAU, ds) + _gm_parts(
        rng, 1, periods * loop.substeps, COURSE_SIGMA, COURSE_TAU, ds
    )
    nu = rng.standard_normal((periods, 1, 6)) * np.asarray(NOISE)
    dbar = np.array([[0.2, -0.1, 0.15]])
    x0 = _start(m)
    _, e_fly = fly_linear(
        m,
        d,
        dm,
        x0,
        t_end - 1.0 / RATE_HZ,
        dbar=dbar[0],
        gust=lambda k, s: gp[k * loop.substeps + s, 0],
        noise=lambda k: nu[k, 0],
    )
    # fly's first sample updates no estimator (it has no previous one): the period map's first tick
    z0 = np.zeros(loop.n_z)
    z0[: loop.n_x] = x0
    z0[loop.n_x : 2 * loop.n_x] = x0
    z0[loop.dbar_start : loop.dbar_start + 3] = dbar[0]
    exo = m.exosystem()
    z = z0
    e_map = []
    for k in range(len(e_fly)):
        t = k / RATE_HZ
        e_map.append(loop.C_z @ z + loop.C_nu @ nu[k, 0] - d.Q @ exo(np.array([t]))[0])
        zeta = np.concatenate([z, nu[k, 0], loop.L @ exo(np.array([t + loop.delay_s]))[0]])
        z = (loop.T_first if k == 0 else loop.T) @ zeta
        z = z + sum(loop.gust[s] @ gp[k * loop.substeps + s, 0] for s in range(loop.substeps))
    e_map = np.array(e_map)
    assert len(exo.t_jumps_s) >= 3  # more than one segment: the jumps are flown
    assert np.max(np.abs(e_map - e_fly)) < 1e-6 * max(1.0, np.max(np.abs(e_fly)))


def _monte_carlo(m, d, dm, runs: int, seed: int = 11, burn_in_s: float = 15.0):
    """The fraction of runs meeting ε_s at each segment's last sample before its waypoint, and jointly."""
    loop = flown.sampled_loop(d, dm, RATE_HZ, DELAY_S, m.design.velocity_bias_bandwidth_rad_s)
    rng = np.random.default_rng(seed)
    jumps = np.asarray(m.exosystem().t_jumps_s, float)
    h = 1.0 / RATE_HZ
    last = [int(np.ceil(t / h - 1e-9)) - 1 for t in jumps[1:]]
    burn = int(round(burn_in_s * RATE_HZ))
    periods = burn + last[-1] + 1
    ds = h / loop.substeps
    gp = _gm_parts(rng, runs, periods * loop.substeps, GUST_SIGMA, GUST_TAU, ds)
    gp += _gm_parts(rng, runs, periods * loop.substeps, COURSE_SIGMA, COURSE_TAU, ds)
    nu = rng.standard_normal((periods, runs, 6)) * np.asarray(NOISE)
    dbar = rng.uniform(-1.0, 1.0, (runs, 3)) * np.asarray(BOX)
    e = _step_period_map(loop, m, d, _start(m), gp, nu, dbar, burn, int(round(SETTLED_S * RATE_HZ)))
    inside = np.linalg.norm(e[last], axis=2) < m.permissible_error_m  # (segments, runs)
    return inside.mean(axis=1), float(np.all(inside, axis=0).mean())


def _eps_about(m, d, dm, confidence: float):
    """The mission with ε_s at the check's joint minimum at ``confidence`` (so that p_meet is neither 0 nor 1)."""
    rep = run_check(m, d, _start(m), disturbance_model=dm, settled_s=SETTLED_S, confidence=confidence)
    return dataclasses.replace(m, permissible_error_m=float(rep.probable_min_permissible_error_m))


@pytest.mark.parametrize(
    "path,runs,tol",
    [
        ("missions/short_hop.toml", 2000, None),
        pytest.param("missions/short_hop.toml", 10_000, 0.01, marks=pytest.mark.slow),
        pytest.param("missions/square.toml", 10_000, 0.01, marks=pytest.mark.slow),
    ],
)
def test_p_meet_is_the_monte_carlo_of_the_sampled_loops_fraction_within_eps(path, runs, tol):
    """The check's p_meet, per segment and jointly, against the fraction of Monte-Carlo runs of
    the loop as flown within ε_s at each segment's last sample: within 0.01 at 10 000 runs
    (the issue's evidence), within four binomial standard errors at fewer."""
    m, d, dm = _mission(path)
    m = _eps_about(m, d, dm, 0.8)
    rep = run_check(m, d, _start(m), disturbance_model=dm, settled_s=SETTLED_S, confidence=0.95)
    per, joint = _monte_carlo(m, d, dm, runs)
    p_seg = np.array([s.p_meet for s in rep.segments])
    assert 0.5 < rep.p_meet < 0.95  # the test is not about certainties
    for p_check, p_mc in list(zip(p_seg, per)) + [(rep.p_meet, joint)]:
        allowed = tol if tol is not None else 4.0 * np.sqrt(max(p_mc * (1 - p_mc), 0.01) / runs)
        assert abs(p_check - p_mc) <= allowed, (p_seg, per, rep.p_meet, joint)


def test_the_probable_minimum_does_not_change_with_the_eps_asked(hop):
    """Common random numbers: the stated minimum at 0.95 is the same for every ε_s asked, and
    asked exactly that much (plus a hair) the probable verdict certifies, a hair less it refuses."""
    m, d, dm = hop
    mins = []
    for eps in (0.01, 0.02, 0.05, 0.2):
        r = run_check(
            dataclasses.replace(m, permissible_error_m=eps),
            d,
            _start(m),
            disturbance_model=dm,
            settled_s=SETTLED_S,
        )
        mins.append(r.probable_min_permissible_error_m)
    assert max(mins) - min(mins) < 1e-12
    mp = mins[0]
    ok = run_check(
        dataclasses.replace(m, permissible_error_m=mp * 1.001),
        d,
        _start(m),
        disturbance_model=dm,
        settled_s=SETTLED_S,
    )
    no = run_check(
        dataclasses.replace(m, permissible_error_m=mp * 0.999),
        d,
        _start(m),
        disturbance_model=dm,
        settled_s=SETTLED_S,
    )
    assert ok.verdict_basis == "probable 0.95" and ok.p_meet >= 0.95
    assert no.p_meet < 0.95 and not no.feasible


def test_after_the_survey_the_constant_disturbance_no_longer_moves_the_error(hop):
    """A hover settled for the survey's 5 s leaves nothing of the box (the observer's time
    constant is 0.5 s): at each segment's end the worst case over the box is the nominal loop's
    with the same floors; from the mission's own start (d̂ = 0) the box costs the continuous
    loop more time than after the survey (what is left of it then is the loop's slowest modes')."""
    m, d, dm = hop
    m = dataclasses.replace(m, permissible_error_m=0.3)  # above the floors: both settle
    settled = run_check(m, d, _start(m), disturbance_model=dm, settled_s=SETTLED_S, gate="worst-case")
    no_box = run_check(
        dataclasses.replace(m, design=dataclasses.replace(m.design, disturbance_m_s2=(0.0, 0.0, 0.0))),
        d,
        _start(m),
        disturbance_model=dm,
        settled_s=SETTLED_S,
        gate="worst-case",
    )
    for a, b in zip(settled.segments, no_box.segments):
        assert a.worst_case_min_permissible_error_m == pytest.approx(
            b.worst_case_min_permissible_error_m, rel=1e-4
        )
    tight = dataclasses.replace(m, permissible_error_m=0.01)
    a = run_check(tight, d, _start(m), disturbance_model=dm, settled_s=SETTLED_S, gate="worst-case")
    b = run_check(tight, d, _start(m), disturbance_model=dm, settled_s=None, gate="worst-case")
    assert b.segments[0].dwell_time_robust_s > a.segments[0].dwell_time_robust_s + 0.5
    assert a.segments[0].dwell_time_exact_s <= a.segments[0].dwell_time_robust_s


def test_a_vehicle_with_bounds_but_no_processes_is_judged_by_its_worst_case_and_says_why(hop):
    m, d, dm = hop
    v = m.vehicle.replace(gust_sigma_m_s2=(0.0,) * 3, course_sigma_m_s2=(0.0,) * 3)
    rep = run_check(
        dataclasses.replace(m, vehicle=v), d, _start(m), disturbance_model=dm, settled_s=SETTLED_S
    )
    assert rep.verdict_basis == "worst case"
    assert "identify writes them" in rep.basis_note
    assert rep.to_json()["verdict_basis"] == "worst case"
    assert rep.to_json()["p_meet"] is None


def test_the_counted_decision_is_the_quantiles_own_at_every_eps():
    """above_at_confidence decides 'quantile ≥ ε_s' by counting draws below ε_s; against the
    quantiles themselves, at ε_s all around them and exactly at them (the interpolation's ties)."""
    from types import SimpleNamespace

    from gcs_regulator.verdict.probable import _quantile_at_or_above, sample_quantiles

    rng = np.random.default_rng(4)
    a = rng.standard_normal((3, 3))
    aug = SimpleNamespace(C=np.eye(3), error_cov=1e-4 * (a @ a.T + np.eye(3)))
    means = 0.02 * rng.standard_normal((300, 3))
    E = 0.01 * rng.standard_normal((300, 3, 3))
    box = (0.2, 0.1, 0.3)
    q = sample_quantiles(aug, means, E, box, 0.95)
    for eps in list(np.quantile(q, np.linspace(0, 1, 9))) + list(q[:20]) + list(np.nextafter(q[:20], 0)):
        np.testing.assert_array_equal(_quantile_at_or_above(aug, means, E, box, eps, 0.95), q >= eps)
