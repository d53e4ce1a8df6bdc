"""PX4's face: MAV_AUTOPILOT_PX4, custom_mode = main_mode<<16 | sub_mode<<24, OFFBOARD rules.

Facts (docs/autopilots.md, from PX4's sources): OFFBOARD is main mode 6; the switch is accepted only
when setpoints have streamed at > 2 Hz for about a second; COM_OF_LOSS_T (1 s) after they
stop it leaves offboard (to hold); ``thrust`` is raw normalised collective thrust, hover at
MPC_THR_HOVER; messages are taken only when target ids match or are 0.
"""

from __future__ import annotations

import math

from gcs_regulator.link.mavlink import mavlink

from .personality import Param, Personality, fraction_param, physics_param_table, time_param

MANUAL, ALTCTL, POSCTL, AUTO, ACRO, OFFBOARD, STABILIZED = 1, 2, 3, 4, 5, 6, 7
AUTO_TAKEOFF, AUTO_LOITER, AUTO_RTL, AUTO_LAND = 2, 3, 5, 6
#: COM_OBL_RC_ACT → the mode an offboard loss goes to (no RC: the pilot modes 0–2 are hold)
OFFBOARD_LOSS_MODES = {3: "AUTO.RTL", 4: "AUTO.LAND", 5: "AUTO.LOITER"}
#: NAV_DLL_ACT → the mode a GCS link loss goes to
DATALINK_LOSS_MODES = {1: "AUTO.LOITER", 2: "AUTO.RTL", 3: "AUTO.LAND"}


def custom(main: int, sub: int = 0) -> int:
    return (main << 16) | (sub << 24)


class PX4(Personality):
    name = "px4"
    autopilot = mavlink.MAV_AUTOPILOT_PX4
    modes = {
        "MANUAL": (custom(MANUAL), "manual"),
        "STABILIZED": (custom(STABILIZED), "manual"),
        "ALTCTL": (custom(ALTCTL), "hold"),
        "POSCTL": (custom(POSCTL), "hold"),
        "AUTO.LOITER": (custom(AUTO, AUTO_LOITER), "hold"),
        "AUTO.LAND": (custom(AUTO, AUTO_LAND), "land"),
        "AUTO.RTL": (custom(AUTO, AUTO_RTL), "rtl"),
        "AUTO.TAKEOFF": (custom(AUTO, AUTO_TAKEOFF), "hold"),
        "OFFBOARD": (custom(OFFBOARD), "offboard"),
    }
    boot_mode = "MANUAL"
    failsafe_mode = "AUTO.LOITER"
    land_mode = "AUTO.LAND"
    rtl_mode = "AUTO.RTL"
    estimator_failsafe_s = 1.0  # COM_POS_FS_DELAY: position invalid this long, then the failsafe
    offboard_mode = "OFFBOARD"
    takeoff_mode = "AUTO.TAKEOFF"
    param_bytewise = True  # mavlink_parameters.cpp: INT32 values memcpy'd into the float

    def __init__(self, vehicle, hover_param_error: float = 0.0) -> None:
        super().__init__(vehicle, hover_param_error)
        self.params = {
            "MPC_THR_HOVER": fraction_param(self.reported_hover_thrust),
            "COM_OF_LOSS_T": time_param(1.0),
            "MPC_TILTMAX_AIR": Param(math.degrees(vehicle.tilt_limit_rad)),
            "MC_ROLL_P": Param(vehicle.attitude_p_roll_pitch_1_s),
            "MC_PITCH_P": Param(vehicle.attitude_p_roll_pitch_1_s),
            "MC_YAW_P": Param(vehicle.attitude_p_yaw_1_s),
            # the rate loop of the model is a rate-error gain in 1/s (PX4's MC_*RATE_P are normalised)
            "MC_ROLLRATE_P": Param(vehicle.rate_p_roll_pitch_1_s),
            "MC_PITCHRATE_P": Param(vehicle.rate_p_roll_pitch_1_s),
            "MC_YAWRATE_P": Param(vehicle.rate_p_yaw_1_s),
            "COM_SPOOLUP_TIME": time_param(1.0),
            "NAV_DLL_ACT": Param(0.0, type=mavlink.MAV_PARAM_TYPE_INT32),  # 0 off, 1 hold, 3 land
            "COM_DL_LOSS_T": Param(10.0, type=mavlink.MAV_PARAM_TYPE_INT32, lo=5, hi=300),
            "EKF2_NOAID_TOUT": Param(5e6, type=mavlink.MAV_PARAM_TYPE_INT32, lo=5e5, hi=1e7),
            "MIS_TAKEOFF_ALT": Param(2.5, lo=0.0, hi=1000.0),  # NAV_TAKEOFF without an altitude (MAVSDK's)
            "COM_OBL_RC_ACT": Param(0.0, type=mavlink.MAV_PARAM_TYPE_INT32, lo=0, hi=7),
            "GF_ACTION": Param(2.0, type=mavlink.MAV_PARAM_TYPE_INT32, lo=0, hi=5),
            "GF_MAX_HOR_DIST": Param(0.0, lo=0.0, hi=1e4),
            "GF_MAX_VER_DIST": Param(0.0, lo=0.0, hi=1e4),
        }

    physics_params = physics_param_table(
        ("MPC_TILTMAX_AIR", "MC_ROLL_P", "MC_YAW_P", "MC_ROLLRATE_P", "MC_YAWRATE_P"), math.pi / 180.0
    )

    def setpoint_timeout_s(self) -> float:
        return self.params["COM_OF_LOSS_T"].value

    def heartbeat_modes(self, mode: str, armed: bool) -> tuple[int, int]:
        base = (
            mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
            | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
            | mavlink.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        )
        if mode in ("POSCTL", "AUTO.LOITER", "AUTO.LAND", "OFFBOARD"):
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if mode.startswith("AUTO"):
            base |= mavlink.MAV_MODE_FLAG_AUTO_ENABLED
        if armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return base, self.modes[mode][0]

    def mode_from_custom(self, custom_mode: int, sub_mode: int = 0) -> str | None:
        """MAV_CMD_DO_SET_MODE: param2 = main mode, param3 = sub mode."""
        want = custom(int(custom_mode), int(sub_mode))
        for name, (num, _) in self.modes.items():
            if num == want or (
                int(sub_mode) == 0 and num == custom(int(custom_mode), 3) and int(custom_mode) == AUTO
            ):
                return name
        return None

    def mode_from_set_mode(self, custom_mode: int) -> str | None:
        return self.mode_from_custom((custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF)

    def can_enter(self, mode: str, core) -> tuple[int, str]:
        res, why = super().can_enter(mode, core)
        if res != mavlink.MAV_RESULT_ACCEPTED or self.behaviour(mode) != "offboard":
            return res, why
        # PX4 v1.16 (measured with MAVSDK on SIH): OFFBOARD is accepted right after the first
        # setpoint, as long as the last one is younger than COM_OF_LOSS_T
        if not core.target_times or core.t - core.target_times[-1] > self.params["COM_OF_LOSS_T"].value:
            return mavlink.MAV_RESULT_TEMPORARILY_REJECTED, "no offboard setpoint within COM_OF_LOSS_T"
        return mavlink.MAV_RESULT_ACCEPTED, ""

    def thrust_newton(self, thrust: float, core) -> float:
        """Raw normalised collective thrust through the vehicle's thrust curve (true hover thrust ↦ weight;
        MPC_THR_HOVER is only PX4's belief of it, used by its own position control)."""
        return self.thrust_curve(thrust, core.vehicle)

    def gcs_loss(self):
        act = int(self.params["NAV_DLL_ACT"].value)
        return (
            (self.params["COM_DL_LOSS_T"].value, DATALINK_LOSS_MODES.get(act, "AUTO.LAND")) if act else None
        )

    def gcs_loss_mode(self, mode: str, core) -> str | None:
        """A landing continues; otherwise the NAV_DLL_ACT mode (from hold too: hold, then land)."""
        return None if self.behaviour(core.mode) == "land" or core.mode == mode else mode

    def offboard_loss_mode(self) -> str:
        return OFFBOARD_LOSS_MODES.get(int(self.params["COM_OBL_RC_ACT"].value), "AUTO.LOITER")

    def fence(self) -> tuple[float, float, str] | None:
        """(radius m, ceiling m, the breach mode) of the geofence when a distance is set (0: off)."""
        action = {2: "AUTO.LOITER", 3: "AUTO.RTL", 5: "AUTO.LAND"}.get(int(self.params["GF_ACTION"].value))
        hor, ver = self.params["GF_MAX_HOR_DIST"].value, self.params["GF_MAX_VER_DIST"].value
        if action is None or (hor <= 0 and ver <= 0):
            return None
        return (hor if hor > 0 else math.inf, ver if ver > 0 else math.inf, action)

    def enable_gcs_failsafe(self, timeout_s: float) -> None:
        self.params["NAV_DLL_ACT"].value, self.params["COM_DL_LOSS_T"].value = 1.0, timeout_s

    def spool_factor(self, since_arming_s: float) -> float:
        """PX4 holds the motors at idle for COM_SPOOLUP_TIME after arming (then the setpoint)."""
        return 1.0 if since_arming_s >= self.params["COM_SPOOLUP_TIME"].value else 0.0

    def version(self) -> tuple[int, int]:
        _, caps = super().version()
        return (1 << 24) | (14 << 16) | (0 << 8) | 255, caps  # v1.14.0 release
