"""The verdict's floors measured from a flight (gcs_regulator.identify.floors), against synthetic flights
whose noise and gusts are known."""

from __future__ import annotations

import numpy as np
import pytest

from gcs_regulator.identify.floors import SUP_MARGIN, estimate_floors

#: the bounds identify writes are the largest seen × (1 + SUP_MARGIN): what was seen, undone
SEEN = 1.0 + SUP_MARGIN

HZ = 50.0


def _flight(seconds=60.0, sigma_p=0.001, sigma_v=0.01, seed=1):
    rng = np.random.default_rng(seed)
    t = np.arange(0.0, seconds, 1.0 / HZ)
    course = np.column_stack([np.sin(0.3 * t), np.cos(0.2 * t), 2.0 + 0.1 * np.sin(0.5 * t)])
    rate = np.column_stack([0.3 * np.cos(0.3 * t), -0.2 * np.sin(0.2 * t), 0.05 * np.cos(0.5 * t)])
    p = course + rng.normal(scale=sigma_p, size=course.shape)
    v = rate + rng.normal(scale=sigma_v, size=rate.shape)
    return t, course, rate, p, v


def test_noise_is_the_wander_about_the_smooth_course():
    t, course, rate, p, v = _flight()
    f = estimate_floors(t, p, v)
    assert np.allclose(f.position_noise_m, 0.001, rtol=0.1)
    assert np.allclose(f.velocity_noise_m_s, 0.01, rtol=0.1)
    assert f.gust_m_s2 is None and f.truth_position_std_m is None


def test_truth_deviation_is_reported_beside():
    t, course, rate, p, v = _flight()
    drift = np.column_stack([0.01 * np.sin(0.1 * t)] * 3)  # a slow wander the vehicle follows
    f = estimate_floors(t, p + drift, v, truth_position_m=course, truth_velocity_m_s=rate)
    assert np.allclose(f.truth_position_std_m, np.std(drift[:, 0] + 0 * t), rtol=0.1)
    assert np.allclose(f.position_noise_m, 0.001, rtol=0.15)  # the slow drift is not the verdict's noise


def _observed(d, lam=2.0):
    """d through the observer's first-order low-pass, sampled exactly."""
    d = np.broadcast_to(np.asarray(d, float)[:, None], (len(d), 3))
    dh = np.zeros_like(d)
    for k in range(1, len(d)):
        dh[k] = dh[k - 1] + (1 - np.exp(-lam / HZ)) * (d[k - 1] - dh[k - 1])
    return dh


def test_gust_from_the_observer_corrected_for_its_bandwidth():
    """d̂ is d through the observer's first-order low-pass (Λ = 2 rad/s): a ±0.2 m/s² gust
    switching every 3 s shows in d̂ at about 0.2·(1 − e^{−6}); corrected, its excursion is 0.2,
    and the bound written is that excursion with the margin — above the gust, a bound."""
    t, course, rate, p, v = _flight()
    d = 0.2 * np.sign(np.sin(2 * np.pi * t / 6.0)) + 0.1  # a constant part, and the gust
    f = estimate_floors(t, p, v, d_hat_m_s2=_observed(d), bandwidth_rad_s=(2.0,) * 3)
    assert np.allclose(np.array(f.gust_m_s2) / SEEN, 0.2, rtol=0.2)
    assert min(f.gust_m_s2) >= 0.2
    assert np.allclose(f.constant_m_s2, 0.1, atol=0.01)
    # without the correction the low-passed estimate alone would understate a faster gust
    fast = 0.2 * np.sin(2 * np.pi * t / 2.5)
    dh2 = _observed(fast)
    f2 = estimate_floors(t, p, v, d_hat_m_s2=dh2, bandwidth_rad_s=(2.0,) * 3)
    assert float(np.max(np.abs(dh2))) < 0.75 * 0.2 < f2.gust_m_s2[0] / SEEN < 1.1 * 0.2


def test_a_slow_course_is_drift_not_gust():
    """A disturbance that wanders by ±0.05 m/s² over a minute (rate ≤ 0.0052 m/s³) is drift: its
    rate is measured, and it is no gust; counted as one it would have been 0.05."""
    t, course, rate, p, v = _flight()
    d = 0.1 + 0.05 * np.sin(2 * np.pi * t / 60.0)
    f = estimate_floors(t, p, v, d_hat_m_s2=_observed(d), bandwidth_rad_s=(2.0,) * 3)
    assert np.allclose(np.array(f.drift_m_s3) / SEEN, 0.05 * 2 * np.pi / 60.0, rtol=0.2)
    assert max(f.gust_m_s2) < 0.01
    assert np.allclose(f.course_peak_m_s2, 0.15, rtol=0.05)  # what the box must hold
    assert f.vehicle_fields()["drift_m_s3"] == list(f.drift_m_s3)


def test_too_short_a_flight_gives_none():
    t, course, rate, p, v = _flight(seconds=0.5)
    assert estimate_floors(t, p, v) is None


@pytest.mark.parametrize("nan_until", [0, 500])
def test_gust_only_where_the_observer_ran(nan_until):
    t, course, rate, p, v = _flight()
    dh = np.full((t.size, 3), 0.05)
    dh[:nan_until] = np.nan
    f = estimate_floors(t, p, v, d_hat_m_s2=dh)
    assert np.allclose(f.gust_m_s2, 0.0, atol=1e-9)


def test_the_noise_is_measured_on_the_quiet_runs_only():
    from gcs_regulator.identify.manoeuvre import IDENT_DOUBLETS, IDENT_SETTLE_S, manoeuvre_quiet
    from gcs_regulator.identify.floors import wander

    hz = 50.0
    t = np.arange(0, 40, 1 / hz)
    quiet = manoeuvre_quiet(t)
    for t0, half, _, _ in IDENT_DOUBLETS:  # every doublet and its settling is left out
        assert not quiet[(t >= t0) & (t < t0 + 2 * half + IDENT_SETTLE_S)].any()
    assert quiet[t < IDENT_DOUBLETS[0][0]].all() and quiet[t > 30].all()
    rng = np.random.default_rng(2)
    x = 1e-3 * rng.standard_normal((t.size, 3))
    # a step (a doublet's transient) inside the loud part: it moves the whole-log wander, not the quiet one
    loud = x.copy()
    loud[(t > 12) & (t < 12.5)] += 0.05
    np.testing.assert_allclose(wander(loud, hz, quiet), wander(x, hz, quiet))
    assert np.all(wander(loud, hz) > 2 * wander(x, hz))
    np.testing.assert_allclose(
        wander(x, hz, quiet), 1e-3, rtol=0.1
    )  # white noise: its σ (the cubic fit takes ~3 %)
    np.testing.assert_array_equal(wander(x, hz, np.ones(t.size, bool)), wander(x, hz))
