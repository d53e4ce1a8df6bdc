"""Frame conversions against an independent rotation library (scipy's Rotation), yaw included.

R_nwu_flu = T R_ned_frd T with T = diag(1, −1, −1): a sign error in any one angle (yaw too)
makes the two rotation matrices differ, which a round trip through both ends would hide.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings, strategies as st
from numpy.testing import assert_allclose
from scipy.spatial.transform import Rotation

from gcs_regulator.theory import frames

T = np.diag([1.0, -1.0, -1.0])
angle = st.floats(-math.pi + 1e-3, math.pi - 1e-3)
tilt = st.floats(-1.4, 1.4)


def _R(roll, pitch, yaw) -> np.ndarray:
    """ZYX (yaw, then pitch, then roll) rotation body → world."""
    return Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_matrix()


@settings(max_examples=200)
@given(angle, tilt, angle)
def test_model_rotation_is_the_mavlink_rotation_seen_in_nwu_flu(roll, pitch, yaw):
    phi, th, psi = frames.frd_euler_to_flu(roll, pitch, yaw)
    assert_allclose(_R(phi, th, psi), T @ _R(roll, pitch, yaw) @ T, atol=1e-12)


@settings(max_examples=200)
@given(angle, tilt, angle)
def test_quaternion_matches_scipy_and_round_trips(roll, pitch, yaw):
    q = frames.euler_to_quaternion(roll, pitch, yaw)
    x, y, z, w = Rotation.from_euler("ZYX", [yaw, pitch, roll]).as_quat()
    ref = np.array([w, x, y, z])
    assert_allclose(q * np.sign(q[0] or 1.0), ref * np.sign(ref[0] or 1.0), atol=1e-12)
    assert_allclose(frames.quaternion_to_euler(q), (roll, pitch, yaw), atol=1e-9)


def test_heading_east_of_north_is_negative_yaw_in_nwu():
    """A vehicle heading 30° east of north (MAVLink yaw +30°) points its nose at
    y_nwu < 0 (east is minus west): ψ_nwu = −30°, body x-axis (cos 30°, −sin 30°, 0)."""
    x = frames.state_from_mavlink((0, 0, 0), (0, 0, 0), (0.0, 0.0, math.radians(30)), (0, 0, 0))
    assert x[10] == math.radians(-30)
    nose = _R(x[6], x[8], x[10]) @ np.array([1.0, 0.0, 0.0])
    assert_allclose(nose, [math.cos(math.radians(30)), -math.sin(math.radians(30)), 0.0], atol=1e-12)


def test_tilted_and_yawed_thrust_points_the_same_way_in_both_frames():
    """Facing east (yaw +90° NED) and pitching nose down (FRD pitch −10°): the thrust pushes
    east, i.e. +y in NED and −y in NWU, whichever frame computes it."""
    roll, pitch, yaw = 0.0, math.radians(-10), math.radians(90)
    up_frd = _R(roll, pitch, yaw) @ np.array([0.0, 0.0, -1.0])  # thrust along −z_frd, in NED
    phi, th, psi = frames.frd_euler_to_flu(roll, pitch, yaw)
    up_flu = _R(phi, th, psi) @ np.array([0.0, 0.0, 1.0])  # thrust along +z_flu, in NWU
    assert up_frd[1] > 0.1 and up_flu[1] < -0.1
    assert_allclose(frames.ned_to_nwu(up_frd), up_flu, atol=1e-12)


@settings(max_examples=100)
@given(angle, tilt, angle)
def test_attitude_setpoint_quaternion_is_the_model_attitude_in_ned_frd(phi, th, psi):
    q = frames.attitude_setpoint_to_mavlink(phi, th, psi)
    R_ned_frd = Rotation.from_quat([q[1], q[2], q[3], q[0]]).as_matrix()
    assert_allclose(T @ R_ned_frd @ T, _R(phi, th, psi), atol=1e-12)


def test_state_round_trip_with_rates():
    rng = np.random.default_rng(3)
    x = rng.normal(size=12)
    pos, vel, eul, rates = frames.mavlink_from_state(x)
    assert_allclose(frames.state_from_mavlink(pos, vel, eul, rates), x, atol=0)
    assert pos[1] == -x[2] and vel[2] == -x[5] and eul[2] == -x[10] and rates[2] == -x[11]


def test_an_older_attitude_is_carried_to_the_position_time_along_its_rates():
    """An ATTITUDE sampled 18 ms before the LOCAL_POSITION_NED it is paired with: the model's
    angles advance by (its rates, in FLU) × 18 ms, as the model's Euler rates = body rates say;
    position, velocity and rates are untouched, and a later attitude is carried back."""
    pos, vel, eul, rates = (1.0, 2.0, -3.0), (0.4, -0.5, 0.6), (0.1, -0.2, 0.3), (0.5, -1.0, 2.0)
    x0 = frames.state_from_mavlink(pos, vel, eul, rates)
    x = frames.state_from_mavlink(pos, vel, eul, rates, attitude_age_s=0.018)
    flu = np.array([0.1 + 0.018 * 0.5, 0.2 + 0.018 * 1.0, -0.3 - 0.018 * 2.0])  # FRD → FLU: (r, −p, −y)
    assert_allclose(x[[6, 8, 10]], flu, atol=1e-15)
    keep = [0, 1, 2, 3, 4, 5, 7, 9, 11]
    assert_allclose(x[keep], x0[keep], atol=0)
    back = frames.state_from_mavlink(pos, vel, eul, rates, attitude_age_s=-0.018)
    assert_allclose(back[[6, 8, 10]] + x[[6, 8, 10]], 2 * x0[[6, 8, 10]], atol=1e-15)


def test_a_gps_course_over_ground_is_north_west_in_the_model_frame():
    """1 m/s due east (cog 90°) is (0, −1) north-west; 2 m/s at 225° (south-west) is
    (−√2, +√2); an unknown speed or course is no velocity."""
    from gcs_regulator.theory.frames import GPS_UNKNOWN, gps_ground_velocity_nwu

    assert np.allclose(gps_ground_velocity_nwu(100, 9000), [0.0, -1.0], atol=1e-12)
    assert np.allclose(gps_ground_velocity_nwu(200, 22500), [-math.sqrt(2), math.sqrt(2)], atol=1e-12)
    assert (
        gps_ground_velocity_nwu(GPS_UNKNOWN, 0) is None and gps_ground_velocity_nwu(100, GPS_UNKNOWN) is None
    )
