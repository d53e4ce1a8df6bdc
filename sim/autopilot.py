"""The built-in vehicle's own outer loops: position hold and landing (pure functions).

They produce attitude-plant setpoints ``[thrust_n, roll_sp, pitch_sp, yaw_sp]`` (FLU) that
the onboard attitude loop of :mod:`gcs_regulator.theory.model` then follows.
"""

from __future__ import annotations

import math

import numpy as np

#: PD gains of the hold loop (1/s², 1/s) and its tilt clip (rad); gentle, well damped.
KP_POS, KD_POS, KP_Z, KD_Z, HOLD_TILT_RAD = 1.0, 1.8, 2.0, 2.5, math.radians(20)
LAND_SPEED_M_S = 0.7


def hold_setpoint(
    x: np.ndarray,
    target_pos_m: np.ndarray,
    yaw_rad: float,
    vehicle,
    climb_rate_m_s: float | None = None,
    blind: bool = False,
) -> np.ndarray:
    """Level, brake and hold ``target_pos_m`` (NWU); with ``climb_rate_m_s`` the vertical
    channel follows that climb rate instead of the target altitude (landing).  ``blind``: the
    stack has lost its horizontal position — it only levels (the real stacks' land without a
    position: the vehicle coasts with the speed it had)."""
    ax = 0.0 if blind else KP_POS * (target_pos_m[0] - x[0]) - KD_POS * x[1]
    ay = 0.0 if blind else KP_POS * (target_pos_m[1] - x[2]) - KD_POS * x[3]
    if climb_rate_m_s is None:
        az = KP_Z * (target_pos_m[2] - x[4]) - KD_Z * x[5]
    else:
        az = KD_Z * (climb_rate_m_s - x[5])
    g = vehicle.gravity_m_s2
    # body-yaw-aligned tilt from world accelerations (ẍ = g θ, ÿ = −g φ at ψ = 0)
    c, s = math.cos(x[10]), math.sin(x[10])
    axb = c * ax + s * ay
    ayb = -s * ax + c * ay
    theta = float(np.clip(axb / g, -HOLD_TILT_RAD, HOLD_TILT_RAD))
    phi = float(np.clip(-ayb / g, -HOLD_TILT_RAD, HOLD_TILT_RAD))
    thrust = vehicle.mass_kg * (g + az) / max(math.cos(phi) * math.cos(theta), 0.5)
    return np.array([min(max(thrust, 0.0), vehicle.max_thrust_n), phi, theta, yaw_rad])


#: the return's height above home (m; ArduCopter RTL_ALT 15 m) and its horizontal speed (m/s)
RTL_ALT_M = 15.0
RTL_SPEED_M_S = 3.0


def rtl_target(x: np.ndarray, home_m: np.ndarray, rtl_z_m: float, stage: str) -> tuple[np.ndarray, str]:
    """The return-to-launch as the stacks fly it: climb to ``rtl_z_m`` where the vehicle is,
    fly home at that height, then land there.  The hold target now and the stage
    (``climb`` → ``return`` → ``land``)."""
    p = np.array([x[0], x[2], x[4]])
    if stage == "climb":
        if abs(p[2] - rtl_z_m) < 0.5:
            stage = "return"
        else:
            return np.array([p[0], p[1], rtl_z_m]), stage
    d = home_m[:2] - p[:2]
    dist = float(np.hypot(*d))
    if stage == "return" and dist < 0.3 and math.hypot(x[1], x[3]) < 0.3:
        stage = "land"
    if stage == "land":
        return np.array([home_m[0], home_m[1], p[2]]), stage
    step = d if dist <= RTL_SPEED_M_S else d * (RTL_SPEED_M_S / dist)  # a carrot 1 s ahead
    return np.array([p[0] + step[0], p[1] + step[1], rtl_z_m]), stage


def climb_rate_thrust(climb_rate_m_s: float, vz_m_s: float, vehicle) -> float:
    """Collective thrust (N) that makes the vertical speed follow a climb-rate demand."""
    return min(
        max(vehicle.mass_kg * (vehicle.gravity_m_s2 + KD_Z * (climb_rate_m_s - vz_m_s)), 0.0),
        vehicle.max_thrust_n,
    )


#: the position controller that takes SET_POSITION_TARGET_LOCAL_NED, in ArduCopter's shape
#: (AC_PosControl): position P → velocity P (+ I) with velocity and acceleration feed-forward
#: → tilt and thrust.  Gains as ArduCopter's defaults: PSC_POSXY_P 1, PSC_VELXY_P 2,
#: PSC_VELXY_I 1, PSC_POSZ_P 1, PSC_VELZ_P 5 (1/s); the integrator is clipped at 1 m/s².
POS_P_XY, VEL_P_XY, VEL_I_XY, POS_P_Z, VEL_P_Z, VEL_I_Z, INTEGRATOR_LIMIT_M_S2 = (
    1.0,
    2.0,
    1.0,
    1.0,
    5.0,
    2.0,
    1.0,
)


def track_setpoint(
    x: np.ndarray, pos_m, vel_m_s, acc_m_s2, yaw_rad: float, vehicle, integrator: np.ndarray, dt_s: float
) -> np.ndarray:
    """Attitude-plant setpoints that track a position/velocity/acceleration target (NWU).

    ``integrator`` (3,) is the velocity loop's integral (m/s²), updated in place over ``dt_s``."""
    p = x[[0, 2, 4]]
    v = x[[1, 3, 5]]
    kp = np.array([POS_P_XY, POS_P_XY, POS_P_Z])
    kv = np.array([VEL_P_XY, VEL_P_XY, VEL_P_Z])
    ki = np.array([VEL_I_XY, VEL_I_XY, VEL_I_Z])
    v_des = np.asarray(vel_m_s, float) + kp * (np.asarray(pos_m, float) - p)
    err = v_des - v
    integrator += ki * err * dt_s
    np.clip(integrator, -INTEGRATOR_LIMIT_M_S2, INTEGRATOR_LIMIT_M_S2, out=integrator)
    a = np.asarray(acc_m_s2, float) + kv * err + integrator
    g = vehicle.gravity_m_s2
    c, s = math.cos(x[10]), math.sin(x[10])
    axb = c * a[0] + s * a[1]
    ayb = -s * a[0] + c * a[1]
    lim = vehicle.tilt_limit_rad
    theta = float(np.clip(math.atan2(axb, g + a[2]), -lim, lim))
    phi = float(np.clip(math.atan2(-ayb * math.cos(theta), g + a[2]), -lim, lim))
    thrust = vehicle.mass_kg * (g + a[2]) / max(math.cos(phi) * math.cos(theta), 0.5)
    return np.array([min(max(thrust, 0.0), vehicle.max_thrust_n), phi, theta, yaw_rad])
