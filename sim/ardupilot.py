"""ArduCopter's face: MAV_AUTOPILOT_ARDUPILOTMEGA, Copter custom modes, GUIDED rules.

Facts (docs/autopilots.md, from ArduPilot's sources and a real ArduCopter SITL): SET_ATTITUDE_TARGET
is followed only in GUIDED (4) or GUIDED_NOGPS (20), else dropped; ``thrust`` is a climb
rate (0.5 = hold) unless GUID_OPTIONS bit 3 (8) is set, then normalised thrust with hover at
MOT_THST_HOVER; THROTTLE_IGNORE makes it reject the message; body rates are used only when
all three rate-ignore bits are clear; the quaternion must be unit within 1e-3; GUID_TIMEOUT
(3 s) after the last target it levels and holds, staying in GUIDED; LOCAL_POSITION_NED only
once the EKF has an origin, and GUIDED needs it (GUIDED_NOGPS does not).
"""

from __future__ import annotations

import math

import numpy as np

from gcs_regulator.link.mavlink import mavlink
from gcs_regulator.theory.model import tilt_angle

from . import autopilot
from .personality import Param, Personality, fraction_param, physics_param_table, time_param


class ArduCopter(Personality):
    name = "ardupilot"
    autopilot = mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA
    modes = {
        "STABILIZE": (0, "manual"),
        "ALT_HOLD": (2, "hold"),
        "GUIDED": (4, "offboard"),
        "LOITER": (5, "hold"),
        "RTL": (6, "rtl"),
        "LAND": (9, "land"),
        "POSHOLD": (16, "hold"),
        "BRAKE": (17, "hold"),
        "GUIDED_NOGPS": (20, "offboard"),
    }
    boot_mode = "STABILIZE"
    failsafe_mode = "GUIDED"  # GUID_TIMEOUT levels and holds without leaving GUIDED
    land_mode = "LAND"
    rtl_mode = "RTL"
    offboard_mode = "GUIDED"
    health_message = "EKF_STATUS_REPORT"
    estimator_failsafe_s = 1.0  # ekf_check: 10 iterations at 10 Hz over FS_EKF_THRESH, then FS_EKF_ACTION
    #: FS_GCS_ENABLE → mode (Copter::failsafe_gcs_on_event): 1 RTL, 3/6 (Smart)RTL, 4/5 Land, 7 Brake
    FS_GCS_MODES = {1: "RTL", 2: "RTL", 3: "RTL", 4: "LAND", 5: "LAND", 6: "RTL", 7: "BRAKE"}
    #: the modes whose is_autopilot() is false (FS_OPTIONS bit 4 continues in them on a GCS loss)
    PILOT_MODES = {"STABILIZE", "ALT_HOLD", "LOITER", "POSHOLD", "BRAKE"}
    takeoff_mode = "GUIDED"  # GUIDED's take-off: a position target straight above
    keeps_mode_when_disarmed = True  # after LAND it stays in LAND, disarmed
    streams_share_phase = True  # GCS_MAVLINK::set_ap_message_interval: a bucket per interval
    #: GCS_MAVLINK::handle_request_data_stream: the group's rate for every message in it, as
    #: ArduCopter's GCS_Mavlink.cpp groups them (the messages this face streams)
    data_stream_groups = {
        mavlink.MAV_DATA_STREAM_EXTENDED_STATUS: (
            mavlink.MAVLINK_MSG_ID_SYS_STATUS,
            mavlink.MAVLINK_MSG_ID_GPS_RAW_INT,
        ),
        mavlink.MAV_DATA_STREAM_POSITION: (
            mavlink.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
            mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
        ),
        mavlink.MAV_DATA_STREAM_EXTRA1: (mavlink.MAVLINK_MSG_ID_ATTITUDE,),
        mavlink.MAV_DATA_STREAM_EXTRA3: (mavlink.MAVLINK_MSG_ID_EKF_STATUS_REPORT,),
    }
    _GUIDED_FLAG_MODES = {"GUIDED", "LOITER", "POSHOLD", "BRAKE"}

    def __init__(self, vehicle, hover_param_error: float = 0.0) -> None:
        super().__init__(vehicle, hover_param_error)
        self.params = {
            "GUID_OPTIONS": Param(0.0, type=mavlink.MAV_PARAM_TYPE_INT32),
            "GUID_TIMEOUT": time_param(3.0),
            "MOT_THST_HOVER": fraction_param(self.reported_hover_thrust),
            "ANGLE_MAX": Param(
                round(math.degrees(vehicle.tilt_limit_rad) * 100.0), type=mavlink.MAV_PARAM_TYPE_INT16
            ),
            "PILOT_SPEED_UP": Param(250.0),
            "ATC_ANG_RLL_P": Param(vehicle.attitude_p_roll_pitch_1_s),
            "ATC_ANG_PIT_P": Param(vehicle.attitude_p_roll_pitch_1_s),
            "ATC_ANG_YAW_P": Param(vehicle.attitude_p_yaw_1_s),
            # the model's rate loop: rate-error gain in 1/s (ArduPilot's ATC_RAT_*_P are normalised)
            "ATC_RAT_RLL_P": Param(vehicle.rate_p_roll_pitch_1_s),
            "ATC_RAT_PIT_P": Param(vehicle.rate_p_roll_pitch_1_s),
            "ATC_RAT_YAW_P": Param(vehicle.rate_p_yaw_1_s),
            "SIM_EKF_ORIGIN_S": Param(10.0),
            "ATC_ANGLE_BOOST": Param(1.0, type=mavlink.MAV_PARAM_TYPE_INT8),
            "MOT_SPOOL_TIME": time_param(0.5),
            "FS_GCS_ENABLE": Param(
                0.0, type=mavlink.MAV_PARAM_TYPE_INT8
            ),  # 0 off; 5: LAND (the one action the face has)
            "FS_GCS_TIMEOUT": time_param(5.0),
            "FS_OPTIONS": Param(16.0, type=mavlink.MAV_PARAM_TYPE_INT32, lo=0, hi=1023),
            # the ground station the GCS failsafe watches (GCS_MAVLink GCS.cpp; SYSID_MYGCS before 4.7)
            "MAV_GCS_SYSID": Param(255.0, type=mavlink.MAV_PARAM_TYPE_INT16, lo=1, hi=255),
            "FENCE_ENABLE": Param(0.0, type=mavlink.MAV_PARAM_TYPE_INT8, lo=0, hi=1),
            "FENCE_TYPE": Param(7.0, type=mavlink.MAV_PARAM_TYPE_INT8, lo=0, hi=15),
            "FENCE_RADIUS": Param(300.0, lo=30.0, hi=10000.0),
            "FENCE_ALT_MAX": Param(100.0, lo=10.0, hi=1000.0),
            "FENCE_ACTION": Param(1.0, type=mavlink.MAV_PARAM_TYPE_INT8, lo=0, hi=7),
        }

    physics_params = physics_param_table(
        ("ANGLE_MAX", "ATC_ANG_RLL_P", "ATC_ANG_YAW_P", "ATC_RAT_RLL_P", "ATC_RAT_YAW_P"), math.pi / 18000.0
    )

    def setpoint_timeout_s(self) -> float:
        return self.params["GUID_TIMEOUT"].value

    def gcs_loss(self):
        fs = int(self.params["FS_GCS_ENABLE"].value)
        return (self.params["FS_GCS_TIMEOUT"].value, self.FS_GCS_MODES.get(fs, "RTL")) if fs else None

    def watches_gcs(self, sysid: int) -> bool:
        """As GCS_MAVLINK::handle_heartbeat: only MAV_GCS_SYSID's heartbeat counts."""
        return sysid == int(self.params["MAV_GCS_SYSID"].value)

    def gcs_loss_mode(self, mode: str, core) -> str | None:
        """As Copter::failsafe_gcs_on_event: landing continues, pilot modes continue with
        FS_OPTIONS bit 4; BRAKE/RTL without a position → LAND."""
        if self.behaviour(core.mode) == "land" or core.mode == mode:
            return None
        if int(self.params["FS_OPTIONS"].value) & 16 and core.mode in self.PILOT_MODES:
            core.statustext("GCS Failsafe: Continuing Pilot Control")
            return None
        return mode

    def fence(self) -> tuple[float, float, str] | None:
        """(radius m, ceiling m, the breach mode) of the circle + ceiling fence when on."""
        if not int(self.params["FENCE_ENABLE"].value):
            return None
        action = {0: None, 1: "RTL", 2: "LAND", 3: "RTL", 4: "BRAKE", 5: "RTL"}.get(
            int(self.params["FENCE_ACTION"].value), "RTL"
        )
        t = int(self.params["FENCE_TYPE"].value)
        radius = self.params["FENCE_RADIUS"].value if t & 2 else math.inf
        ceiling = self.params["FENCE_ALT_MAX"].value if t & 1 else math.inf
        return (radius, ceiling, action) if action else None

    def enable_gcs_failsafe(self, timeout_s: float) -> None:
        self.params["FS_GCS_ENABLE"].value, self.params["FS_GCS_TIMEOUT"].value = 5.0, timeout_s

    def on_setpoint_loss(self, core) -> None:
        core.statustext(
            f"GUIDED: no attitude target for {self.setpoint_timeout_s():g}s, levelling and holding"
        )

    def heartbeat_modes(self, mode: str, armed: bool) -> tuple[int, int]:
        base = (
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if mode in self._GUIDED_FLAG_MODES:
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return base, self.modes[mode][0]

    def position_available(self, core) -> bool:
        return core.t >= self.params["SIM_EKF_ORIGIN_S"].value

    def can_enter(self, mode: str, core) -> tuple[int, str]:
        if mode in ("GUIDED", "LOITER", "POSHOLD", "BRAKE") and not self.position_available(core):
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "EKF has no origin (no position)"
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def accepts_target(self, msg, core) -> tuple[bool, str]:
        if msg.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE:
            return False, "THROTTLE_IGNORE is not supported"
        if not msg.type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE:
            n = math.sqrt(sum(float(c) * float(c) for c in msg.q))
            if abs(n - 1.0) > 1e-3:
                return False, "attitude quaternion is not unit"
        return True, ""

    def rate_mask(self, type_mask: int) -> tuple[bool, bool, bool]:
        all_clear = not type_mask & 0b111
        return (all_clear, all_clear, all_clear)

    def thrust_newton(self, thrust: float, core) -> float:
        v = core.vehicle
        t = min(max(thrust, 0.0), 1.0)
        if int(self.params["GUID_OPTIONS"].value) & 8:
            # the throttle drives the motors; MOT_THST_HOVER is only ArduCopter's belief of where hover is
            return self.thrust_curve(t, v)
        climb = (t - 0.5) * 2.0 * self.params["PILOT_SPEED_UP"].value / 100.0  # climb rate, 0.5 holds
        return autopilot.climb_rate_thrust(climb, float(core.x[5]), v)

    #: ArduCopter's ARMING_DELAY_SEC (compiled in): the motors stay stopped this long after arming
    ARMING_DELAY_S = 2.0

    def spool_factor(self, since_arming_s: float) -> float:
        """Stopped for the arming delay, then a linear spool-up over MOT_SPOOL_TIME."""
        spool = max(self.params["MOT_SPOOL_TIME"].value, 0.05)
        return min(max((since_arming_s - self.ARMING_DELAY_S) / spool, 0.0), 1.0)

    def attitude_target_thrust(self, setpoint, core):
        """GUIDED attitude targets go through ``set_throttle_out(thrust, apply_angle_boost=true)``:
        with ATC_ANGLE_BOOST on the throttle is divided by cos(current lean), clamped at 0.1,
        and faded out beyond 84° (AC_AttitudeControl_Multi::get_throttle_boosted)."""
        if not int(self.params["ATC_ANGLE_BOOST"].value):
            return setpoint
        cos_tilt = math.cos(float(tilt_angle(core.x)))
        out = np.array(setpoint, float)
        out[0] = min(
            out[0] * min(max(10.0 * cos_tilt, 0.0), 1.0) / min(max(cos_tilt, 0.1), 1.0),
            core.vehicle.max_thrust_n,
        )
        return out

    def version(self) -> tuple[int, int]:
        _, caps = super().version()
        return (4 << 24) | (6 << 16) | (0 << 8) | 255, caps  # 4.6.0 official
