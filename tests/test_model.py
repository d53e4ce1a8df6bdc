import numpy as np
import pytest
from numpy.testing import assert_allclose

from gcs_regulator.theory import model
from gcs_regulator.errors import InputError
from gcs_regulator.theory.plants import attitude_plant, rotor_plant
from gcs_regulator.theory.vehicle import Vehicle, vehicle_from_table


def test_hover_trim_is_computed():
    v = Vehicle()
    assert v.hover_rotor_speed_rad_s == pytest.approx(212.7183, abs=5e-5)
    # independent: m g = 4 b u0^2
    assert 4 * 54.2e-6 * v.hover_rotor_speed_rad_s**2 == pytest.approx(9.81)


def test_rotor_linearisation_entry_by_entry():
    """A, B at hover equal the corrected matrices of docs/theory.md §2, every entry."""
    p = rotor_plant()
    A = np.zeros((12, 12))
    for i in (0, 2, 4, 6, 8, 10):
        A[i, i + 1] = 1.0
    A[1, 8] = 9.81
    A[3, 6] = -9.81  # the paper prints +9.81
    B = np.zeros((12, 4))
    u0 = 212.7183054905593
    B[5] = 2 * 54.2e-6 * u0 / 1.0 * np.array([1, 1, 1, 1])
    B[7] = 2 * 54.2e-6 * u0 * 0.24 / 8.1e-3 * np.array([-1, -1, 1, 1])
    B[9] = 2 * 54.2e-6 * u0 * 0.24 / 8.1e-3 * np.array([-1, 1, 1, -1])
    B[11] = 2 * 1.1e-6 * u0 / 14.2e-3 * np.array([1, -1, 1, -1])
    assert_allclose(p.A, A, atol=1e-12)
    assert_allclose(p.B, B, rtol=1e-12, atol=1e-15)
    # the printed 4-digit magnitudes
    assert_allclose(np.abs(p.B[[5, 7, 9, 11], 0]), [0.0231, 0.6832, 0.6832, 0.0330], atol=6e-5)


def test_complex_step_matches_central_differences_off_trim():
    rng = np.random.default_rng(1)
    v = Vehicle()
    x = rng.normal(scale=0.3, size=12)
    u = np.full(4, 230.0) + rng.normal(scale=5, size=4)
    A, B = model.jacobians(model.rotor_rhs, x, u, v.as_array(), 4)
    h = 1e-6
    for k in range(12):
        e = np.zeros(12)
        e[k] = h
        fd = (model.rotor_dynamics(x + e, u, v) - model.rotor_dynamics(x - e, u, v)) / (2 * h)
        assert_allclose(A[:, k], fd, rtol=1e-5, atol=1e-6)
    for k in range(4):
        e = np.zeros(4)
        e[k] = h
        fd = (model.rotor_dynamics(x, u + e, v) - model.rotor_dynamics(x, u - e, v)) / (2 * h)
        assert_allclose(B[:, k], fd, rtol=1e-5, atol=1e-7)


def test_batch_equals_single():
    rng = np.random.default_rng(2)
    v = Vehicle()
    xs = rng.normal(size=(7, 12))
    us = 200 + rng.normal(scale=10, size=(7, 4))
    batch = model.rotor_dynamics(xs, us, v)
    for i in range(7):
        assert_allclose(batch[i], model.rotor_dynamics(xs[i], us[i], v), rtol=1e-14)
    vs = np.c_[np.full(7, 10.0), rng.normal(scale=0.2, size=(7, 3))]
    batch = model.attitude_dynamics(xs, vs, v)
    for i in range(7):
        assert_allclose(batch[i], model.attitude_dynamics(xs[i], vs[i], v), rtol=1e-14)


def test_unmix_inverts_mix_and_reports_saturation():
    v = Vehicle()
    u = np.array([200.0, 230.0, 210.0, 190.0])
    thrust, torques, _ = model.mix_outputs(u, v)
    back, sat = model.rotor_speeds_for(thrust, torques, v)
    assert_allclose(back, u, rtol=1e-12)
    assert sat == 0
    back, sat = model.rotor_speeds_for(400.0, np.zeros(3), v)  # more than 4 b limit^2
    assert sat == 4
    assert_allclose(back, v.rotor_limit_rad_s)
    back, sat = model.rotor_speeds_for(1.0, np.array([0.5, 0.0, 0.0]), v)
    assert sat == 2 and np.min(back) == 0.0


def test_attitude_plant_linearisation():
    """Independent: inner loop φ̈ = kr (ka (φsp − φ) − φ̇) gives A(8,7) = −kr ka, A(8,8) = −kr."""
    v = Vehicle()
    p = attitude_plant(v)
    ka, kr = v.attitude_p_roll_pitch_1_s, v.rate_p_roll_pitch_1_s
    assert p.A[7, 6] == pytest.approx(-kr * ka)
    assert p.A[7, 7] == pytest.approx(-kr)
    assert p.A[9, 8] == pytest.approx(-kr * ka)
    assert p.A[11, 10] == pytest.approx(-v.rate_p_yaw_1_s * v.attitude_p_yaw_1_s)
    assert p.B[5, 0] == pytest.approx(1 / v.mass_kg)
    assert p.B[7, 1] == pytest.approx(kr * ka)
    assert p.A[3, 6] == pytest.approx(-9.81) and p.A[1, 8] == pytest.approx(9.81)
    # trim is an equilibrium
    assert_allclose(p.f(np.zeros(12), p.u_trim), 0.0, atol=1e-12)


def test_positive_roll_moves_west_negative():
    """φ > 0 (FLU roll) tilts thrust to the right: the vehicle accelerates to −y (east)."""
    v = Vehicle()
    x = np.zeros(12)
    x[6] = 0.1
    xd = model.rotor_dynamics(x, np.full(4, v.hover_rotor_speed_rad_s), v)
    assert xd[3] < 0


def test_tilt_limit_clips_attitude_setpoint():
    v = Vehicle()
    x = np.zeros(12)
    big = model.attitude_dynamics(x, [9.81, 1.2, 0.0, 0.0], v)
    at_limit = model.attitude_dynamics(x, [9.81, v.tilt_limit_rad, 0.0, 0.0], v)
    assert_allclose(big, at_limit, rtol=1e-12)


@pytest.mark.parametrize(
    "table,msg",
    [
        ({"mass_kg": 0}, "mass_kg"),
        ({"mass_kg": float("nan")}, "mass_kg"),
        ({"mass": 1.0}, "unknown key 'mass'"),
        ({"inertia_xx_kg_m2": "x"}, "inertia_xx_kg_m2"),
        ({"rotor_limit_rad_s": 100.0}, "cannot lift"),
    ],
)
def test_vehicle_table_errors_name_the_key(table, msg):
    with pytest.raises(InputError, match=msg):
        vehicle_from_table(table)


@pytest.mark.parametrize("plant", ["rotor", "attitude"])
def test_linear_drag_enters_the_velocity_rows(plant):
    """ẍ = … − (k/m) ẋ per axis: A(2,2), A(4,4), A(6,6) = −k_i/m, nothing else changes;
    k = 0 (the default) is the paper's model."""
    from gcs_regulator.theory.plants import make_plant

    v = Vehicle(mass_kg=1.7, drag_x_n_s_m=0.5, drag_y_n_s_m=1.0, drag_z_n_s_m=2.0)
    A = make_plant(plant, v).A
    A0 = make_plant(plant, v.replace(drag_x_n_s_m=0.0, drag_y_n_s_m=0.0, drag_z_n_s_m=0.0)).A
    D = A - A0
    expected = np.zeros((12, 12))
    expected[1, 1], expected[3, 3], expected[5, 5] = -0.5 / 1.7, -1.0 / 1.7, -2.0 / 1.7
    assert_allclose(D, expected, atol=1e-12)
    with pytest.raises(ValueError, match="drag_x_n_s_m: must be >= 0"):
        Vehicle(drag_x_n_s_m=-1.0)


def test_the_lifted_thrust_gives_the_vertical_force_the_design_commands():
    """At any attitude within the tilt limit, the body thrust F · lift_factor makes the rigid
    body's vertical acceleration F/m − g exactly (docs/theory.md §7e); beyond the limit the
    factor stays the limit's, 1/cos 45° for the default vehicle."""
    v = Vehicle(mass_kg=1.3)
    p = v.as_array()
    rng = np.random.default_rng(3)
    for phi, theta in rng.uniform(-0.5, 0.5, size=(20, 2)):
        if np.arccos(np.cos(phi) * np.cos(theta)) >= v.tilt_limit_rad:
            continue
        x = np.zeros(12)
        x[6], x[8], x[10] = phi, theta, rng.uniform(-3, 3)
        F = rng.uniform(8.0, 16.0)
        out = np.empty(12)
        model.rigid_body(x, F * model.lift_factor(x, p), 0.0, 0.0, 0.0, 0.0, p, out)
        assert out[5] == pytest.approx(F / v.mass_kg - v.gravity_m_s2, abs=1e-12)
    x = np.zeros(12)
    x[6] = 1.2  # 69° of roll
    assert model.lift_factor(x, p) == pytest.approx(1.0 / np.cos(v.tilt_limit_rad), rel=1e-12)
