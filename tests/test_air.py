"""Today's air (gcs_regulator.identify.air): the spread a survey hover measures against an
independent simulation of the stated processes, the vehicle judged with the larger floors, and
the guard's box about the constant found."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gcs_regulator.fly.guards import Guards
from gcs_regulator.identify.air import (
    air_used,
    expected_spread,
    measure_air,
    stationary_estimate_spread,
    window_variance,
)
from gcs_regulator.theory.vehicle import Vehicle

HZ = 50.0
LAM = np.array([2.0, 2.0, 2.0])
VEHICLE = Vehicle(
    gust_sigma_m_s2=(0.01, 0.02, 0.005),
    gust_correlation_s=(0.2, 0.3, 0.25),
    course_sigma_m_s2=(0.01, 0.0, 0.0),
    course_correlation_s=(6.0, 1.0, 1.0),
    gust_m_s2=(0.03, 0.05, 0.012),
    drift_m_s3=(0.002, 0.0, 0.0),
    position_noise_m=(0.001, 0.001, 0.001),
    velocity_noise_m_s=(0.002, 0.002, 0.002),
)


def _gauss_markov(rng, sigma, tau, n, hz=HZ):
    """Exact discretisation of a first-order Gauss–Markov process, started stationary."""
    a = np.exp(-1.0 / (hz * tau))
    x = np.empty(n)
    x[0] = sigma * rng.standard_normal()
    e = sigma * np.sqrt(1 - a * a) * rng.standard_normal(n)
    for k in range(1, n):
        x[k] = a * x[k - 1] + e[k]
    return x


def _survey(rng, vehicle, scale=1.0, constant=(0.0, 0.0, 0.0), seconds=6.0, warm_s=20.0):
    """A hover's samples: d the vehicle's processes (× ``scale``) about ``constant``, d̂ the
    observer's first-order lag of it (integrated at 1 kHz), the position still."""
    n_fast = int((warm_s + seconds) * 1000)
    d = np.zeros((n_fast, 3))
    for i in range(3):
        for s, t in ((vehicle.gust_sigma_m_s2[i], vehicle.gust_correlation_s[i]),
                     (vehicle.course_sigma_m_s2[i], vehicle.course_correlation_s[i])):  # fmt: skip
            if s > 0:
                d[:, i] += _gauss_markov(rng, scale * s, t, n_fast, 1000.0)
    d += np.asarray(constant)
    dh = np.zeros_like(d)
    dh[0] = d[0]
    for k in range(1, n_fast):
        dh[k] = dh[k - 1] + 1e-3 * LAM * (d[k - 1] - dh[k - 1])
    keep = slice(int(warm_s * 1000), None, int(1000 / HZ))
    dh = dh[keep]
    t = np.arange(len(dh)) / HZ
    return t, np.zeros((len(t), 3)), np.zeros((len(t), 3)), dh


def test_the_window_variance_is_the_mean_sample_variance_of_the_process():
    rng = np.random.default_rng(3)
    tau, n = 0.7, 200
    acov = np.exp(-np.arange(n) / (HZ * tau))
    draws = [np.var(_gauss_markov(rng, 1.0, tau, n)) for _ in range(3000)]
    assert window_variance(acov, n) == pytest.approx(np.mean(draws), rel=0.03)


def test_a_survey_of_the_stated_air_measures_about_its_expected_spread():
    rng = np.random.default_rng(5)
    airs = [measure_air(*_survey(rng, VEHICLE), LAM, VEHICLE) for _ in range(40)]
    sigma2 = np.mean([np.square(a.sigma_m_s2) for a in airs], axis=0)
    expected = np.square(airs[0].expected_sigma_m_s2)
    # the reconstructed d of the survey's own samples, against the processes' analytic spread
    np.testing.assert_allclose(sigma2[:2], expected[:2], rtol=0.25)
    assert np.allclose(expected, np.square(expected_spread(VEHICLE, HZ, airs[0].samples)))


def test_three_times_the_air_is_measured_as_about_three_and_judged_three_times_stronger():
    rng = np.random.default_rng(7)
    airs = [measure_air(*_survey(rng, VEHICLE, scale=3.0), LAM, VEHICLE) for _ in range(20)]
    level = np.sqrt(np.mean([np.square(a.level) for a in airs], axis=0))
    np.testing.assert_allclose(level, 3.0, rtol=0.3)
    a = airs[0]
    used = air_used(VEHICLE, a)
    for i, k in enumerate(a.level):
        assert k > 1
        assert used.gust_sigma_m_s2[i] == pytest.approx(k * VEHICLE.gust_sigma_m_s2[i])
        assert used.course_sigma_m_s2[i] == pytest.approx(k * VEHICLE.course_sigma_m_s2[i])
        assert used.drift_m_s3[i] == pytest.approx(k * VEHICLE.drift_m_s3[i])
        assert used.gust_m_s2[i] >= k * VEHICLE.gust_m_s2[i] - 1e-12
    assert used.gust_correlation_s == VEHICLE.gust_correlation_s  # a level, not a spectrum


def test_calmer_air_keeps_the_files_floors_and_the_constant_is_the_boxs_centre():
    rng = np.random.default_rng(11)
    a = measure_air(*_survey(rng, VEHICLE, scale=0.2, constant=(0.4, -0.3, 0.6)), LAM, VEHICLE)
    np.testing.assert_allclose(a.constant_m_s2, (0.4, -0.3, 0.6), atol=0.02)
    used = air_used(VEHICLE, a)
    assert all(k < 1 for k in a.level)
    for name in ("gust_sigma_m_s2", "course_sigma_m_s2", "gust_m_s2", "drift_m_s3", "position_noise_m"):
        assert getattr(used, name) == pytest.approx(getattr(VEHICLE, name)), name


def test_an_axis_the_file_states_nothing_on_gets_todays_process():
    rng = np.random.default_rng(13)
    bare = dataclasses.replace(VEHICLE, gust_sigma_m_s2=(0.01, 0.02, 0.0), gust_correlation_s=(0.2, 0.3, 0.0))
    t, p, v, dh = _survey(rng, VEHICLE)
    a = measure_air(t, p, v, dh, LAM, bare)
    assert a.level[2] == float("inf") and a.to_json()["level"][2] is None
    used = air_used(bare, a)
    assert used.gust_sigma_m_s2[2] == pytest.approx(a.sigma_m_s2[2])
    assert 0.05 <= used.gust_correlation_s[2] <= 5.0


def test_too_short_a_survey_measures_nothing():
    t = np.arange(60) / HZ
    z = np.zeros((60, 3))
    assert measure_air(t, z, z, z, LAM, VEHICLE) is None


def test_the_stationary_spread_of_the_estimate_is_the_lag_of_each_process():
    s = stationary_estimate_spread(VEHICLE, LAM)
    g, c = np.array(VEHICLE.gust_sigma_m_s2), np.array(VEHICLE.course_sigma_m_s2)
    tg, tc = np.array(VEHICLE.gust_correlation_s), np.array(VEHICLE.course_correlation_s)
    # a first-order lag Λ of a process of correlation time τ keeps Λτ/(1+Λτ) of its variance
    want = np.sqrt(g**2 * 2 * tg / (1 + 2 * tg) + c**2 * 2 * tc / (1 + 2 * tc))
    np.testing.assert_allclose(s, want)
    rng = np.random.default_rng(17)
    *_, dh = _survey(rng, VEHICLE, seconds=200.0)
    np.testing.assert_allclose(dh.std(axis=0)[1:], s[1:], rtol=0.15)


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def test_the_guard_judges_the_disturbance_about_todays_constant_and_says_when_the_air_worsens():
    clock = _Clock()
    g = Guards(None, (0.5, 0.5, 0.6), clock=clock)
    g.todays_air((1.2, 0.0, 0.5), (0.05, 0.05, 0.05), 50)
    rng = np.random.default_rng(1)
    for k in range(200):  # a steady wind beyond 2 × the box from zero, within it about today's
        clock.t = k * 0.02
        assert (
            g.check(
                {}, (0, 0, 5), np.array((1.2, 0.0, 0.5)) + 0.001 * rng.standard_normal(3), "mission", True
            )
            is None
        )
    assert g.warnings == [] and g.outside_box_s == 0.0
    for k in range(200, 400):  # the air worsens: a spread of 0.2 m/s^2 in x
        clock.t = k * 0.02
        g.check({}, (0, 0, 5), np.array((1.2 + 0.2 * rng.standard_normal(), 0.0, 0.5)), "mission", True)
    assert len(g.warnings) == 1 and "worsened" in g.warnings[0]
    g2 = Guards(None, (0.5, 0.5, 0.6), clock=clock)
    for k in range(100):  # without a survey the same wind is outside 2 × the box: the flight ends
        clock.t = 10 + k * 0.02
        fault = g2.check({}, (0, 0, 5), np.array((1.2, 0.0, 0.5)), "mission", True)
    assert fault is not None and "2 x the certified box" in fault


def test_the_in_flight_limit_is_twice_the_larger_spread_and_never_below_the_floor():
    from gcs_regulator.identify.air import SPREAD_FLOOR_M_S2, WORSE_FACTOR, spread_limit

    s = stationary_estimate_spread(VEHICLE, LAM)
    lim = spread_limit(VEHICLE, (0.1, 0.0, 0.0), LAM)
    assert lim[0] == pytest.approx(WORSE_FACTOR * 0.1)
    assert lim[1] == pytest.approx(max(WORSE_FACTOR * s[1], SPREAD_FLOOR_M_S2))
    assert np.all(spread_limit(Vehicle(), (0.0, 0.0, 0.0), LAM) == SPREAD_FLOOR_M_S2)


@pytest.mark.network
def test_a_flight_in_worse_air_than_its_file_measures_it_and_hands_over_before_the_mission(tmp_path):
    """The built-in vehicle in turbulence with the ArduCopter SITL's calm floors: the survey hover
    measures the air several times the file's on every axis, the check from the hover judges with
    the file's processes that many times stronger, refuses, and the vehicle is handed over (LAND)
    before the mission; the same flight in calm air measures no more than the file states."""
    import json
    import subprocess
    import sys

    from conftest import ROOT
    from gcs_regulator.mission.toml_file import load_vehicle_file

    # the built-in vehicle's own physics, with the floors of the ArduCopter SITL's calm file
    sitl = load_vehicle_file(str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml"))
    floors = sitl.floors()
    vf = str(tmp_path / "floors.toml")
    with open(vf, "w") as fh:
        fh.write("[vehicle]\n" + "".join(f"{k} = {list(v)}\n" for k, v in floors.items()))
    stated = load_vehicle_file(vf)

    def flight(sim_args):
        p = subprocess.run(
            [sys.executable, "-m", "gcs_regulator.cli", "fly", str(ROOT / "missions" / "short_hop.toml"), "--sim",
             "--sim-speed", "4", "--vehicle", vf, "--quiet", "--json", "--log", str(tmp_path / "f.mcap"),
             f"--sim-args={sim_args}"],
            capture_output=True, text=True, timeout=300,
        )  # fmt: skip
        return json.loads(p.stdout)

    rough = flight("--turbulence 0.2,0.2,0.2 --seed 3")
    level = rough["floors_measured"]["level"]
    assert min(level) > 2, level
    assert rough["reason"] == "refused in the air" and not rough["completed"]
    assert rough["exit_action"]["mode"] == "LAND" and rough["exit_action"]["confirmed"]
    used = rough["floors_used"]
    for i, k in enumerate(level):
        assert used["gust_sigma_m_s2"][i] == pytest.approx(k * stated.gust_sigma_m_s2[i], rel=1e-6)
        assert used["gust_correlation_s"][i] == stated.gust_correlation_s[i]
    calm = flight("")
    assert calm["completed"], calm["reason"]
    assert max(calm["floors_measured"]["level"]) <= 1.0
    assert calm["floors_used"]["gust_sigma_m_s2"] == pytest.approx(list(stated.gust_sigma_m_s2))
