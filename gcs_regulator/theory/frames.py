"""The one owner of frame conversions (docs/theory.md §8).

Model frame: world north-west-up (NWU), body front-left-up (FLU), ZYX Euler angles.
MAVLink: world north-east-down (NED), body front-right-down (FRD).
x_nwu = x_ned, y_nwu = −y_ned, z_nwu = −z_ned; φ_flu = φ_frd, θ_flu = −θ_frd,
ψ_flu = −ψ_frd, and the same for rates (R_nwu_flu = T R_ned_frd T with T = diag(1, −1, −1)).
"""

from __future__ import annotations

import math

import numpy as np

_FLIP = np.array([1.0, -1.0, -1.0])


def ned_to_nwu(v) -> np.ndarray:
    """A position/velocity vector (..., 3) from NED to NWU (its own inverse)."""
    return np.asarray(v, float) * _FLIP


nwu_to_ned = ned_to_nwu

#: GPS_RAW_INT's "unknown" for vel and cog
GPS_UNKNOWN = 65535


def gps_ground_velocity_nwu(vel_cm_s: int, cog_cdeg: int) -> np.ndarray | None:
    """GPS_RAW_INT's ground speed (cm/s) and course over ground (cdeg from north, clockwise)
    → the horizontal velocity (north, west) in m/s of the model frame; None when unknown."""
    if vel_cm_s == GPS_UNKNOWN or cog_cdeg == GPS_UNKNOWN:
        return None
    speed, cog = vel_cm_s / 100.0, math.radians(cog_cdeg / 100.0)
    return np.array([speed * math.cos(cog), -speed * math.sin(cog)])


def frd_euler_to_flu(roll, pitch, yaw) -> tuple[float, float, float]:
    """MAVLink (NED/FRD) roll, pitch, yaw → model (NWU/FLU) φ, θ, ψ (rad); also for rates."""
    return roll, -pitch, -yaw


flu_euler_to_frd = frd_euler_to_flu


def state_from_mavlink(
    pos_ned_m, vel_ned_m_s, euler_frd_rad, rates_frd_rad_s, attitude_age_s: float = 0.0
) -> np.ndarray:
    """The model's 12-state from LOCAL_POSITION_NED + ATTITUDE fields.

    The paper's model uses Euler rates = body rates (small-angle rigid body, eq. (4)).  An
    ATTITUDE sampled ``attitude_age_s`` before the position (their time_boot_ms apart; < 0: after
    it) is carried to the position's time along its own rates, so that x is one instant's state.
    """
    p = ned_to_nwu(pos_ned_m)
    v = ned_to_nwu(vel_ned_m_s)
    phi, th, psi = frd_euler_to_flu(*euler_frd_rad)
    p_r, q_r, r_r = frd_euler_to_flu(*rates_frd_rad_s)
    a = float(attitude_age_s)
    return np.array(
        [p[0], v[0], p[1], v[1], p[2], v[2], phi + a * p_r, p_r, th + a * q_r, q_r, psi + a * r_r, r_r]
    )


def mavlink_from_state(x) -> tuple[np.ndarray, np.ndarray, tuple, tuple]:
    """Inverse of :func:`state_from_mavlink`: (pos_ned, vel_ned, euler_frd, rates_frd)."""
    x = np.asarray(x, float)
    pos = nwu_to_ned(x[[0, 2, 4]])
    vel = nwu_to_ned(x[[1, 3, 5]])
    return pos, vel, flu_euler_to_frd(x[6], x[8], x[10]), flu_euler_to_frd(x[7], x[9], x[11])


def euler_to_quaternion(roll, pitch, yaw) -> np.ndarray:
    """ZYX Euler (rad) → unit quaternion ``q_wxyz`` (same frames as the angles)."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def quaternion_to_euler(q_wxyz) -> tuple[float, float, float]:
    """Unit quaternion ``q_wxyz`` → ZYX Euler (roll, pitch, yaw) in rad."""
    w, x, y, z = (float(v) for v in q_wxyz)
    roll = math.atan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = math.asin(max(-1.0, min(1.0, 2 * (w * y - z * x))))
    yaw = math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return roll, pitch, yaw


def attitude_setpoint_to_mavlink(roll_flu, pitch_flu, yaw_flu) -> np.ndarray:
    """Model-frame attitude setpoint → SET_ATTITUDE_TARGET quaternion ``q_wxyz_ned_frd``."""
    return euler_to_quaternion(*flu_euler_to_frd(roll_flu, pitch_flu, yaw_flu))


def position_target_to_mavlink(
    pos_nwu_m, vel_nwu_m_s, acc_nwu_m_s2, yaw_nwu_rad
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """A model-frame reference → SET_POSITION_TARGET_LOCAL_NED fields (NED position, velocity,
    acceleration; yaw about down, rad)."""
    return nwu_to_ned(pos_nwu_m), nwu_to_ned(vel_nwu_m_s), nwu_to_ned(acc_nwu_m_s2), -float(yaw_nwu_rad)
