"""The face a vehicle shows on the wire: autopilot id, modes, parameters, rules.

One class per autopilot stack behind one interface (:class:`Personality`); the vehicle
core (:mod:`sim.vehicle`) asks it and never tests which stack it is.  The physics are the
same for every personality.

Behaviours the core implements: ``manual`` (motors idle/level, sits on the ground),
``offboard`` (follows SET_ATTITUDE_TARGET), ``hold`` (level, brake and hold position and
altitude), ``land`` (descend, disarm on touchdown).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from gcs_regulator.link.mavlink import mavlink


#: the vehicle fields a stack's parameters set (tilt limit, angle P roll/pitch and yaw, rate P roll/pitch and yaw)
INNER_LOOP_FIELDS = (
    "tilt_limit_rad",
    "attitude_p_roll_pitch_1_s",
    "attitude_p_yaw_1_s",
    "rate_p_roll_pitch_1_s",
    "rate_p_yaw_1_s",
)


def physics_param_table(names: tuple[str, ...], tilt_scale: float) -> dict[str, tuple[str, float]]:
    """A stack's parameter names for :data:`INNER_LOOP_FIELDS` → (vehicle field, scale to SI)."""
    return dict(zip(names, zip(INNER_LOOP_FIELDS, (tilt_scale, 1.0, 1.0, 1.0, 1.0))))


#: the normalised thrust at which every face's vehicle hovers, as the stacks' users expect it
#: (ArduPilot documents MOT_THST_HOVER within 0.125–0.6875; PX4 SIH hovers at 0.49): thrust 1
#: means 1/0.4 = 2.5 × the weight (clipped at the model's own maximum).  The paper's model
#: itself (thrust-to-weight 27, hover at 0.037 of its maximum) is unchanged, and so is
#: everything ``reproduce`` computes: only what the normalised thrust on the wire means.
FACE_HOVER_THRUST = 0.4


@dataclass
class Param:
    """One parameter; a PARAM_SET outside [lo, hi] (or not finite) is refused, as the stacks do."""

    value: float
    readonly: bool = False
    type: int = mavlink.MAV_PARAM_TYPE_REAL32
    lo: float = -1e7
    hi: float = 1e7


def time_param(value: float) -> Param:
    """A duration parameter (s): 0 … 10 000."""
    return Param(value, lo=0.0, hi=1e4)


def fraction_param(value: float, readonly: bool = False) -> Param:
    """A normalised thrust: 0 … 1."""
    return Param(value, readonly=readonly, lo=0.0, hi=1.0)


class Personality:
    """The builtin personality (MAV_AUTOPILOT_GENERIC, its own small mode table).

    Subclasses override the class attributes and the hooks below.
    """

    name = "builtin"
    autopilot = mavlink.MAV_AUTOPILOT_GENERIC
    #: mode name → (custom_mode, behaviour)
    modes = {
        "MANUAL": (0, "manual"),
        "OFFBOARD": (1, "offboard"),
        "HOLD": (2, "hold"),
        "LAND": (3, "land"),
        "RTL": (4, "rtl"),
    }
    boot_mode = "MANUAL"
    failsafe_mode = "HOLD"
    land_mode = "LAND"
    rtl_mode = "RTL"
    offboard_mode = "OFFBOARD"
    #: the estimator-health message the face streams (ArduPilot: EKF_STATUS_REPORT)
    health_message = "ESTIMATOR_STATUS"
    #: a lost GPS fix or a failed estimator: this long (s) after it the stack's own estimator
    #: failsafe takes the vehicle to its land mode (ArduCopter FS_EKF_ACTION 1, PX4's position
    #: loss: 1 s on their faces); the generic vehicle has none — fly's guard is what lands it
    estimator_failsafe_s = math.inf
    #: MAV_CMD_NAV_TAKEOFF climbs in this mode
    takeoff_mode = "HOLD"
    #: disarming (a landing's end) leaves the mode as it is (ArduCopter stays in LAND) or returns to boot_mode
    keeps_mode_when_disarmed = False
    #: REQUEST_DATA_STREAM's groups (MAV_DATA_STREAM → the messages whose rate it sets); empty: the
    #: request is ignored (PX4's MAVLink module has no handler for it)
    data_stream_groups: dict = {}
    #: MAV_CMD_SET_MESSAGE_INTERVAL puts a stream with another's interval on that one's schedule
    #: (ArduPilot's deferred-message buckets: one phase per interval) instead of starting it anew
    streams_share_phase = False
    #: integer parameters' values travel bytewise in PARAM_VALUE's float (PX4), else cast (ArduPilot)
    param_bytewise = False

    def __init__(self, vehicle, hover_param_error: float = 0.0) -> None:
        v = vehicle
        #: the thrust that truly balances gravity (normalised); the physics use this one
        self.true_hover_thrust = FACE_HOVER_THRUST
        #: what the hover-thrust parameter reports: (1 + error) × the truth (a mistuned vehicle)
        self.reported_hover_thrust = (1.0 + hover_param_error) * FACE_HOVER_THRUST
        self.params: dict[str, Param] = {
            "ATT_P_RP": Param(v.attitude_p_roll_pitch_1_s),
            "RATE_P_RP": Param(v.rate_p_roll_pitch_1_s),
            "ATT_P_Y": Param(v.attitude_p_yaw_1_s),
            "RATE_P_Y": Param(v.rate_p_yaw_1_s),
            "TILT_MAX_DEG": Param(math.degrees(v.tilt_limit_rad)),
            "SP_TIMEOUT": time_param(0.5),
            "HOVER_THR": fraction_param(self.reported_hover_thrust, readonly=True),
            "GCS_TIMEOUT": time_param(0.0),
            "MIS_TAKEOFF_ALT": Param(
                2.5, lo=0.0, hi=1000.0
            ),  # NAV_TAKEOFF's default height (as PX4: MAVSDK sets it)
            "GCS_ACTION": Param(
                1.0, type=mavlink.MAV_PARAM_TYPE_INT8, lo=1, hi=3
            ),  # 1 hold, 2 land, 3 return
        }

    # -- parameters that feed the physics -------------------------------------------------
    #: parameter name → Vehicle field (and a scale from parameter to field units)
    physics_params = {
        "ATT_P_RP": ("attitude_p_roll_pitch_1_s", 1.0),
        "RATE_P_RP": ("rate_p_roll_pitch_1_s", 1.0),
        "ATT_P_Y": ("attitude_p_yaw_1_s", 1.0),
        "RATE_P_Y": ("rate_p_yaw_1_s", 1.0),
        "TILT_MAX_DEG": ("tilt_limit_rad", math.pi / 180.0),
    }

    def setpoint_timeout_s(self) -> float:
        return self.params["SP_TIMEOUT"].value

    # -- the GCS-loss failsafe (off by default, like the stacks) ---------------------------
    def gcs_loss(self) -> tuple[float, str] | None:
        """(timeout s, the mode it switches to) when the GCS-loss failsafe is on, else None."""
        t = self.params["GCS_TIMEOUT"].value
        mode = {1: self.failsafe_mode, 2: self.land_mode, 3: self.rtl_mode}[
            int(self.params["GCS_ACTION"].value)
        ]
        return (t, mode) if t > 0 else None

    def gcs_loss_mode(self, mode: str, core) -> str | None:
        """The mode the GCS-loss failsafe goes to from where the vehicle is (None: it stays)."""
        return mode

    def watches_gcs(self, sysid: int) -> bool:
        """Whether a GCS heartbeat from system ``sysid`` keeps the GCS-loss failsafe quiet (any)."""
        return True

    def offboard_loss_mode(self) -> str:
        """The mode an offboard setpoint loss goes to (the builtin face: its hold)."""
        return self.failsafe_mode

    def enable_gcs_failsafe(self, timeout_s: float) -> None:
        """Turn the GCS-loss failsafe on through the stack's own parameters."""
        self.params["GCS_TIMEOUT"].value = timeout_s

    # -- modes -----------------------------------------------------------------------------
    def behaviour(self, mode: str) -> str:
        return self.modes[mode][1]

    def heartbeat_modes(self, mode: str, armed: bool) -> tuple[int, int]:
        """(base_mode, custom_mode) for HEARTBEAT."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavlink.MAV_MODE_FLAG_STABILIZE_ENABLED
        if self.behaviour(mode) == "offboard":
            base |= mavlink.MAV_MODE_FLAG_GUIDED_ENABLED
        if armed:
            base |= mavlink.MAV_MODE_FLAG_SAFETY_ARMED
        return base, self.modes[mode][0]

    #: what MAVSDK (and QGroundControl's generic firmware plugin) send to a generic autopilot:
    #: PX4's main mode numbers in DO_SET_MODE param2 — OFFBOARD 6, POSCTL 3, AUTO 4 (LOITER 3, LAND 6)
    PX4_MODE_ALIASES = {(6, 0): "OFFBOARD", (4, 3): "HOLD", (4, 6): "LAND", (4, 5): "RTL"}

    def mode_from_custom(self, custom_mode: int, sub_mode: int = 0) -> str | None:
        """Mode name from MAV_CMD_DO_SET_MODE param2 (and param3) or SET_MODE custom_mode; the
        builtin face also takes PX4's main/sub mode numbers, which MAVSDK sends (offboard.start)."""
        for name, (num, _) in self.modes.items():
            if num == int(custom_mode):
                return name
        if self.name == "builtin":
            return self.PX4_MODE_ALIASES.get((int(custom_mode), int(sub_mode)))
        return None

    def takeoff_altitude_m(self) -> float:
        """NAV_TAKEOFF without a usable altitude climbs this high above home (m)."""
        return self.params["MIS_TAKEOFF_ALT"].value if "MIS_TAKEOFF_ALT" in self.params else 2.5

    def mode_from_set_mode(self, custom_mode: int) -> str | None:
        """Mode name from a SET_MODE message's custom_mode."""
        return self.mode_from_custom(custom_mode)

    def fence(self) -> tuple[float, float, str] | None:
        """(radius m, ceiling m about home, the breach mode) of the stack's fence, None when off."""
        return None

    def can_arm(self, core) -> tuple[bool, str]:
        return True, ""

    def on_setpoint_loss(self, core) -> None:
        """Offboard setpoints stopped for :meth:`setpoint_timeout_s`: the offboard-loss mode
        (the builtin face: level, brake, hold), reported, returning only when asked."""
        mode = self.offboard_loss_mode()
        core.set_mode(mode, f"setpoint lost {self.setpoint_timeout_s():g}s: {mode}")

    def rate_mask(self, type_mask: int) -> tuple[bool, bool, bool]:
        """Which body-rate fields of SET_ATTITUDE_TARGET are used (each by its own bit)."""
        return (
            not type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE,
            not type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE,
            not type_mask & mavlink.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE,
        )

    def can_enter(self, mode: str, core) -> tuple[int, str]:
        """May the vehicle switch to ``mode`` now?  (MAV_RESULT, reason); a refusal's reason
        goes out in a STATUSTEXT (50 characters)."""
        if self.behaviour(mode) in ("offboard", "hold") and not core.armed:
            return mavlink.MAV_RESULT_DENIED, "not armed"
        return mavlink.MAV_RESULT_ACCEPTED, ""

    # -- setpoints -------------------------------------------------------------------------
    def accepts_target(self, msg, core) -> tuple[bool, str]:
        """Is this SET_ATTITUDE_TARGET followed?  (False, reason) drops it."""
        return True, ""

    def thrust_newton(self, thrust: float, core) -> float:
        """MAVLink normalised thrust (0..1) → collective thrust (N): see :meth:`thrust_curve`."""
        return self.thrust_curve(thrust, core.vehicle)

    def thrust_curve(self, thrust: float, v) -> float:
        """The vehicle's thrust curve: the true hover thrust h ↦ the weight, W (T_n / h)^s —
        proportional for the vehicle's ``thrust_slope_ratio`` s = 1 (the default), else with
        the incremental gain s W / h at hover (identified: a real ArduCopter SITL ≈ 1, PX4 SIH
        0.72) — clipped at the model's maximum thrust."""
        t = min(max(thrust, 0.0), 1.0)
        return min(v.weight_n * (t / self.true_hover_thrust) ** v.thrust_slope_ratio, v.max_thrust_n)

    def position_available(self, core) -> bool:
        return True

    def spool_factor(self, since_arming_s: float) -> float:
        """The fraction of the commanded thrust the motors deliver this long after arming."""
        return 1.0

    def attitude_target_thrust(self, setpoint, core):
        """The attitude target's setpoint as the stack applies it (ArduCopter: its angle boost)."""
        return setpoint

    def target_ok(self, target_system: int, target_component: int, core) -> bool:
        """Messages addressed to us: our ids or 0 (broadcast)."""
        return target_system in (0, core.system_id) and target_component in (0, core.component_id)

    def version(self) -> tuple[int, int]:
        """(flight_sw_version, capabilities) for AUTOPILOT_VERSION."""
        caps = (
            mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | mavlink.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
            | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT
            | mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT
        )
        return (0 << 24) | (1 << 16) | (0 << 8) | 255, caps
