"""What each autopilot stack needs from the ground side (docs/autopilots.md).

One class per stack behind :class:`Profile`: mode numbers, how normalised thrust is read,
which parameters must hold, how long to stream before switching.  :func:`detect` picks
one from the HEARTBEAT's autopilot field.
"""

from __future__ import annotations

from ..errors import LinkError
from .mavlink import mavlink


class Profile:
    """The built-in vehicle (MAV_AUTOPILOT_GENERIC): OFFBOARD = 1, HOLD = 2, thrust = T / T_max."""

    name = "builtin"
    offboard = (1, 1, 0)  # DO_SET_MODE param1 (custom mode enabled), param2, param3
    hold = (1, 2, 0)
    pre_stream_s = 0.2
    position_timeout_s = 10.0  # wall seconds to wait for LOCAL_POSITION_NED

    def __init__(self) -> None:
        self.hover_thrust = None

    def prepare(self, link, vehicle, set_params: bool, say) -> None:
        """Read (and possibly set) the parameters the flight depends on; raise LinkError if wrong."""
        self.read_hover_thrust(link, "HOVER_THR", say)

    def read_hover_thrust(self, link, param: str, say) -> None:
        """The stack's hover-thrust parameter: the normalised thrust mapped to the weight."""
        self.hover_thrust = link.param_get(param)
        if not 0.0 < self.hover_thrust < 1.0:
            raise LinkError(f"{self.name} parameter {param} = {self.hover_thrust:g} is not a hover thrust in (0, 1)")
        say(f"{self.name}: {param} = {self.hover_thrust:.4f}")

    def is_offboard(self, hb) -> bool:
        return hb is not None and hb.custom_mode == self.offboard[1]

    def mode_name(self, hb) -> str:
        return {0: "MANUAL", 1: "OFFBOARD", 2: "HOLD", 3: "LAND"}.get(hb.custom_mode, str(hb.custom_mode)) if hb else "?"

    def thrust(self, thrust_n: float, vehicle) -> float:
        """Collective thrust (N) → MAVLink normalised thrust: linear, hover ↦ the hover thrust."""
        return min(max(thrust_n / vehicle.weight_n * self.hover_thrust, 0.0), 1.0)

    def position_ready(self, link) -> bool:
        return "LOCAL_POSITION_NED" in link.latest


class PX4(Profile):
    """PX4: OFFBOARD main mode 6 (custom_mode 6<<16); setpoints streamed > 2 Hz for ~1 s
    before the switch; raw normalised thrust with hover from MPC_THR_HOVER."""

    name = "px4"
    offboard = (1, 6, 0)
    hold = (1, 4, 3)  # AUTO.LOITER
    pre_stream_s = 1.2

    def prepare(self, link, vehicle, set_params: bool, say) -> None:
        self.read_hover_thrust(link, "MPC_THR_HOVER", say)

    def is_offboard(self, hb) -> bool:
        return hb is not None and (hb.custom_mode >> 16) & 0xFF == 6

    def mode_name(self, hb) -> str:
        if hb is None:
            return "?"
        main, sub = (hb.custom_mode >> 16) & 0xFF, (hb.custom_mode >> 24) & 0xFF
        return {1: "MANUAL", 2: "ALTCTL", 3: "POSCTL", 6: "OFFBOARD", 7: "STABILIZED"}.get(main, {(4, 3): "AUTO.LOITER", (4, 6): "AUTO.LAND"}.get((main, sub), f"{main}.{sub}"))


class ArduCopter(Profile):
    """ArduPilot Copter: GUIDED (4); thrust is a climb rate unless GUID_OPTIONS bit 3 (8)
    is set, then normalised thrust with hover MOT_THST_HOVER; GUIDED needs a position."""

    name = "ardupilot"
    position_timeout_s = 90.0  # the EKF needs an origin first (~40 s on a real SITL with simulated GPS)
    offboard = (1, 4, 0)
    hold = (1, 5, 0)  # LOITER
    pre_stream_s = 0.2
    MODES = {0: "STABILIZE", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL", 9: "LAND", 16: "POSHOLD", 17: "BRAKE", 20: "GUIDED_NOGPS"}

    def prepare(self, link, vehicle, set_params: bool, say) -> None:
        opts = int(link.param_get("GUID_OPTIONS"))
        if not opts & 8:
            if not set_params:
                raise LinkError(f"ArduPilot GUID_OPTIONS = {opts}: bit 3 (8) is clear, so SET_ATTITUDE_TARGET thrust would be read as a climb rate; "
                                f"set GUID_OPTIONS = {opts | 8} or rerun with --set-params")
            new = int(link.param_set("GUID_OPTIONS", opts | 8))
            if not new & 8:
                raise LinkError(f"ArduPilot refused GUID_OPTIONS = {opts | 8} (still {new})")
            say(f"ardupilot: set GUID_OPTIONS {opts} -> {new} (thrust is normalised thrust)")
        self.read_hover_thrust(link, "MOT_THST_HOVER", say)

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
