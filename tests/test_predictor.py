"""Loop-delay compensation (gcs_regulator.verdict.predictor, docs/theory.md §7c) against independent
computations: an ODE solver for the prediction, and the delay-free sampled loop for the claim
that the delayed loop with the predictor is the delay-free one shifted by τ."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from gcs_regulator.theory.design import flight_design
from gcs_regulator.theory.disturbance import (
    DisturbanceObserver,
    disturbance_input,
    disturbance_model,
    model_acceleration,
)
from gcs_regulator.errors import InputError
from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.verdict.predictor import LoopPredictor
from gcs_regulator.theory.vehicle import Vehicle

from conftest import ROOT

T = 0.02  # the loop's period (50 Hz)
TAU = 0.03  # the loop delay: 1.5 periods, so inputs switch mid-sample


def _design():
    mission = load_mission(str(ROOT / "missions" / "short_hop.toml"))
    return flight_design(mission.vehicle), mission


def test_the_prediction_is_the_plant_carried_over_the_delay_by_the_inputs_already_sent():
    d, _ = _design()
    p = d.plant
    E = disturbance_input(12)
    rng = np.random.default_rng(3)
    pred = LoopPredictor(p.A, p.B, p.u_trim, E, TAU)
    times = np.arange(0.0, 0.2, T)
    inputs = [p.u_trim + rng.normal(0, [0.5, 0.05, 0.05, 0.05]) for _ in times]
    for t, u in zip(times, inputs):
        pred.applied(float(t), u)
    d_hat = np.array([0.2, -0.1, 0.3])
    t_now = times[-1]
    x_now = rng.normal(0, 0.1, 12)

    def acting(s):  # the input computed at t_i acts from t_i + τ
        i = np.searchsorted(times + TAU, s, side="right") - 1
        return inputs[i] - p.u_trim if i >= 0 else np.zeros(4)

    def rhs(s, x):
        return p.A @ x + p.B @ acting(s) + E @ d_hat

    # integrate piecewise between the switching instants, where the input is constant
    edges = np.unique(np.r_[t_now, [s for s in times + TAU if t_now < s < t_now + TAU], t_now + TAU])
    x = x_now
    for a, b in zip(edges[:-1], edges[1:]):
        x = solve_ivp(rhs, (a, b), x, t_eval=[b], rtol=1e-12, atol=1e-14, method="DOP853").y[
            :, -1
        ]  # the input is constant on (a, b)
    got = pred.predict(float(t_now), x_now, d_hat)
    assert np.max(np.abs(got - x)) < 1e-9 * max(1.0, np.max(np.abs(x)))
    # and it is not the measured state itself: the delay matters at this size
    assert np.max(np.abs(got - x_now)) > 1e-3


def _carry(p, x, v, h):
    """The linear plant over h with the input deviation v held (exact)."""
    M = np.zeros((16, 16))
    M[:12, :12], M[:12, 12:] = p.A, p.B
    F = sla.expm(M * h)
    return F[:12, :12] @ x + F[:12, 12:] @ v


def _delayed_loop(d, exo, x0, n, tau, predictor):
    """The sampled loop (period T, measurements at t_i = i T) on the linear plant with a pure
    input delay τ, simulated exactly between the instants where inputs start acting; returns
    the states at t_i + τ (i = 0 … n − 2)."""
    p = d.plant
    starts, devs = [-np.inf], [np.zeros(4)]  # when each input starts acting, and its deviation
    x, t = np.array(x0, float), 0.0
    at_start = {}
    for i in range(n):
        t_i = i * T
        if predictor is not None:
            u = d.control(predictor.predict(t_i, x), exo(np.array([t_i + tau]))[0])
            predictor.applied(t_i, u)
        else:
            u = d.control(x, exo(np.array([t_i]))[0])
        starts.append(t_i + tau)
        devs.append(u - p.u_trim)
        while t < t_i + T - 1e-12:  # to t_{i+1}, switching the input where the next one starts acting
            k = int(np.searchsorted(starts, t + 1e-12, side="right") - 1)
            b = min(t_i + T, starts[k + 1] if k + 1 < len(starts) else np.inf)
            x = _carry(p, x, devs[k], b - t)
            t = b
            if k + 1 < len(starts) and abs(t - starts[k + 1]) < 1e-12:
                at_start[k] = x.copy()  # input k (0-based) starts acting now: t = t_k + τ
    return np.array([at_start[k] for k in range(n - 1)])


@pytest.mark.parametrize("tau", [TAU, 2 * T])
def test_with_the_predictor_the_delayed_loop_is_the_delay_free_loop_shifted_by_the_delay(tau):
    d, mission = _design()
    exo = mission.exosystem()
    p = d.plant
    x0 = np.zeros(12)
    x0[[0, 2, 4]] = np.asarray(mission.waypoints_m[0]) + [0.4, -0.3, 0.2]
    n = 250  # 5 s
    xs = _delayed_loop(d, exo, x0, n, tau, LoopPredictor.for_design(d, tau))  # x(t_i + τ)
    # the delay-free sampled loop on the grid s_i = t_i + τ, from the delayed loop's x(τ)
    z, worst = xs[0].copy(), 0.0
    for i in range(n - 2):
        z = _carry(p, z, d.control(z, exo(np.array([i * T + tau]))[0]) - p.u_trim, T)
        worst = max(worst, float(np.max(np.abs(z - xs[i + 1]))))
    assert worst < 1e-9

    # ... which regulates: the output error falls a hundredfold in 5 s
    def err(i):
        return np.linalg.norm(xs[i][[0, 2, 4]] - exo(np.array([i * T + tau]))[0][[0, 4, 8]])

    assert err(n - 2) < 0.01 * err(0)
    # without the predictor the same delay leaves another (worse-damped) loop: this comparison can fail
    naive = _delayed_loop(d, exo, x0, n, tau, None)
    assert float(np.max(np.abs(naive - xs))) > 1e-3


def test_the_observer_sees_the_input_that_acted_not_the_one_sent():
    d, _ = _design()
    dm = disturbance_model(d)
    p = d.plant
    pred = LoopPredictor.for_design(d, TAU)
    obs = DisturbanceObserver(dm, model_acceleration(d), held_input=pred.mean_input)
    plain = DisturbanceObserver(dm, model_acceleration(d))
    rng = np.random.default_rng(5)
    x = np.zeros(12)
    acting = np.zeros(4)
    queue = []
    h = T / 10
    for i in range(200):
        t = i * T
        obs.update(t, x)
        plain.update(t, x)
        u = p.u_trim + rng.normal(0, [0.3, 0.03, 0.03, 0.0])
        obs.applied(t, x, u)
        plain.applied(t, x, u)
        pred.applied(t, u)
        queue.append((t + TAU, u - p.u_trim))
        for k in range(10):  # the true plant: no disturbance, the input delayed by τ
            s = t + (k + 0.5) * h
            while queue and queue[0][0] <= s:
                acting = queue.pop(0)[1]
            x = _carry(p, x, acting, h)
    # no disturbance acts: the observer told the acting input stays near 0, the plain one does not
    assert np.max(np.abs(obs.d_hat)) < 0.2 * np.max(np.abs(plain.d_hat))


def test_a_vehicle_file_takes_the_loop_delay_and_refuses_nonsense():
    assert Vehicle().loop_delay_s == 0.0
    assert Vehicle(loop_delay_s=0.03).loop_delay_s == 0.03
    for bad in (-0.01, 2.0, float("nan")):
        with pytest.raises(InputError, match="loop_delay_s"):
            Vehicle(loop_delay_s=bad)
    with pytest.raises(ValueError):
        LoopPredictor(np.zeros((2, 2)), np.zeros((2, 1)), np.zeros(1), np.zeros((2, 3)), 0.0)


@pytest.mark.network
@pytest.mark.slow
def test_on_a_vehicle_with_a_loop_delay_the_prediction_restores_the_tracking(tmp_path):
    """The built-in vehicle behind a 20 ms one-way link: short_hop flown with the paper's loop
    and with the prediction over the loop delay `identify` measures there (2 × 20 ms + ~12 ms:
    at 15 ms one-way it found 42 ms, VAF 0.998).  Both complete; the prediction cuts the
    waypoint errors (measured with 41 ms: 2.4 / 3.0 mm → 0.6 / 0.5 mm) — the comparison fails
    if the predictor does nothing."""
    from gcs_regulator.fly import FlyOptions, fly

    mission = load_mission(str(ROOT / "missions" / "short_hop.toml"))
    out = {}
    for name, delay_ms in (("plain", 0.0), ("predicted", 52.0)):
        s = fly(
            mission,
            FlyOptions(
                sim=True,
                sim_speed=2.0,
                sim_delay_ms=20.0,
                quiet=True,
                hover_s=1.0,
                loop_delay_ms=delay_ms,
                log_path=str(tmp_path / f"{name}.mcap"),
            ),
        )
        assert s.completed, (name, s.reason)
        assert s.loop_delay_s == pytest.approx(delay_ms / 1000.0)
        out[name] = max(s.waypoint_errors_m[1:])  # after the lead-in's own first waypoint
    assert out["predicted"] < 0.5 * out["plain"], out
    assert out["predicted"] < mission.permissible_error_m


def test_the_check_says_what_loop_delay_its_times_assume(capsys):
    """`check --vehicle FILE` with a loop delay: the JSON carries it, the text says the loop as
    flown predicts over it; without one the key is 0."""
    from gcs_regulator.cli import main
    import json

    hop = str(ROOT / "missions" / "short_hop.toml")
    ardu = str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml")
    assert main(["check", hop, "--vehicle", ardu, "--json"]) in (0, 1)  # (its floors may refuse 2 cm)
    assert json.loads(capsys.readouterr().out)["loop_delay_s"] == 0.03  # the file's value
    main(["check", hop, "--vehicle", ardu])
    assert "delay 30.0 ms predicted over" in capsys.readouterr().out
    assert main(["check", hop, "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["loop_delay_s"] == 0.0
    assert main(["check", hop]) == 0
    assert "delay 0.0 ms" in capsys.readouterr().out
