import json

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings, strategies as st

from conftest import PAPER_MISSION, ROOT, X01
from gcs_regulator.verdict.check import run_check
from gcs_regulator.cli import main
from gcs_regulator.theory.design import design
from gcs_regulator.mission.toml_file import load_mission, mission_from_dict
from gcs_regulator.theory.plants import make_plant
from gcs_regulator.verdict.retime import confirm_nonlinear, retime, with_durations
from gcs_regulator.verdict.simulate import simulate


@pytest.fixture(scope="module")
def att():
    return design(make_plant("attitude"))


def _passes_everything(m, d, start):
    rep = run_check(m, d, start)
    assert (
        rep.feasible or confirm_nonlinear(rep).feasible
    )  # a setpoint beyond the tilt limit: the nonlinear verdict
    r = simulate(m, d, start, dt=1e-3, control_rate_hz=50.0)
    assert not r.diverged
    assert np.all(r.waypoint_errors() < m.permissible_error_m), r.waypoint_errors()
    return rep


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_paper_mission_retimed_from_x01(tmp_path, capsys):
    out = tmp_path / "plan.toml"
    assert main(["plan", PAPER_MISSION, "-o", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["feasible"] and res["total_new_s"] < 120.0
    with capsys.disabled():
        print(
            f"\n[plan] paper mission from x01: {res['total_old_s']:.1f} s -> {res['total_new_s']:.2f} s, durations {np.round(res['durations_new_s'], 2).tolist()}"
        )
    assert (
        main(["check", str(out), "--nonlinear"]) == 0
    )  # the written file passes check (its first setpoint is clipped)
    m = load_mission(str(out))
    assert np.allclose(m.start_state, X01)
    assert np.allclose(np.diff(m.times_s), res["durations_new_s"], atol=1e-9)
    _passes_everything(m, design(make_plant("attitude")), X01)
    text = out.read_text()
    assert text.startswith("# Retimed by `gcs-regulator plan`")
    # the given construction points stay where they are
    assert "p1_m = [1.0, 2.0, 2.0]" in text and "p2_m = [10.0, -10.0, 10.0]" in text


def test_lead_in_collapses_first_dwell(att, tmp_path, capsys):
    out = tmp_path / "lead.toml"
    assert main(["plan", PAPER_MISSION, "--lead-in", "-o", str(out), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    original = run_check(load_mission(PAPER_MISSION), att, X01)
    assert original.segments[0].dwell_time_exact_s > 5.0
    assert res["dwell_exact_s"][0] < 1.0
    assert res["total_new_s"] < 120.0
    m = load_mission(str(out))
    assert m.n_segments == 5 and not m.closed
    assert np.allclose(m.waypoints_m[0], X01[[0, 2, 4]])
    rep = _passes_everything(m, att, X01)
    assert rep.segments[0].initial_error_norm < 1e-9  # position and velocity matched at the start
    with capsys.disabled():
        print(
            f"\n[plan --lead-in] first dwell {res['dwell_exact_s'][0]:.3f} s (was {original.segments[0].dwell_time_exact_s:.3f} s), "
            f"lead-in {res['lead_in_s']:.2f} s, total {res['total_new_s']:.2f} s"
        )


def test_infeasible_verdict_not_a_hang(capsys):
    assert main(["plan", str(ROOT / "missions" / "tight_sprint.toml")]) == 1
    out = capsys.readouterr().out
    assert "INFEASIBLE" in out and "tilt" in out


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
@settings(max_examples=4, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.integers(0, 100_000))
def test_property_random_missions(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(2, 4))
    wp = np.cumsum(rng.uniform(-6, 6, size=(n + 1, 3)), axis=0)
    times = np.cumsum(np.r_[0, rng.uniform(10, 20, size=n)])
    doc = {
        "mission": {
            "continuity": "c2",
            "permissible_error_m": 0.02,
            "origin_m": [0.0, 0.0, 30.0],
        },  # clear of the ground
        "waypoints": [{"position_m": [float(v) for v in p], "time_s": float(t)} for p, t in zip(wp, times)],
    }
    m = mission_from_dict(doc)
    d = design(make_plant("attitude"))
    start = m.start_or_first_waypoint()
    start[[0, 2, 4]] += rng.normal(scale=1.0, size=3)
    r = retime(m, d, start)
    if not r.feasible:
        assert r.reason
        return
    _passes_everything(r.mission, d, start)
    uniform_total = r.uniform_scale * float(np.sum(np.diff(m.times_s)))
    assert r.total_new_s <= uniform_total + 1e-9
    # and the uniform scaling it compares with does pass the check
    assert confirm_nonlinear(
        run_check(with_durations(m, np.diff(m.times_s) * r.uniform_scale), d, start)
    ).feasible


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_lead_in_with_the_papers_gain(capsys):
    """With the paper's K the first dwell is 8.85 s from x01; the lead-in brings it below 1 s."""
    d = design(make_plant("rotor"), "paper")
    m = load_mission(PAPER_MISSION)
    assert run_check(m, d, X01).segments[0].dwell_time_exact_s > 8.8
    r = retime(m, d, X01, lead_in=True)
    assert r.feasible and r.dwell_exact_s[0] < 1.0 and r.total_new_s < 120.0
    _passes_everything(r.mission, d, X01)
    with capsys.disabled():
        print(
            f"\n[plan --lead-in, paper K] first dwell {r.dwell_exact_s[0]:.3f} s, lead-in {r.lead_in_s:.2f} s, total {r.total_new_s:.2f} s"
        )
