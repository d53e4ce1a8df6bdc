import numpy as np
import pytest
from numpy.testing import assert_allclose

from conftest import X01
from gcs_regulator.verdict.check import run_check
from gcs_regulator.cli import main
from gcs_regulator.theory.design import design
from gcs_regulator.theory.dwell import Modes
from gcs_regulator.theory.plants import make_plant
from gcs_regulator.verdict.simulate import monte_carlo, simulate


@pytest.fixture(scope="module")
def default_designs(paper_mission):
    return {p: design(make_plant(p)) for p in ("rotor", "attitude")}


def test_linear_sim_matches_exact_response(paper_mission, paper_design):
    r = simulate(paper_mission, paper_design, X01, model="linear", dt=1e-3)
    modes = Modes.of(paper_design.A1, paper_design.plant.C)
    eps0 = X01 - paper_design.Pi @ paper_mission.exosystem().w0[0]
    sel = r.t_s < 20.0
    exact = modes.error(r.t_s[sel], eps0)
    assert np.max(np.abs(r.error_norm[sel] - exact)) < 1e-6
    chk = run_check(paper_mission, paper_design, X01)
    assert abs(r.arrival_time(0.01) - chk.segments[0].dwell_time_exact_s) < 1e-3
    for j in range(1, 4):  # later jumps too: the check's propagated state is the simulated one
        assert abs(r.arrival_time(0.01, j) - chk.segments[j].dwell_time_exact_s) < 1e-3


@pytest.mark.parametrize("plant", ["rotor", "attitude"])
def test_rk4_matches_solve_ivp_nonlinear(paper_mission, default_designs, plant):
    d = default_designs[plant]
    a = simulate(paper_mission, d, X01, dt=1e-3, n_segments=2, record_every=10)
    b = simulate(paper_mission, d, X01, dt=1e-3, n_segments=2, record_every=10, method="solve_ivp")
    assert a.t_s.shape == b.t_s.shape
    assert_allclose(a.t_s, b.t_s, atol=1e-9)
    assert np.max(np.abs(a.x[:, [0, 2, 4]] - b.x[:, [0, 2, 4]])) < 1e-5


@pytest.mark.parametrize("plant", ["rotor", "attitude"])
def test_default_design_flies_paper_mission_nonlinear(paper_mission, default_designs, plant):
    d = default_designs[plant]
    r = simulate(paper_mission, d, X01, dt=1e-3, record_every=5)
    assert not r.diverged
    assert np.all(r.waypoint_errors() < 0.01)
    assert r.peak_tilt_rad < d.plant.vehicle.tilt_limit_rad
    if plant == "rotor":
        assert np.max(r.u) <= 1100.0 and not np.any(r.saturated)


def test_paper_gain_nonlinear_arrival(paper_mission, paper_design):
    """Measured (docs/theory.md §6): the paper's K on the nonlinear rotor model arrives at 8.16 s, tilt 33°, ≤ 356 rad/s."""
    r = simulate(paper_mission, paper_design, X01, dt=1e-3, n_segments=1)
    assert r.arrival_time(0.01) == pytest.approx(8.16, abs=0.01)
    assert np.degrees(r.peak_tilt_rad) == pytest.approx(33.7, abs=0.5)
    assert np.max(r.u) == pytest.approx(356, abs=1)


def test_jump_lands_on_step_boundary(paper_mission, default_designs):
    r = simulate(paper_mission, default_designs["attitude"], X01, dt=0.0007)  # 20/0.0007 is not an integer
    for tj in paper_mission.times_s[1:-1]:
        assert np.any(np.abs(r.t_s - tj) < 1e-12)
        k = int(np.argmin(np.abs(r.t_s - tj)))
        assert r.segment[k] == r.segment[k - 1] + 1


def test_sample_and_hold_with_delay_still_tracks(paper_mission, default_designs):
    r = simulate(paper_mission, default_designs["attitude"], X01, dt=1e-3, control_rate_hz=50, delay_s=0.02)
    assert not r.diverged
    assert np.all(r.waypoint_errors() < 0.05)
    # held: the applied input changes only every 20 steps
    changes = np.nonzero(np.any(np.diff(r.u, axis=0) != 0, axis=1))[0] + 1
    assert np.all(changes % 20 == 0)


def test_wind_and_mass_perturbation_change_the_flight(paper_mission, default_designs):
    d = default_designs["attitude"]
    base = simulate(paper_mission, d, X01, n_segments=1, record_every=10)
    windy = simulate(paper_mission, d, X01, n_segments=1, record_every=10, wind_force_n=(0.5, 0, 0))
    # a constant force F on a proportional loop leaves a steady offset; x error grows with F
    assert windy.error[-1, 0] > base.error[-1, 0] + 1e-3


def test_monte_carlo_equals_single_runs(paper_mission, default_designs):
    d = default_designs["attitude"]
    rng = np.random.default_rng(7)
    starts = np.zeros((6, 12))
    starts[:, [0, 2, 4]] = [5, 3, 1] + rng.normal(scale=2, size=(6, 3))
    mc = monte_carlo(paper_mission, d, starts, progress=False)
    for i in (0, 5):
        r = simulate(paper_mission, d, starts[i], n_segments=1, record_every=10)
        assert mc.final_error_m[i] == pytest.approx(r.error_norm[-1], rel=1e-9)
        assert mc.arrival_s[i] == pytest.approx(r.arrival_time(0.01), rel=1e-9)
    assert mc.tracked.all()


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_reproduce_cli(tmp_path, capsys):
    assert main(["reproduce", "--out", str(tmp_path), "--dt", "0.002"]) == 0
    text = (tmp_path / "report.md").read_text()
    assert "7.4107 / 7.4107" in text and "12.4225 / 12.4225" in text
    for tag in ("paper", "default"):
        for fig in ("fig3_path", "fig4_6_tracking", "fig7_error", "fig8_timer"):
            assert (tmp_path / f"{tag}_{fig}.png").stat().st_size > 10_000


def test_diverged_is_false_when_record_every_does_not_divide_the_steps(paper_mission, paper_design):
    """A stable run whose last recorded sample is not the segment's end has not diverged."""
    r = simulate(paper_mission, paper_design, X01, dt=1e-3, n_segments=1, record_every=7)
    assert 20000 % 7 != 0 and r.t_s[-1] < 20.0
    assert not r.diverged


def test_diverged_watches_the_whole_state(paper_mission, paper_design):
    """A yaw loop made unstable blows up in ψ, ψ̇ long before any position does: flagged
    as diverged, and the run stops at the first state component beyond the limit."""
    import dataclasses

    from gcs_regulator.theory.kernels import DIVERGED_ABS

    K = paper_design.K.copy()
    K[:, 10:] *= -1.0
    r = simulate(
        paper_mission, dataclasses.replace(paper_design, K=K), X01, model="linear", dt=1e-3, n_segments=1
    )
    assert r.diverged
    assert r.t_s[-1] < 19.0
    assert np.max(np.abs(r.x[:, [0, 2, 4]])) < DIVERGED_ABS  # positions alone would not have told


def test_table1_verdict_is_the_tracking_outcome(paper_mission, paper_design):
    """A short actuator clip is reported beside the verdict, not as a failure: every row whose
    nonlinear error is below eps_s at the end of segment 1 (no tumble) is 'tracked' and
    has a nonlinear arrival time; the clip duration is the count of clipped samples × dt."""
    from gcs_regulator.scale.reproduce import table1

    eps = paper_mission.permissible_error_m
    rows = table1(paper_mission, paper_design, dt=1e-3)
    for r in rows:
        tracked = np.isfinite(r.final_error_nonlinear_m) and r.final_error_nonlinear_m < eps
        assert (r.verdict == "tracked") == tracked, r
        assert np.isfinite(r.arrival_nonlinear_s) == tracked
        assert r.clip_s >= 0.0 or not np.isfinite(
            r.final_error_nonlinear_m
        )  # no clip figure for a diverged run
    assert any(r.verdict == "tracked" and r.clip_s > 0 for r in rows)  # the clipped-but-tracking case exists


def test_the_nonlinear_height_follows_the_linear_design_exactly():
    """The attitude plant's thrust lifted by 1/(cos φ cos θ) (docs/theory.md §7e): on a 15 m box
    flown at up to 2.7 m/s (9° of tilt) the nonlinear vehicle's height is the linear model's to
    1e-9 m (the LQR's thrust row sees only z, ż), where the tilt's loss of lift left 18 mm."""
    from gcs_regulator.mission.toml_file import mission_from_dict

    box = {
        "mission": {
            "name": "box",
            "frame": "nwu",
            "continuity": "c2",
            "permissible_error_m": 0.01,
            "start_state": [0, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0],
        },
        "waypoints": [
            {"position_m": p, "time_s": t}
            for p, t in (
                ([0, 0, 5], 0),
                ([15, 0, 5], 7.5),
                ([15, 10, 6], 12.5),
                ([0, 10, 6], 20),
                ([0, 0, 5], 26),
            )
        ],
    }
    m = mission_from_dict(box)
    d = design(make_plant("attitude"))
    a = simulate(m, d, m.start_state, model="nonlinear", hold_s=2.0)
    b = simulate(m, d, m.start_state, model="linear", hold_s=2.0)
    assert np.degrees(a.peak_tilt_rad) > 8.0
    assert np.max(np.abs(a.x[:, 4] - b.x[:, 4])) < 1e-9
    # the body thrust it was given: the vertical force over cos φ cos θ
    tilt_cos = np.cos(a.x[:, 6]) * np.cos(a.x[:, 8])
    assert_allclose(a.u[:, 0] * tilt_cos, a.u_unclipped[:, 0], rtol=1e-9)
