"""What each autopilot stack needs from the ground side (docs/autopilots.md).

One class per stack behind :class:`Profile`: mode numbers, how normalised thrust is read,
which parameters must hold, how long to stream before switching.  :func:`detect` picks
one from the HEARTBEAT's autopilot field.
"""

from __future__ import annotations

import math

from ..errors import LinkError, LinkTimeout
from . import failsafes
from .mavlink import mavlink


class Profile:
    """The built-in vehicle (MAV_AUTOPILOT_GENERIC): OFFBOARD = 1, HOLD = 2, thrust = T / T_max."""

    name = "builtin"
    offboard = (1, 1, 0)  # DO_SET_MODE param1 (custom mode enabled), param2, param3
    hold = (1, 2, 0)
    #: ``--on-loss`` policy → DO_SET_MODE (param1, param2, param3) of the mode fly hands over to
    safe_modes = {"land": ("LAND", (1, 3, 0)), "rtl": ("RTL", (1, 4, 0)), "hold": ("HOLD", (1, 2, 0))}
    pre_stream_s = 0.2
    position_timeout_s = 10.0  # wall seconds to wait for LOCAL_POSITION_NED
    #: modes a landed vehicle refuses to arm in, and the DO_SET_MODE params of one it arms in
    not_armable_modes: tuple = ()
    armable_mode: tuple | None = None

    def __init__(self) -> None:
        self.hover_thrust = None
        #: arming → the motors deliver the commanded thrust (s): the regulator's take-off waits it out
        self.spool_s = 0.0
        #: the stack divides the thrust by cos(tilt) (ArduCopter ATC_ANGLE_BOOST): pre-multiplied out
        self.angle_boost = False

    def prepare(self, link, vehicle, set_params: bool, say) -> None:
        """Read (and possibly set) the parameters the flight depends on; raise LinkError if wrong."""
        self.read_hover_thrust(link, "HOVER_THR", say)

    #: the stack's attitude-loop gains: Vehicle field → the parameters that report it (averaged)
    GAIN_PARAMS: dict[str, tuple[str, ...]] = {
        "attitude_p_roll_pitch_1_s": ("ATT_P_RP",),
        "attitude_p_yaw_1_s": ("ATT_P_Y",),
    }

    def reported_gains(self, link) -> dict[str, tuple[float, str]]:
        """What the vehicle reports of the inner loop the design assumes: field → (value, params)."""
        out = {}
        for fld, names in self.GAIN_PARAMS.items():
            vals = []
            for n in names:
                try:
                    vals.append(link.param_get(n, timeout=1.0))
                except (LinkError, LinkTimeout):
                    pass
            if vals:
                out[fld] = (sum(vals) / len(vals), "/".join(names))
        return out

    def read_optional(self, link, param: str, default: float, say) -> float:
        """A parameter the flight can do without (older stacks lack some): its default then."""
        try:
            return link.param_get(param)
        except (LinkError, LinkTimeout):
            say(f"{self.name}: no {param} from the vehicle; assuming {default:g}")
            return default

    def read_hover_thrust(self, link, param: str, say) -> None:
        """The stack's hover-thrust parameter: the normalised thrust mapped to the weight."""
        self.hover_thrust = link.param_get(param)
        if not 0.0 < self.hover_thrust < 1.0:
            raise LinkError(
                f"{self.name} parameter {param} = {self.hover_thrust:g} is not a hover thrust in (0, 1)"
            )
        say(f"{self.name}: {param} = {self.hover_thrust:.4f}")

    # -- failsafes (docs/safety.md) ----------------------------------------------------------
    def failsafe_settings(self, policy: str) -> list[failsafes.Setting]:
        """The stack parameters that make it act on ``policy`` without a ground station."""
        return [
            failsafes.Setting("GCS_TIMEOUT", failsafes.GCS_LOSS_TIMEOUT_S, "s without a GCS heartbeat"),
            failsafes.Setting("GCS_ACTION", failsafes.BUILTIN_GCS_ACTION[policy], f"GCS lost: {policy}"),
        ]

    def failsafe_unsafe(self, values: dict[str, float], sysid: int = 255) -> str | None:
        if float(values.get("GCS_TIMEOUT", 0.0)) <= 0:
            return "GCS_TIMEOUT = 0: with no ground station the built-in vehicle holds until it is stopped"
        return None

    def fence_settings(self, policy: str, radius_m: float, ceiling_m: float) -> list[failsafes.Setting]:
        """The stack's own fence (a cylinder about home) for ``--set-params``; none on the built-in vehicle."""
        return []

    def configure_failsafes(self, link, policy: str, set_params: bool, say) -> dict:
        """Read the stack's failsafe parameters; with ``set_params`` set them to ``policy`` and read
        them back.  Returns ``{name: value}`` as the vehicle holds them, plus ``unsafe``: why
        they would leave it flying with no ground station (None when safe)."""
        values = self.apply_settings(link, self.failsafe_settings(policy), set_params, say)
        self.extra_failsafes(link, set_params, values, say)
        return {"parameters": values, "unsafe": self.failsafe_unsafe(values, link.source_system)}

    def apply_settings(self, link, settings, set_params: bool, say) -> dict[str, float]:
        """Read each setting's parameter (its type too: PX4 takes a PARAM_SET of that type only);
        with ``set_params`` set the ones that differ and check the value read back.  ``{name:
        value}`` as the vehicle holds them."""
        values: dict[str, float] = {}
        for s in settings:
            values[s.name] = link.param_get(s.name, timeout=5.0)
            if set_params and values[s.name] != s.value:
                got = link.param_set(s.name, s.value, timeout=5.0)
                if abs(got - s.value) > 1e-6 * max(1.0, abs(s.value)):
                    raise LinkError(f"{self.name} refused {s.name} = {s.value:g} (still {got:g})")
                say(f"{self.name}: set {s.name} {values[s.name]:g} -> {got:g} ({s.why})")
                values[s.name] = got
        return values

    def extra_failsafes(self, link, set_params: bool, values: dict, say) -> None:
        """Stack parameters whose wanted value depends on the one read (ArduPilot FS_OPTIONS)."""

    def in_mode(self, hb, name: str) -> bool:
        """The HEARTBEAT shows the vehicle in the mode called ``name`` (the profile's mode names)."""
        return hb is not None and self.mode_name(hb) == name

    def is_offboard(self, hb) -> bool:
        return hb is not None and hb.custom_mode == self.offboard[1]

    def mode_name(self, hb) -> str:
        return (
            {0: "MANUAL", 1: "OFFBOARD", 2: "HOLD", 3: "LAND", 4: "RTL"}.get(
                hb.custom_mode, str(hb.custom_mode)
            )
            if hb
            else "?"
        )

    def thrust(self, thrust_n: float, vehicle, tilt_rad: float = 0.0) -> float:
        """Collective thrust (N, clipped to the vehicle's range) → MAVLink normalised thrust in
        [0, 1]: hover ↦ the hover thrust h, affine about it with the vehicle's incremental gain,
        h (1 + (T/(m g) − 1) / s) (s = ``thrust_slope_ratio``; 1: proportional); with the
        stack's angle boost on, multiplied by the cosine of the current tilt (clamped at 0.1,
        as ArduCopter) that the stack divides by."""
        load = min(max(thrust_n, 0.0), vehicle.max_thrust_n) / vehicle.weight_n
        t = self.hover_thrust * (1.0 + (load - 1.0) / vehicle.thrust_slope_ratio)
        if self.angle_boost:
            t *= max(math.cos(tilt_rad), 0.1)
        return min(max(t, 0.0), 1.0)

    def position_ready(self, link) -> bool:
        return "LOCAL_POSITION_NED" in link.latest


class PX4(Profile):
    """PX4: OFFBOARD main mode 6 (custom_mode 6<<16); setpoints streamed > 2 Hz for ~1 s
    before the switch; raw normalised thrust with hover from MPC_THR_HOVER."""

    name = "px4"
    GAIN_PARAMS = {
        "attitude_p_roll_pitch_1_s": ("MC_ROLL_P", "MC_PITCH_P"),
        "attitude_p_yaw_1_s": ("MC_YAW_P",),
    }
    offboard = (1, 6, 0)
    hold = (1, 4, 3)  # AUTO.LOITER
    safe_modes = {
        "land": ("AUTO.LAND", (1, 4, 6)),
        "rtl": ("AUTO.RTL", (1, 4, 5)),
        "hold": ("AUTO.LOITER", (1, 4, 3)),
    }
    pre_stream_s = 1.2

    def failsafe_settings(self, policy: str) -> list[failsafes.Setting]:
        return failsafes.px4_settings(policy)

    def failsafe_unsafe(self, values: dict[str, float], sysid: int = 255) -> str | None:
        return failsafes.px4_unsafe(values, sysid)

    def fence_settings(self, policy: str, radius_m: float, ceiling_m: float) -> list[failsafes.Setting]:
        return failsafes.px4_fence(policy, radius_m, ceiling_m)

    def prepare(self, link, vehicle, set_params: bool, say) -> None:
        link.param_bytewise = True  # PX4's integer parameters travel bytewise (mavlink_parameters.cpp)
        self.read_hover_thrust(link, "MPC_THR_HOVER", say)
        self.spool_s = self.read_optional(link, "COM_SPOOLUP_TIME", 1.0, say)

    def is_offboard(self, hb) -> bool:
        return hb is not None and (hb.custom_mode >> 16) & 0xFF == 6

    def mode_name(self, hb) -> str:
        if hb is None:
            return "?"
        main, sub = (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF
        return {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 6: "OFFBOARD", 7: "STABILIZED"}.get(
            main,
            {(4, 3): "AUTO.LOITER", (4, 5): "AUTO.RTL", (4, 6): "AUTO.LAND"}.get(
                (main, sub), f"{main}.{sub}"
            ),
        )


class ArduCopter(Profile):
    """ArduPilot Copter: GUIDED (4); thrust is a climb rate unless GUID_OPTIONS bit 3 (8)
    is set, then normalised thrust with hover MOT_THST_HOVER; GUIDED needs a position."""

    name = "ardupilot"
    GAIN_PARAMS = {
        "attitude_p_roll_pitch_1_s": ("ATC_ANG_RLL_P", "ATC_ANG_PIT_P"),
        "attitude_p_yaw_1_s": ("ATC_ANG_YAW_P",),
    }
    position_timeout_s = 90.0  # the EKF needs an origin first (~40 s on a real SITL with simulated GPS)
    offboard = (1, 4, 0)
    hold = (
        1,
        17,
        0,
    )  # BRAKE: LOITER with no pilot throttle descends at full rate (it hit the ground at 2.3 m/s)
    safe_modes = {"land": ("LAND", (1, 9, 0)), "rtl": ("RTL", (1, 6, 0)), "hold": ("BRAKE", (1, 17, 0))}
    #: a landed vehicle left in these modes refuses to arm ("Arm: LAND mode not armable"):
    #: STABILIZE first (DO_SET_MODE params), as after the previous flight's hand-over
    not_armable_modes = (9, 6, 17, 21)
    armable_mode = (1, 0, 0)
    pre_stream_s = 0.2

    def failsafe_settings(self, policy: str) -> list[failsafes.Setting]:
        return failsafes.ardupilot_settings(policy)

    def failsafe_unsafe(self, values: dict[str, float], sysid: int = 255) -> str | None:
        return failsafes.ardupilot_unsafe(values, sysid)

    def fence_settings(self, policy: str, radius_m: float, ceiling_m: float) -> list[failsafes.Setting]:
        return failsafes.ardupilot_fence(policy, radius_m, ceiling_m)

    def extra_failsafes(self, link, set_params: bool, values: dict, say) -> None:
        read = int(link.param_get("FS_OPTIONS", timeout=5.0))
        values["FS_OPTIONS"] = read
        want = failsafes.ardupilot_fs_options(read)
        if set_params and want != read:
            got = int(link.param_set("FS_OPTIONS", want, timeout=5.0))
            if got != want:
                raise LinkError(f"ardupilot refused FS_OPTIONS = {want} (still {got})")
            say(f"ardupilot: set FS_OPTIONS {read} -> {got} (a GCS loss is acted on in BRAKE and LOITER too)")
            values["FS_OPTIONS"] = got
        self.gcs_sysid(link, set_params, values, say)

    def gcs_sysid(self, link, set_params: bool, values: dict, say) -> None:
        """The ground station whose heartbeat the GCS failsafe watches: fly's system id."""
        for i, name in enumerate(failsafes.ARDUPILOT_GCS_SYSID_PARAMS):
            try:
                read = int(link.param_get(name, timeout=2.0 if i == 0 else 5.0))
            except LinkTimeout:
                continue
            values[name] = read
            if set_params and read != link.source_system:
                got = int(link.param_set(name, link.source_system, timeout=5.0))
                if got != link.source_system:
                    raise LinkError(f"ardupilot refused {name} = {link.source_system} (still {got})")
                say(f"ardupilot: set {name} {read} -> {got} (the GCS failsafe watches fly's heartbeat)")
                values[name] = got
            return

    ARMING_DELAY_S = 2.0
    MODES = {
        0: "STABILIZE",
        2: "ALT_HOLD",
        3: "AUTO",
        4: "GUIDED",
        5: "LOITER",
        6: "RTL",
        9: "LAND",
        16: "POSHOLD",
        17: "BRAKE",
        20: "GUIDED_NOGPS",
    }

    def prepare(self, link, vehicle, set_params: bool, say) -> None:
        opts = int(link.param_get("GUID_OPTIONS"))
        if not opts & 8:
            if not set_params:
                raise LinkError(
                    f"ArduPilot GUID_OPTIONS = {opts}: bit 3 (8) is clear, so SET_ATTITUDE_TARGET thrust would be read as a climb rate; "
                    f"set GUID_OPTIONS = {opts | 8} or rerun with --set-params"
                )
            new = int(link.param_set("GUID_OPTIONS", opts | 8))
            if not new & 8:
                raise LinkError(f"ArduPilot refused GUID_OPTIONS = {opts | 8} (still {new})")
            say(f"ardupilot: set GUID_OPTIONS {opts} -> {new} (thrust is normalised thrust)")
        self.read_hover_thrust(link, "MOT_THST_HOVER", say)
        # motors stopped for ARMING_DELAY_SEC (2 s, compiled in) after arming, then MOT_SPOOL_TIME to full
        self.spool_s = self.ARMING_DELAY_S + self.read_optional(link, "MOT_SPOOL_TIME", 0.5, say)
        boost = int(self.read_optional(link, "ATC_ANGLE_BOOST", 1.0, say))
        if boost and set_params:
            boost = int(link.param_set("ATC_ANGLE_BOOST", 0))
            say(
                f"ardupilot: set ATC_ANGLE_BOOST 1 -> {boost} (the regulator's thrust is already along the body axis)"
            )
        self.angle_boost = bool(boost)
        if self.angle_boost:
            say(
                "ardupilot: ATC_ANGLE_BOOST = 1: ArduCopter divides the thrust by cos(tilt); fly multiplies it back out"
            )

    def mode_name(self, hb) -> str:
        return self.MODES.get(hb.custom_mode, str(hb.custom_mode)) if hb else "?"


PROFILES = {"builtin": Profile, "px4": PX4, "ardupilot": ArduCopter}


def detect(heartbeat) -> Profile:
    """Profile from the HEARTBEAT autopilot field: PX4 (12), ArduPilot (3), else builtin."""
    if heartbeat.autopilot == mavlink.MAV_AUTOPILOT_PX4:
        return PX4()
    if heartbeat.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA:
        return ArduCopter()
    return Profile()
