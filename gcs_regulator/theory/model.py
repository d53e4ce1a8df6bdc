"""The quadrotor: rotor mix, nonlinear rigid body (eq. (4)–(5)) and the onboard attitude loop.

Layout: every kernel takes the state *first-axis* (``x[0] .. x[11]``), so the same source
runs on one state ``(12,)``, on a batch ``(12, N)``, on complex numbers (complex-step
linearisation) and compiled by numba (:mod:`gcs_regulator.theory.kernels`).  The parameters are
``Vehicle.as_array()`` and are indexed by the constants below.

State (paper's x1..x12, model frame north-west-up, body front-left-up):
``[x, ẋ, y, ẏ, z, ż, φ, φ̇, θ, θ̇, ψ, ψ̇]``.
"""

from __future__ import annotations

import math

import numpy as np

from .vehicle import PARAM_INDEX, Vehicle

_B = PARAM_INDEX["thrust_coefficient_n_s2"]
_D = PARAM_INDEX["drag_coefficient_n_m_s2"]
_L = PARAM_INDEX["arm_length_m"]
_M = PARAM_INDEX["mass_kg"]
_G = PARAM_INDEX["gravity_m_s2"]
_JTP = PARAM_INDEX["rotor_inertia_kg_m2"]
_IXX = PARAM_INDEX["inertia_xx_kg_m2"]
_IYY = PARAM_INDEX["inertia_yy_kg_m2"]
_IZZ = PARAM_INDEX["inertia_zz_kg_m2"]
_ULIM = PARAM_INDEX["rotor_limit_rad_s"]
_DX = PARAM_INDEX["drag_x_n_s_m"]
_DY = PARAM_INDEX["drag_y_n_s_m"]
_DZ = PARAM_INDEX["drag_z_n_s_m"]
_DQ = PARAM_INDEX["drag_quadratic_n_s2_m2"]
_KA_RP = PARAM_INDEX["attitude_p_roll_pitch_1_s"]
_KR_RP = PARAM_INDEX["rate_p_roll_pitch_1_s"]
_KA_Y = PARAM_INDEX["attitude_p_yaw_1_s"]
_KR_Y = PARAM_INDEX["rate_p_yaw_1_s"]
_TILT = PARAM_INDEX["tilt_limit_rad"]

STATE_NAMES = ("x", "vx", "y", "vy", "z", "vz", "roll", "roll_rate", "pitch", "pitch_rate", "yaw", "yaw_rate")
ROTOR_INPUTS = ("u1_rad_s", "u2_rad_s", "u3_rad_s", "u4_rad_s")
ATTITUDE_INPUTS = ("thrust_n", "roll_sp_rad", "pitch_sp_rad", "yaw_sp_rad")


def mix(u, p):
    """Rotor speeds → (β1, l β2, l β3, β4, Ω), eq. (5).

    Returns the collective thrust β1 (N), the body torques about x, y, z (N m: the arm
    length multiplies β2, β3; the yaw torque is β4 itself, docs/theory.md §9) and the net
    rotor speed Ω = u1 − u2 + u3 − u4 (rad/s) of the gyroscopic terms.
    """
    b = p[_B]
    d = p[_D]
    l = p[_L]
    s1 = u[0] * u[0]
    s2 = u[1] * u[1]
    s3 = u[2] * u[2]
    s4 = u[3] * u[3]
    thrust = b * (s1 + s2 + s3 + s4)
    tau_x = l * b * (s4 + s3 - s1 - s2)
    tau_y = l * b * (s2 + s3 - s1 - s4)
    tau_z = d * (s1 + s3 - s2 - s4)
    omega = u[0] - u[1] + u[2] - u[3]
    return thrust, tau_x, tau_y, tau_z, omega


def unmix(thrust, tau_x, tau_y, tau_z, p):
    """Desired thrust (N) and torques (N m) → rotor speeds (rad/s), clipped to [0, limit].

    Inverse of :func:`mix` on the squared speeds; each squared speed is clipped to
    ``[0, limit²]`` before the square root.  Returns ``(u, saturated)`` where ``u`` stacks
    the four speeds on the first axis and ``saturated`` counts the clipped rotors.
    Complex-step safe: the clip moves only the real part.
    """
    b = p[_B]
    d = p[_D]
    l = p[_L]
    lim2 = p[_ULIM] * p[_ULIM]
    t = thrust / (4.0 * b)
    rx = tau_x / (4.0 * l * b)
    ry = tau_y / (4.0 * l * b)
    rz = tau_z / (4.0 * d)
    s1 = t - rx - ry + rz
    s2 = t - rx + ry - rz
    s3 = t + rx + ry + rz
    s4 = t + rx - ry - rz
    c1 = np.minimum(np.maximum(s1.real, 0.0), lim2)
    c2 = np.minimum(np.maximum(s2.real, 0.0), lim2)
    c3 = np.minimum(np.maximum(s3.real, 0.0), lim2)
    c4 = np.minimum(np.maximum(s4.real, 0.0), lim2)
    saturated = (c1 != s1.real) * 1 + (c2 != s2.real) * 1 + (c3 != s3.real) * 1 + (c4 != s4.real) * 1
    # shift the real part only, so the complex-step derivative of an inactive clip is exact
    s1 = s1 - (s1.real - c1)
    s2 = s2 - (s2.real - c2)
    s3 = s3 - (s3.real - c3)
    s4 = s4 - (s4.real - c4)
    return (np.sqrt(s1), np.sqrt(s2), np.sqrt(s3), np.sqrt(s4)), saturated


def quadratic_drag(x, p):
    """The quadratic drag's accelerations (m/s²) on the world velocities, −(c/m) |v_i| v_i.

    |v| is written √(v²) so that the complex step differentiates it (its derivative is 0 at
    hover: the linearisation never sees this drag)."""
    q = p[_DQ] / p[_M]
    return (
        -q * np.sqrt(x[1] * x[1]) * x[1],
        -q * np.sqrt(x[3] * x[3]) * x[3],
        -q * np.sqrt(x[5] * x[5]) * x[5],
    )


def quadratic_drag_rates(c_per_kg, v, a, j):
    """d′, d″ of one axis's quadratic drag −(c/m)|v| v along a path of velocity ``v``,
    acceleration ``a`` and jerk ``j`` (scalars or arrays): −2 (c/m)|v| a and
    −2 (c/m)(sgn(v) a² + |v| j) (docs/theory.md §7d)."""
    s = np.sqrt(v * v)
    return -2.0 * c_per_kg * s * a, -2.0 * c_per_kg * (np.sign(v) * a * a + s * j)


def rigid_body(x, thrust, tau_x, tau_y, tau_z, omega, p, out):
    """Right-hand side of eq. (4) for given thrust (N), torques (N m) and Ω (rad/s).

    Writes ẋ into ``out`` (same shape as ``x``) and returns it.  The roll/pitch equations
    are the paper's, gyroscopic sign included; the yaw torque enters without arm length.
    A linear drag −(k_i/m) v_i and a quadratic one (:func:`quadratic_drag`) on each world
    velocity (default 0: the paper's model).
    """
    m = p[_M]
    g = p[_G]
    jtp = p[_JTP]
    ixx = p[_IXX]
    iyy = p[_IYY]
    izz = p[_IZZ]
    sphi = np.sin(x[6])
    cphi = np.cos(x[6])
    sth = np.sin(x[8])
    cth = np.cos(x[8])
    spsi = np.sin(x[10])
    cpsi = np.cos(x[10])
    a = thrust / m
    qx, qy, qz = quadratic_drag(x, p)
    out[0] = x[1]
    out[1] = (spsi * sphi + cpsi * sth * cphi) * a - p[_DX] / m * x[1] + qx
    out[2] = x[3]
    out[3] = (-cpsi * sphi + spsi * sth * cphi) * a - p[_DY] / m * x[3] + qy
    out[4] = x[5]
    out[5] = -g + cth * cphi * a - p[_DZ] / m * x[5] + qz
    out[6] = x[7]
    out[7] = x[9] * x[11] * (iyy - izz) / ixx - jtp / ixx * x[9] * omega + tau_x / ixx
    out[8] = x[9]
    out[9] = x[7] * x[11] * (izz - ixx) / iyy - jtp / iyy * x[7] * omega + tau_y / iyy
    out[10] = x[11]
    out[11] = x[7] * x[9] * (ixx - iyy) / izz + tau_z / izz
    return out


def rotor_rhs(x, u, p, out):
    """The ``rotor`` plant: eq. (4)–(5) with the rotor speeds ``u`` (rad/s) as inputs."""
    thrust, tau_x, tau_y, tau_z, omega = mix(u, p)
    return rigid_body(x, thrust, tau_x, tau_y, tau_z, omega, p, out)


def wrap_angle(e):
    """Wrap an angle (rad) to [−π, π); complex-step safe (shifts the real part only)."""
    return e - 2.0 * math.pi * np.floor(e.real / (2.0 * math.pi) + 0.5)


def attitude_torques(x, v, p):
    """The onboard attitude controller: setpoints → desired thrust (N) and torques (N m).

    ``v = [thrust_n, roll_sp, pitch_sp, yaw_sp]`` in the model frame (FLU Euler angles,
    rad).  The roll/pitch setpoint is scaled back to the tilt limit (ArduPilot's
    ANGLE_MAX, PX4's MPC_TILTMAX_AIR); angle error × attitude P → body-rate setpoint;
    rate error × rate P × inertia → torque.
    """
    return attitude_torques_ff(x, v, 0.0, 0.0, 0.0, 1.0, p)


def attitude_torques_ff(x, v, ff_p, ff_q, ff_r, attitude_on, p):
    """:func:`attitude_torques` with body-rate feed-forward (rad/s, FLU) added to the rate
    setpoint; ``attitude_on = 0`` drops the angle loop (a pure body-rate command, as
    SET_ATTITUDE_TARGET with ATTITUDE_IGNORE asks)."""
    phi_sp = v[1]
    th_sp = v[2]
    tilt = np.sqrt(phi_sp.real * phi_sp.real + th_sp.real * th_sp.real)
    scale = np.minimum(1.0, p[_TILT] / np.maximum(tilt, 1e-12))
    phi_sp = phi_sp * scale
    th_sp = th_sp * scale
    p_sp = attitude_on * p[_KA_RP] * (phi_sp - x[6]) + ff_p
    q_sp = attitude_on * p[_KA_RP] * (th_sp - x[8]) + ff_q
    r_sp = attitude_on * p[_KA_Y] * wrap_angle(v[3] - x[10]) + ff_r
    tau_x = p[_IXX] * p[_KR_RP] * (p_sp - x[7])
    tau_y = p[_IYY] * p[_KR_RP] * (q_sp - x[9])
    tau_z = p[_IZZ] * p[_KR_Y] * (r_sp - x[11])
    return v[0], tau_x, tau_y, tau_z


def attitude_rhs(x, v, p, out):
    """The ``attitude`` plant: rigid body + onboard attitude controller + clipped rotor mix.

    This is the code the built-in vehicle runs; its linearisation is the design model.
    """
    return attitude_rhs_ff(x, v, 0.0, 0.0, 0.0, 1.0, p, out)


def attitude_rhs_ff(x, v, ff_p, ff_q, ff_r, attitude_on, p, out):
    """:func:`attitude_rhs` with body-rate feed-forward (see :func:`attitude_torques_ff`)."""
    thrust, tau_x, tau_y, tau_z = attitude_torques_ff(x, v, ff_p, ff_q, ff_r, attitude_on, p)
    u, _ = unmix(thrust, tau_x, tau_y, tau_z, p)
    thrust, tau_x, tau_y, tau_z, omega = mix(u, p)
    return rigid_body(x, thrust, tau_x, tau_y, tau_z, omega, p, out)


def lift_factor(x, p):
    """1 / (cos φ cos θ), the cosine floored at the tilt limit's: what the body thrust must be
    times the vertical force the linear design commands (its B has the thrust vertical) for the
    vertical component to be that force at x's attitude (docs/theory.md §7e)."""
    c = np.cos(x[6]) * np.cos(x[8])
    return 1.0 / np.maximum(c, np.cos(p[_TILT]))


def tilt_angle(x):
    """Tilt of the body z axis from vertical (rad): arccos(cos φ cos θ)."""
    return np.arccos(np.clip(np.cos(x[6]) * np.cos(x[8]), -1.0, 1.0))


# ---- array-friendly public wrappers (batch on the *last* axis is the user convention) ----


def _state_first(a, n: int, name: str) -> np.ndarray:
    a = np.asarray(a)
    if a.shape[-1] != n:
        raise ValueError(f"{name} has {a.shape[-1]} entries on its last axis; expected {n}")
    return np.moveaxis(a, -1, 0)


def _batched(rhs, x, u, vehicle: Vehicle) -> np.ndarray:
    """``rhs`` on states ``x`` (..., 12) and inputs ``u`` (..., 4), broadcast, → ẋ (..., 12)."""
    xs = _state_first(x, 12, "x")
    us = _state_first(u, 4, "u")
    out = np.empty(np.broadcast_shapes(xs.shape, (12,) + us.shape[1:]), dtype=np.result_type(xs, us, float))
    rhs(xs, us, vehicle.as_array(), out)
    return np.moveaxis(out, 0, -1)


def rotor_dynamics(x, u, vehicle: Vehicle) -> np.ndarray:
    """ẋ = f(x, u) of eq. (4)–(5); ``x`` (..., 12), ``u`` rotor speeds (..., 4) rad/s."""
    return _batched(rotor_rhs, x, u, vehicle)


def attitude_dynamics(x, v, vehicle: Vehicle) -> np.ndarray:
    """ẋ of the attitude plant; ``v = [thrust_n, roll_sp, pitch_sp, yaw_sp]`` (..., 4)."""
    return _batched(attitude_rhs, x, v, vehicle)


def rotor_speeds_for(thrust_n, torques_n_m, vehicle: Vehicle):
    """Inverse mix: desired collective thrust (N) and torques (N m, (..., 3)) → rotor speeds.

    Returns ``(u, saturated)``: ``u`` (..., 4) in rad/s clipped to [0, limit], and the
    number of rotors that had to be clipped (..., ) — 0 means the demand was met.
    """
    tq = _state_first(torques_n_m, 3, "torques")
    u, sat = unmix(np.asarray(thrust_n, dtype=float), tq[0], tq[1], tq[2], vehicle.as_array())
    return np.moveaxis(np.array(u), 0, -1), np.asarray(sat)


def mix_outputs(u, vehicle: Vehicle):
    """Rotor speeds (..., 4) → ``(thrust_n, torques_n_m (..., 3), omega_rad_s)``."""
    us = _state_first(u, 4, "u")
    thrust, tx, ty, tz, om = mix(us, vehicle.as_array())
    return thrust, np.moveaxis(np.array([tx, ty, tz]), 0, -1), om


def jacobians(rhs, x0, u0, p, n_inputs: int):
    """Exact Jacobians ∂f/∂x, ∂f/∂u at (x0, u0) by the complex step (h = 1e-30).

    No step-size guess: ``Im f(x + i h e_k) / h`` equals the derivative to machine
    precision for any analytic ``f``.
    """
    h = 1e-30
    n = x0.shape[0]
    xs = np.tile(x0.astype(complex)[:, None], (1, n + n_inputs))
    us = np.tile(u0.astype(complex)[:, None], (1, n + n_inputs))
    xs[np.arange(n), np.arange(n)] += 1j * h
    us[np.arange(n_inputs), n + np.arange(n_inputs)] += 1j * h
    out = np.empty_like(xs)
    rhs(xs, us, p, out)
    jac = out.imag / h
    return jac[:, :n], jac[:, n:]
