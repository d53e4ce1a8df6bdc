"""The quadratic drag as a known disturbance (docs/theory.md §7d): the model's drag, the chain's
Francis equations, its rates along the reference, and what the feed-forward does in flight."""

from __future__ import annotations

import dataclasses
import tomllib

import numpy as np
import pytest
from numpy.testing import assert_allclose

from gcs_regulator.theory.design import design
from gcs_regulator.theory.disturbance import DisturbanceObserver, disturbance_model, model_acceleration
from gcs_regulator.theory.known_drag import known_drag
from gcs_regulator.mission.toml_file import mission_from_dict
from gcs_regulator.theory.model import attitude_rhs
from gcs_regulator.theory.plants import make_plant
from gcs_regulator.verdict.simulate import simulate
from gcs_regulator.theory.vehicle import Vehicle

#: a real ArduCopter SITL frame's drag on the model's 1 kg: momentum drag at hover 0.241, and
#: 0.5 ρ areaCd / m = 0.5 × 1.156 / EK3_DRAG_BCOEF 17.2 = 0.0336 (SIM_Frame.cpp, CMAC)
SITL_FRAME = Vehicle(drag_x_n_s_m=0.241, drag_y_n_s_m=0.241, drag_z_n_s_m=0.29, drag_quadratic_n_s2_m2=0.0336)

#: the cmac box's shape at its plan's 2 m/s: 15 m legs in 7.5 s (peak 2.6 m/s)
BOX = """
[mission]
name = "box"
frame = "nwu"
continuity = "c2"
permissible_error_m = 0.01
start_state = [0, 0, 0, 0, 5, 0, 0, 0, 0, 0, 0, 0]
[design]
plant = "attitude"
[[waypoints]]
position_m = [0, 0, 5]
time_s = 0
[[waypoints]]
position_m = [15, 0, 5]
time_s = 7.5
[[waypoints]]
position_m = [15, 10, 6]
time_s = 12.5
[[waypoints]]
position_m = [0, 10, 6]
time_s = 20
[[waypoints]]
position_m = [0, 0, 5]
time_s = 26
"""


def _box(vehicle: Vehicle):
    m = mission_from_dict(tomllib.loads(BOX), vehicle=vehicle)
    return dataclasses.replace(m, vehicle=vehicle)


def test_the_models_quadratic_drag_is_minus_c_over_m_v_abs_v_and_flat_at_hover():
    """The rigid body's accelerations differ from the drag-free vehicle's by exactly −(c/m)|v|v
    per world axis; the linearisation at hover is the drag-free one (complex step)."""
    veh = Vehicle(mass_kg=1.5, drag_quadratic_n_s2_m2=0.05)
    free = veh.replace(drag_quadratic_n_s2_m2=0.0)
    x = np.zeros(12)
    x[[1, 3, 5, 6, 8]] = [2.5, -1.2, 0.4, 0.05, -0.08]
    u = np.array([veh.weight_n, 0.05, -0.08, 0.0])
    a, b = np.empty(12), np.empty(12)
    attitude_rhs(x, u, veh.as_array(), a)
    attitude_rhs(x, u, free.as_array(), b)
    v = x[[1, 3, 5]]
    assert_allclose((a - b)[[1, 3, 5]], -0.05 / 1.5 * np.abs(v) * v, rtol=1e-12)
    assert_allclose(np.delete(a - b, [1, 3, 5]), 0.0, atol=0)
    assert_allclose(make_plant("attitude", veh).A, make_plant("attitude", free).A, atol=1e-12)


@pytest.mark.parametrize("plant", ["attitude", "rotor"])
def test_the_chains_francis_solution_solves_the_augmented_sylvester_equation(plant):
    """L_q from the column recursion equals Γ + K Π of A Π + B Γ + E Q_d = Π S_d, C Π = 0 solved
    at once (Kronecker form), S_d the 3-chain shift per axis."""
    d = design(make_plant(plant, SITL_FRAME))
    dm = disturbance_model(d)
    kd = known_drag(d)
    A, B, C, K = d.plant.A, d.plant.B, d.plant.C, d.K
    n, m = B.shape
    p = C.shape[0]
    nd = 9  # [d, d', d''] of x, y, z, chain-major
    Sd = np.zeros((nd, nd))
    Qd = np.zeros((3, nd))
    for ax in range(3):
        Sd[3 * ax, 3 * ax + 1] = Sd[3 * ax + 1, 3 * ax + 2] = 1.0
        Qd[ax, 3 * ax] = 1.0
    # vec(A Π − Π S_d) + vec(B Γ) = −vec(E Q_d);  vec(C Π) = 0  (column-major vec)
    top = np.hstack([np.kron(np.eye(nd), A) - np.kron(Sd.T, np.eye(n)), np.kron(np.eye(nd), B)])
    bottom = np.hstack([np.kron(np.eye(nd), C), np.zeros((p * nd, m * nd))])
    rhs = np.concatenate([-(dm.E @ Qd).ravel(order="F"), np.zeros(p * nd)])
    sol = np.linalg.lstsq(np.vstack([top, bottom]), rhs, rcond=None)[0]
    Pi = sol[: n * nd].reshape((n, nd), order="F")
    Gamma = sol[n * nd :].reshape((m, nd), order="F")
    Lq = Gamma + K @ Pi
    for k, Lk in enumerate((kd.L0, kd.L1, kd.L2)):
        assert_allclose(Lk, Lq[:, k::3], rtol=1e-7, atol=1e-9)
    assert kd.residual < 1e-8
    assert known_drag(design(make_plant(plant))) is None


def test_the_drags_rates_along_the_reference_are_its_time_derivatives():
    """d′, d″ from the chain's v, a, j equal finite differences of q(v_ref(t)) along the box."""
    m = _box(SITL_FRAME)
    d = design(make_plant("attitude", SITL_FRAME))
    kd = known_drag(d)
    exo = m.exosystem()
    h = 1e-4
    for t in (1.3, 4.0, 9.1, 15.5, 23.2):  # away from the jumps
        w = exo(np.array([t - h, t, t + h]))
        q = np.array([kd.acceleration(np.r_[0, wi[1], 0, wi[5], 0, wi[9], np.zeros(6)]) for wi in w])
        d1, d2 = kd.rates(w[1])
        assert_allclose(d1, (q[2] - q[0]) / (2 * h), rtol=1e-5, atol=1e-9)
        assert_allclose(d2, (q[2] - 2 * q[1] + q[0]) / h**2, rtol=1e-3, atol=1e-6)


def test_the_observer_predicting_with_the_known_drag_sees_none_of_it():
    """A vehicle in steady flight at 2.5 m/s through its own quadratic drag, the tilt that holds
    it against both drags: the observer's residual is 0, where without the drag in its
    prediction it would be the drag itself."""
    d = design(make_plant("attitude", SITL_FRAME))
    dm = disturbance_model(d)
    veh = SITL_FRAME
    v = 2.5
    drag = (veh.drag_x_n_s_m * v + veh.drag_quadratic_n_s2_m2 * v * v) / veh.mass_kg
    theta = np.arctan(drag / veh.gravity_m_s2)  # pitch forward (FLU: +θ accelerates +x)
    thrust = veh.mass_kg * np.hypot(veh.gravity_m_s2, drag)
    x = np.zeros(12)
    x[1], x[8] = v, theta
    u = np.array([thrust, 0.0, theta, 0.0])
    xdot = np.empty(12)
    attitude_rhs(x, u, veh.as_array(), xdot)
    assert abs(xdot[1]) < 1e-12 and abs(xdot[5]) < 1e-12  # it is steady
    obs = DisturbanceObserver(dm, model_acceleration(d))
    for k in range(500):
        xk = x.copy()
        xk[0] = v * k * 0.02
        obs.update(k * 0.02, xk)
        obs.applied(k * 0.02, xk, u)
    # what remains is the linear model's own: g θ for g tan θ (third order) along x, and the
    # thrust above the weight that the tilt spends on holding the drag (second order) along z
    assert abs(obs.d_hat[0]) < 0.005, obs.d_hat
    assert obs.d_hat[2] == pytest.approx(veh.gravity_m_s2 - thrust / veh.mass_kg, abs=1e-7)
    blind = DisturbanceObserver(
        dm, model_acceleration(design(make_plant("attitude", veh.replace(drag_quadratic_n_s2_m2=0.0))))
    )
    for k in range(500):
        xk = x.copy()
        xk[0] = v * k * 0.02
        blind.update(k * 0.02, xk)
        blind.applied(k * 0.02, xk, u)
    assert blind.d_hat[0] == pytest.approx(obs.d_hat[0] - veh.drag_quadratic_n_s2_m2 * v * v, abs=1e-6)


def test_the_feed_forward_flies_a_dragging_vehicle_as_well_as_one_without_drag():
    """The box at 2.6 m/s, nonlinear, 50 Hz with the internal model: the SITL frame's vehicle
    flown by a design that knows its quadratic drag misses its waypoints by about what the same
    vehicle without it does; a design blind to it (the drag left to the observer) by several
    times more.  Measured: 0.9, 3.2, 1.7 mm; 0.9, 2.8, 1.4 mm; 8.4, 24, 20 mm."""

    def worst(truth: Vehicle, known: Vehicle) -> float:
        m = _box(known)
        d = design(make_plant("attitude", known))
        r = simulate(
            m,
            d,
            m.start_state,
            vehicle=truth,
            control_rate_hz=50,
            disturbance_model=disturbance_model(d),
            hold_s=2.0,
        )
        return float(np.max(r.waypoint_errors()[1:]))

    without = SITL_FRAME.replace(drag_quadratic_n_s2_m2=0.0)
    fed = worst(SITL_FRAME, SITL_FRAME)
    none = worst(without, without)
    blind = worst(SITL_FRAME, without.replace(drag_x_n_s_m=0.26, drag_y_n_s_m=0.26))
    print(
        f"\n[known drag] worst waypoint: fed forward {fed * 1e3:.2f} mm, no drag {none * 1e3:.2f} mm, blind {blind * 1e3:.2f} mm"
    )
    assert fed < 1.3 * none + 0.5e-3
    assert blind > 3 * fed


def test_identify_gives_back_the_quadratic_drag_of_a_fast_flight():
    """The box flown by the nonlinear SITL-frame vehicle (50 Hz samples of its state and of the
    setpoints and thrust it was sent): identify's translational fit gives back c = 0.0336 and
    the linear 0.241 on x and y; the same flight below 1.5 m/s (the box at a quarter of its
    speed) leaves the quadratic drag out.  Measured: 0.03353 ± 0.0003, 0.2411 / 0.2411; slow (peak
    0.67 m/s) the linear drag absorbs it, 0.259 / 0.257 — as a real ArduCopter's identification
    manoeuvre gave 0.277 / 0.263 and its cmac box flights 0.029–0.030 with 0.248–0.251."""
    from gcs_regulator.identify.fit import FlightData, fit_translational

    def fitted(scale: float):
        m = _box(SITL_FRAME)
        m = dataclasses.replace(m, times_s=np.asarray(m.times_s) * scale)
        d = design(make_plant("attitude", SITL_FRAME))
        r = simulate(
            m,
            d,
            m.start_state,
            vehicle=SITL_FRAME,
            control_rate_hz=50,
            disturbance_model=disturbance_model(d),
            hold_s=2.0,
            record_every=20,
        )
        euler = r.x[:, [6, 8, 10]]
        rates = r.x[:, [7, 9, 11]]  # the model's Euler rates are its body rates (docs/theory.md §7c)
        data = FlightData(
            r.t_s, euler, rates, r.u[:, 1:], r.u[:, 0] / SITL_FRAME.max_thrust_n, r.x[:, [1, 3, 5]]
        )
        return fit_translational(data, 50.0)

    _, _, drag, _, _, _, _, quadratic = fitted(1.0)
    assert quadratic is not None
    assert quadratic[0] == pytest.approx(0.0336, rel=0.05) and quadratic[1] < 0.1 * quadratic[0]
    assert drag[0] == pytest.approx(0.241, rel=0.03) and drag[1] == pytest.approx(0.241, rel=0.03)
    *_, slow = fitted(4.0)
    assert slow is None


@pytest.mark.network
@pytest.mark.slow
def test_fly_feeds_the_drag_forward_on_the_built_in_vehicle(tmp_path):
    """`fly --sim` of the box, the built-in vehicle given the SITL frame's drag: with the vehicle
    file that says so, every waypoint within ε_s and the log saying it is fed forward; with one
    blind to the quadratic drag (the linear 0.26 a slow identification finds), several times
    worse — the same figures as the simulation above, through MAVLink (measured: 3.9 mm against
    25 mm; 4.4 before the thrust's lift of docs/theory.md §7e)."""
    from gcs_regulator.fly import FlyOptions, fly

    truth = tmp_path / "truth.toml"
    truth.write_text(
        "[vehicle]\ndrag_x_n_s_m = 0.241\ndrag_y_n_s_m = 0.241\ndrag_z_n_s_m = 0.29\ndrag_quadratic_n_s2_m2 = 0.0336\n"
    )
    said = []

    def flown(vehicle: Vehicle, name: str):
        s = fly(
            _box(vehicle),
            FlyOptions(
                sim=True,
                sim_speed=4.0,
                log_path=str(tmp_path / f"{name}.mcap"),
                hover_s=1.0,
                sim_start="air",
                sim_extra=("--vehicle", str(truth)),
            ),
            say=said.append,
        )
        assert s.completed, s.reason
        return max(s.waypoint_errors_m[1:])

    fed = flown(SITL_FRAME, "fed")
    assert any("quadratic drag" in line and "fed forward" in line for line in said), said
    said.clear()
    blind = flown(
        SITL_FRAME.replace(drag_quadratic_n_s2_m2=0.0, drag_x_n_s_m=0.26, drag_y_n_s_m=0.26), "blind"
    )
    assert not any("quadratic drag" in line for line in said)
    print(f"\n[fly known drag] worst waypoint: fed forward {fed * 1e3:.2f} mm, blind {blind * 1e3:.2f} mm")
    assert fed < 0.01 and blind > 3 * fed


def test_identify_of_a_missions_log_leaves_yaw_out_and_says_so():
    """The same fast box as a log (no yaw excitation: a mission seldom turns): identify gives
    back the vehicle's roll/pitch loop (6 / 16 1/s, no delay), its drags and the quadratic one,
    and no yaw gains — with a note, where it used to refuse the whole log.  Measured: 6.00002 /
    16.00008, 0.2411, 0.03353."""
    from gcs_regulator.identify.fit import FlightData, identify

    m = _box(SITL_FRAME)
    d = design(make_plant("attitude", SITL_FRAME))
    r = simulate(
        m,
        d,
        m.start_state,
        vehicle=SITL_FRAME,
        control_rate_hz=50,
        disturbance_model=disturbance_model(d),
        hold_s=2.0,
        record_every=20,
    )
    data = FlightData(
        r.t_s,
        r.x[:, [6, 8, 10]],
        r.x[:, [7, 9, 11]],
        r.u[:, 1:],
        r.u[:, 0] / SITL_FRAME.max_thrust_n,
        r.x[:, [1, 3, 5]],
    )
    res = identify(data)
    assert set(res.axes) == {"roll", "pitch"}
    assert any(n.startswith("yaw not identified") for n in res.notes), res.notes
    f = res.vehicle_fields(SITL_FRAME.mass_kg)
    assert "attitude_p_yaw_1_s" not in f and "rate_p_yaw_1_s" not in f
    assert f["attitude_p_roll_pitch_1_s"] == pytest.approx(SITL_FRAME.attitude_p_roll_pitch_1_s, rel=0.01)
    assert f["rate_p_roll_pitch_1_s"] == pytest.approx(SITL_FRAME.rate_p_roll_pitch_1_s, rel=0.01)
    assert f["loop_delay_s"] < 0.002
    assert f["drag_quadratic_n_s2_m2"] == pytest.approx(SITL_FRAME.drag_quadratic_n_s2_m2, rel=0.05)
    Vehicle().replace(**f)  # a valid vehicle file's table
