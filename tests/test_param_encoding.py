"""Parameter values on the wire: ArduPilot casts to float, PX4 carries integers bytewise
(mavlink_parameters.cpp memcpy's an INT32 into the float), and takes a PARAM_SET only of the
parameter's own type — measured: a REAL32 set of PX4 v1.16's COM_OBL_RC_ACT is never confirmed."""

import struct

import pytest

from hypothesis import given
from hypothesis import strategies as st

from gcs_regulator.link.mavlink import mavlink, param_from_wire, param_to_wire
from simtools import vehicle_in_thread


@given(st.integers(min_value=-(2**22), max_value=2**22))
def test_int32_bytewise_round_trip_is_the_bits(v):
    """Every value a PX4 integer parameter takes (enumerations, bitmasks below 2**22, seconds).
    (An integer whose bits form a signalling NaN does not survive pymavlink's float: PX4's own
    values never do.)"""
    wire = param_to_wire(v, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True)
    assert struct.pack("<f", wire) == struct.pack("<i", v)
    assert param_from_wire(wire, mavlink.MAV_PARAM_TYPE_INT32, bytewise=True) == v


@given(st.floats(allow_nan=False, allow_infinity=False, width=32))
def test_floats_and_casts_pass_unchanged(v):
    assert param_to_wire(v, mavlink.MAV_PARAM_TYPE_REAL32, bytewise=True) == v
    assert param_from_wire(5.0, mavlink.MAV_PARAM_TYPE_INT32, bytewise=False) == 5.0


@pytest.mark.slow  # (the default run stays near 4 minutes; .ci/run runs the slow ones too)
def test_px4_face_sets_integers_bytewise_and_refuses_the_wrong_type():
    with vehicle_in_thread(autopilot="px4") as (link, veh):
        link.param_bytewise = True
        assert link.param_get("COM_OBL_RC_ACT") == 0.0
        assert link.param_set("COM_OBL_RC_ACT", 4) == 4.0
        assert veh.personality.params["COM_OBL_RC_ACT"].value == 4.0
        link._param_types["NAV_DLL_ACT"] = mavlink.MAV_PARAM_TYPE_REAL32  # a set of the wrong type
        assert link.param_set("NAV_DLL_ACT", 3) != 3.0  # answered with the value unchanged
        assert veh.personality.params["NAV_DLL_ACT"].value == 0.0
