"""The built-in vehicle survives anything a ground station can send (hypothesis): NaN, inf,
huge and negative values in every field of every message it handles, in every face.  Nothing
makes its state, its parameters or its model non-finite or out of range; a refused message
is answered (COMMAND_ACK DENIED, PARAM_VALUE unchanged) or dropped and counted."""

from __future__ import annotations

import math
import socket

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from gcs_regulator.link.mavlink import mavlink
from sim.vehicle import SimConfig, SimVehicle

pytestmark = pytest.mark.network

#: every message type the vehicle has a handler for
HANDLED = (
    "HEARTBEAT",
    "COMMAND_LONG",
    "COMMAND_INT",
    "SET_MODE",
    "SET_ATTITUDE_TARGET",
    "SET_POSITION_TARGET_LOCAL_NED",
    "TIMESYNC",
    "PARAM_REQUEST_LIST",
    "PARAM_REQUEST_READ",
    "PARAM_SET",
)

INT_RANGES = {
    "uint8_t": (0, 255),
    "int8_t": (-128, 127),
    "uint16_t": (0, 65535),
    "int16_t": (-32768, 32767),
    "uint32_t": (0, 2**32 - 1),
    "int32_t": (-(2**31), 2**31 - 1),
    "uint64_t": (0, 2**64 - 1),
    "int64_t": (-(2**63), 2**63 - 1),
}
FLOATS = st.one_of(
    st.floats(width=32, allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, 1.0, -1.0, 0.5, 1e30, -1e30, 3.0e38]),
)


def _field(ftype: str, length: int, name: str):
    if name in ("target_system",):
        return st.sampled_from([0, 1, 1, 1, 7])
    if name in ("target_component",):
        return st.sampled_from([0, 1, 1, 190])
    if name == "command":
        cmds = [
            mavlink.MAV_CMD_COMPONENT_ARM_DISARM,
            mavlink.MAV_CMD_DO_SET_MODE,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            mavlink.MAV_CMD_REQUEST_MESSAGE,
            mavlink.MAV_CMD_NAV_LAND,
            mavlink.MAV_CMD_NAV_TAKEOFF,
            520,
            519,
            12345,
        ]
        return st.sampled_from(cmds)
    if ftype == "char":
        return st.one_of(
            st.sampled_from(
                [
                    b"GUID_TIMEOUT",
                    b"ANGLE_MAX",
                    b"ATC_ANG_RLL_P",
                    b"MPC_TILTMAX_AIR",
                    b"TILT_MAX_DEG",
                    b"ATT_P_RP",
                    b"MOT_THST_HOVER",
                    b"GCS_TIMEOUT",
                    b"COM_OF_LOSS_T",
                ]
            ),
            st.binary(max_size=length),
        )
    one = FLOATS if ftype in ("float", "double") else st.integers(*INT_RANGES[ftype])
    return st.lists(one, min_size=length, max_size=length) if length > 1 else one


def _message(name: str):
    cls = getattr(mavlink, f"MAVLink_{name.lower()}_message")
    lengths = dict(zip(cls.fieldnames, [0] * len(cls.fieldnames)))
    for fname, ln in zip(cls.ordered_fieldnames, cls.array_lengths):
        lengths[fname] = ln
    types = dict(zip(cls.fieldnames, cls.fieldtypes))
    return st.tuples(*[_field(types[f], lengths[f], f) for f in cls.fieldnames]).map(lambda vals: cls(*vals))


def _wire(msg) -> object:
    """Packed by a ground station (system 255) and parsed as the vehicle's link would."""
    buf = msg.pack(mavlink.MAVLink(None, srcSystem=255, srcComponent=190))
    return mavlink.MAVLink(None).decode(bytearray(buf))


def _free_port() -> int:
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _flying_vehicle(autopilot: str) -> SimVehicle:
    veh = SimVehicle(
        SimConfig(url=f"udpout:127.0.0.1:{_free_port()}", autopilot=autopilot, start_nwu=(0, 0, 5, 0))
    )
    if autopilot == "ardupilot":
        veh.personality.params["SIM_EKF_ORIGIN_S"].value = 0.0
    veh.arm(True, 255)
    veh.target_times.extend([0.0, 0.0, 0.0, 0.0])
    veh.request_mode(veh.personality.offboard_mode)
    return veh


def _assert_sane(veh: SimVehicle) -> None:
    assert np.all(np.isfinite(veh.x)), veh.x
    for name, prm in veh.personality.params.items():
        assert math.isfinite(prm.value) and prm.lo <= prm.value <= prm.hi, (name, prm.value)
    v = veh.vehicle
    assert (
        0 < v.tilt_limit_rad < math.pi / 2
        and v.attitude_p_roll_pitch_1_s > 0
        and np.all(np.isfinite(veh.setpoint))
    )


#: the ArduPilot face (the richest) in the default run; the other two in the slow pass
@pytest.mark.parametrize(
    "autopilot",
    [
        pytest.param("builtin", marks=pytest.mark.slow),
        "ardupilot",
        pytest.param("px4", marks=pytest.mark.slow),
    ],
)
@settings(
    max_examples=300,
    deadline=None,
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_no_message_breaks_the_vehicle(autopilot, data):
    veh = _flying_vehicle(autopilot)
    try:
        for _ in range(4):
            name = data.draw(st.sampled_from(HANDLED))
            msg = _wire(data.draw(_message(name)))
            veh.handle(msg)
            veh.step_to(veh.t + 0.02)
            _assert_sane(veh)
    finally:
        veh.wire.close()


def test_a_nan_quaternion_is_dropped_and_counted():
    veh = _flying_vehicle("ardupilot")
    try:
        before = veh.setpoint.copy()
        msg = mavlink.MAVLink_set_attitude_target_message(
            0, 1, 1, 0b111, [float("nan"), 0, 0, 0], 0, 0, 0, 0.5
        )
        veh.handle(_wire(msg))
        assert veh.counters["rejected_nonfinite"] == 1 and np.array_equal(veh.setpoint, before)
    finally:
        veh.wire.close()


def test_param_set_out_of_range_is_answered_unchanged():
    veh = _flying_vehicle("ardupilot")
    try:
        for bad in (float("nan"), float("inf"), -1e30):
            veh.handle(
                _wire(
                    mavlink.MAVLink_param_set_message(1, 1, b"ANGLE_MAX", bad, mavlink.MAV_PARAM_TYPE_INT16)
                )
            )
        assert veh.personality.params["ANGLE_MAX"].value == pytest.approx(4500)
        assert veh.counters["params_rejected"] == 3 and veh.counters["sent_PARAM_VALUE"] == 3
    finally:
        veh.wire.close()


def test_a_nan_message_interval_is_denied():
    veh = _flying_vehicle("builtin")
    try:
        cmd = mavlink.MAVLink_command_long_message(
            1,
            1,
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            0,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
            float("nan"),
            0,
            0,
            0,
            0,
            0,
        )
        veh.handle(_wire(cmd))
        assert veh.counters[f"ack_{mavlink.MAV_RESULT_DENIED}"] == 1
        assert veh.wire.streams[mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED][0] > 0  # still streaming
    finally:
        veh.wire.close()
