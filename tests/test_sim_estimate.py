"""The built-in vehicle's estimate errors (sim/estimate.py): a velocity bias whose wander is
a first-order Gauss–Markov process with the stated std and correlation time."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sim.config import SimConfig
from sim.estimate import WANDER_CORRELATION_S, EstimateErrors


def _reported(config, n, step_ms=20, seed=1):
    est = EstimateErrors(config, np.random.default_rng(seed))
    x = np.arange(12, dtype=float)
    return np.array([est.reported(x, k * step_ms) for k in range(n)]), x


def test_no_errors_by_default_and_the_state_is_not_modified():
    out, x = _reported(SimConfig(), 50)
    assert np.all(out == x)
    assert np.all(x == np.arange(12))


def test_velocity_bias_has_its_mean_std_and_correlation_time():
    mean, sigma = (-0.015, -0.012, 0.0), 0.003
    out, x = _reported(SimConfig(velocity_bias_m_s=mean, velocity_wander_m_s=sigma), 200_000)
    b = out[:, [1, 3, 5]] - x[[1, 3, 5]]
    assert np.all(
        out[:, [0, 2, 4, 6, 7, 8, 9, 10, 11]] == x[[0, 2, 4, 6, 7, 8, 9, 10, 11]]
    )  # only the velocity
    # 4000 s at 20 ms = 2000 correlation times: the sample mean's std is σ/√1000 ≈ 0.1 mm/s
    assert b.mean(axis=0) == pytest.approx(mean, abs=4e-4)
    assert b.std(axis=0) == pytest.approx([sigma] * 3, rel=0.08)
    lag = int(1000 * WANDER_CORRELATION_S / 20)
    w = b - b.mean(axis=0)
    rho = np.mean(w[lag:] * w[:-lag], axis=0) / w.var(axis=0)
    assert rho == pytest.approx([math.exp(-1.0)] * 3, abs=0.06)


def test_the_wander_advances_once_per_report_time():
    """Several messages of one time (ATTITUDE, LOCAL_POSITION_NED …) report one bias."""
    est = EstimateErrors(SimConfig(velocity_wander_m_s=0.01), np.random.default_rng(0))
    a = est.velocity_bias(100)
    assert np.all(est.velocity_bias(100) == a)
    assert np.all(est.velocity_bias(140) != a)


def test_one_seed_gives_one_wander_in_vehicle_time_however_often_it_is_asked():
    """Two flights of one seed ask at different times and for different numbers of reports
    (take-off and link timing differ): at the times both ask, the wander is the same; the
    noise's and the link's generator does not move it; another seed gives another wander."""
    cfg = SimConfig(velocity_wander_m_s=0.003, position_noise_m=0.01, seed=3)
    sparse = EstimateErrors(cfg, np.random.default_rng(1))
    dense = EstimateErrors(cfg, np.random.default_rng(2))
    x = np.zeros(12)
    asked = {t: sparse.velocity_bias(t) for t in range(0, 60_000, 20)}
    for t in range(0, 60_000, 2):
        dense.reported(x, t)  # draws position noise from its own generator in between
        if t in asked:
            assert np.all(dense.velocity_bias(t) == asked[t]), t
    other = EstimateErrors(SimConfig(velocity_wander_m_s=0.003, seed=4), np.random.default_rng(1))
    assert np.all(other.velocity_bias(30_000) != asked[30_000])
