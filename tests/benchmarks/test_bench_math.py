"""Benchmarks of the math (run: ``python -m pytest tests/benchmarks --benchmark-enable -m 'not slow or slow'``).

Targets (issues): design ≤ 2 ms (with the disturbance model too); check ≤ 50 ms (nominal, the
continuous loop), ≤ 100 ms with the robust dwell time over the disturbance box, ≤ 150 ms with
the loop as flown (sampled, delayed, robust, gusts and noise floor); dwell for 10 000 starts ≤ 100 ms;
nonlinear 120 s mission at dt = 1 ms ≥ 100× real time; 1 000 nonlinear 20 s runs ≤ 30 s.
The tests only measure; they never assert a wall-clock time.
"""

import numpy as np
import pytest

from conftest import PAPER_MISSION, X01
from gcs_regulator.verdict.check import run_check
from gcs_regulator.theory.design import design
from gcs_regulator.theory.dwell import Modes, dwell_times
from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.theory.plants import make_plant, rotor_plant
from gcs_regulator.verdict.simulate import monte_carlo, simulate


def test_bench_full_design_rotor(benchmark):
    d = benchmark(lambda: design(rotor_plant(), "lqr"))
    assert d.alpha >= 1


def test_bench_full_design_with_disturbance_model(benchmark):
    from gcs_regulator.theory.disturbance import disturbance_model

    def both():
        d = design(make_plant("attitude"), "lqr")
        return d, disturbance_model(d)

    d, dm = benchmark(both)
    assert dm.residual < 1e-9


def test_bench_francis_only(benchmark):
    from gcs_regulator.theory.design import solve_francis
    from gcs_regulator.theory.exosystem import chain_exosystem

    p = rotor_plant()
    S, Q = chain_exosystem()
    sol = benchmark(lambda: solve_francis(p.A, p.B, p.C, S, Q))
    assert sol.residual_sylvester < 1e-9


def test_bench_check_paper(benchmark):
    m = load_mission(PAPER_MISSION)
    d = design(make_plant("attitude"))
    r = benchmark(lambda: run_check(m, d, X01, disturbance_m_s2=(0.0, 0.0, 0.0), rate_hz=None))
    assert all(s.timing_ok for s in r.segments)  # (segment 1 commands 66°: beyond the limits)


def test_bench_check_paper_robust(benchmark):
    m = load_mission(PAPER_MISSION)
    d = design(make_plant("attitude"))
    r = benchmark(lambda: run_check(m, d, X01, rate_hz=None))  # the default box, 8 vertices per segment
    assert (
        all(s.timing_ok for s in r.segments)
        and r.segments[0].dwell_time_robust_s > r.segments[0].dwell_time_exact_s
    )


def test_bench_check_paper_as_flown(benchmark):
    """The verdict's whole check: continuous and sampled (50 Hz, 30 ms delay predicted over),
    robust over the box, gusts, drift and the estimate's noise floor."""
    m = load_mission(PAPER_MISSION)
    v = m.vehicle.replace(
        loop_delay_s=0.03,
        gust_m_s2=(0.01, 0.01, 0.01),
        drift_m_s3=(0.005, 0.005, 0.005),
        position_noise_m=(0.001, 0.001, 0.001),
        velocity_noise_m_s=(0.005, 0.005, 0.005),
    )
    m = m.__class__(**{**m.__dict__, "vehicle": v, "permissible_error_m": 0.05})
    d = design(make_plant("attitude", v))
    r = benchmark(lambda: run_check(m, d, X01))
    assert r.flown.gust_peak_m > 0 and r.flown.noise_floor_m > 0 and r.flown.drift_peak_m > 0
    assert np.isfinite(r.segments[0].dwell_time_robust_sampled_s)


def test_bench_dwell_10000(benchmark):
    d = design(rotor_plant(), "paper")
    m = load_mission(PAPER_MISSION)
    modes = Modes.of(d.A1, d.plant.C)
    e0 = X01 - d.Pi @ m.exosystem().w0[0]
    E = e0[None, :] * np.random.default_rng(0).uniform(0.5, 2.0, (10_000, 1))
    r = benchmark(lambda: dwell_times(modes, d.plant.C, E, 0.01))
    assert r.exact_s.shape == (10_000,)


def test_bench_nonlinear_120s(benchmark):
    m = load_mission(PAPER_MISSION)
    d = design(make_plant("attitude"))
    simulate(m, d, X01, n_segments=1, dt=0.01)  # compile
    r = benchmark.pedantic(lambda: simulate(m, d, X01, dt=1e-3), rounds=5, iterations=1)
    benchmark.extra_info["sim_seconds_per_wall_second"] = (
        120.0 / benchmark.stats.stats.mean if benchmark.stats else None
    )
    assert not r.diverged


@pytest.mark.slow
def test_bench_monte_carlo_1000(benchmark):
    m = load_mission(PAPER_MISSION)
    d = design(make_plant("attitude"))
    rng = np.random.default_rng(1)
    starts = np.zeros((1000, 12))
    starts[:, [0, 2, 4]] = [5, 3, 1] + rng.normal(scale=3, size=(1000, 3))
    r = benchmark.pedantic(lambda: monte_carlo(m, d, starts, progress=False), rounds=1, iterations=1)
    assert r.tracked.mean() > 0.9


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_bench_plan_paper(benchmark):
    """``plan`` on the paper mission from x01, nonlinear verification included (target < 2 s)."""
    from gcs_regulator.verdict.retime import retime

    m = load_mission(PAPER_MISSION)
    d = design(make_plant("attitude"))
    r = benchmark.pedantic(lambda: retime(m, d, X01), rounds=2, iterations=1)
    assert r.feasible and r.total_new_s < 120.0
