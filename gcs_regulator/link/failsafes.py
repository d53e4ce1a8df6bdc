"""The stacks' own failsafes for a ground-side regulator, by policy (docs/safety.md).

``fly --on-loss {land,rtl,hold}`` names what the vehicle must do when the ground side stops:
the process is killed, the link drops, the loop hangs.  This module owns, per stack, which
parameters carry that (values from the stacks' own parameter definitions: ArduCopter
``Parameters.cpp`` / ``events.cpp``, PX4 v1.16 ``commander_params.c``) and which values
leave a vehicle flying with no ground station.  Pure tables and rules: the link shell
(:mod:`.profiles`) reads, sets and reads back.
"""

from __future__ import annotations

from dataclasses import dataclass

POLICIES = ("land", "rtl", "hold")

#: the ground station's HEARTBEAT rate while fly runs (Hz; link.gcs, the link budget counts it)
GCS_HEARTBEAT_HZ = 20.0
#: ArduCopter FS_GCS_TIMEOUT (its parameter table documents 2–120 s; events.cpp takes any value):
#: fly killed or frozen, the vehicle flies on in GUIDED without braking until this has passed
#: (the fault campaigns measured 1.8–5.9 m of drift with 3 s at the missions' speeds, up to 3.2 m
#: with 1 s), so it is as short as the heartbeat allows — 0.5 s is ten heartbeats, which a link
#: losing 30 % of its packets loses all in a row about once in 170 000; an uplink silent that
#: long has left the loop without setpoints anyway
GCS_LOSS_TIMEOUT_S = 0.5
#: ArduCopter GUID_TIMEOUT: an attitude target this old and GUIDED levels and holds its climb rate
GUIDED_TIMEOUT_S = 1.0
#: PX4 COM_OF_LOSS_T: offboard setpoints this old and PX4 leaves OFFBOARD (its default 1 s): 0.5 s is
#: 25 setpoints of the 50 Hz loop (12 at 25 Hz), the drift until PX4 brakes halved
OFFBOARD_LOSS_S = 0.5
#: PX4 COM_DL_LOSS_T: no GCS heartbeat this long and NAV_DLL_ACT acts (PX4's minimum is 5 s)
PX4_DATALINK_LOSS_S = 5.0
#: PX4 EKF2_NOAID_TOUT (µs): dead reckoning with nothing constraining the velocity this long and
#: EKF2 declares the horizontal position invalid (default 5 s; minimum 0.5 s).  After a lost GPS
#: PX4's AUTO.LAND flies its position controller on the drifting estimate until then — on SIH
#: v1.16 it tilted the vehicle up to 10° chasing it, 4.5–5.5 m of drift in the truth; with 1 s
#: the land descends level at once (1.4 m; docs/safety.md)
PX4_NO_AIDING_TIMEOUT_US = 1_000_000

#: ArduCopter FS_GCS_ENABLE: 1 RTL, 5 Land, 7 Brake or Land (0: disabled, the default)
ARDUPILOT_FS_GCS = {"land": 5, "rtl": 1, "hold": 7}
#: ArduCopter FS_OPTIONS bit 4 (16, set by default): "continue if in pilot controlled modes on
#: GCS failsafe" — BRAKE and LOITER are such modes (ModeBrake::is_autopilot() is false), so a
#: vehicle handed over to BRAKE would ignore the GCS loss; bit 1 (2): continue in AUTO
ARDUPILOT_FS_OPTIONS_CLEAR = 16 | 2
#: ArduCopter FENCE_ACTION: 1 RTL or Land, 2 Land, 4 Brake or Land
ARDUPILOT_FENCE_ACTION = {"land": 2, "rtl": 1, "hold": 4}
#: PX4 COM_OBL_RC_ACT (offboard loss): 3 Return, 4 Land, 5 Hold
PX4_OFFBOARD_LOSS_ACT = {"land": 4, "rtl": 3, "hold": 5}
#: PX4 NAV_DLL_ACT (GCS link loss): 2 Return, 3 Land — ``hold`` lands after COM_DL_LOSS_T:
#: offboard loss holds first (COM_OBL_RC_ACT 5), the link loss then lands
PX4_DATALINK_LOSS_ACT = {"land": 3, "rtl": 2, "hold": 3}
#: PX4 GF_ACTION: 2 Hold, 3 Return, 5 Land
PX4_FENCE_ACTION = {"land": 5, "rtl": 3, "hold": 2}
#: the built-in vehicle's GCS_ACTION: 1 hold, 2 land, 3 return (sim.personality)
BUILTIN_GCS_ACTION = {"hold": 1, "land": 2, "rtl": 3}
#: the stacks' smallest fences (m): ArduCopter FENCE_RADIUS >= 30, FENCE_ALT_MAX >= 10
ARDUPILOT_FENCE_MIN_RADIUS_M = 30.0
ARDUPILOT_FENCE_MIN_ALT_M = 10.0


@dataclass(frozen=True)
class Setting:
    """One stack parameter: the value the policy wants and why."""

    name: str
    value: float
    why: str


def ardupilot_settings(policy: str) -> list[Setting]:
    """ArduCopter's GCS failsafe for ``policy`` (FS_OPTIONS is computed from its read value)."""
    return [
        Setting("FS_GCS_ENABLE", ARDUPILOT_FS_GCS[policy], f"GCS heartbeat lost: {policy}"),
        Setting("FS_GCS_TIMEOUT", GCS_LOSS_TIMEOUT_S, "s without a GCS heartbeat"),
        Setting("GUID_TIMEOUT", GUIDED_TIMEOUT_S, "s without an attitude target: level and hold"),
    ]


def px4_settings(policy: str) -> list[Setting]:
    """PX4's offboard-loss and datalink-loss failsafes for ``policy``."""
    return [
        Setting("COM_OF_LOSS_T", OFFBOARD_LOSS_S, "s without offboard setpoints"),
        Setting("COM_OBL_RC_ACT", PX4_OFFBOARD_LOSS_ACT[policy], f"offboard lost: {policy}"),
        Setting("NAV_DLL_ACT", PX4_DATALINK_LOSS_ACT[policy], "GCS heartbeat lost: land/return"),
        Setting("COM_DL_LOSS_T", PX4_DATALINK_LOSS_S, "s without a GCS heartbeat"),
        Setting(
            "EKF2_NOAID_TOUT",
            PX4_NO_AIDING_TIMEOUT_US,
            "us of unaided dead reckoning: a lost GPS lands level",
        ),
    ]


def ardupilot_fs_options(read: int) -> int:
    """FS_OPTIONS with the bits cleared that let a GCS loss be ignored where fly leaves the vehicle."""
    return int(read) & ~ARDUPILOT_FS_OPTIONS_CLEAR


#: ArduCopter's "my ground station" system id: the GCS failsafe watches heartbeats from it only
#: (MAV_GCS_SYSID from 4.7, SYSID_MYGCS before)
ARDUPILOT_GCS_SYSID_PARAMS = ("MAV_GCS_SYSID", "SYSID_MYGCS")


def ardupilot_unsafe(values: dict[str, float], sysid: int = 255) -> str | None:
    """Why ArduCopter's failsafes (as read) would leave it flying with no ground station, or None
    (``sysid``: the ground station's own system id)."""
    for name in ARDUPILOT_GCS_SYSID_PARAMS:
        if name in values and int(values[name]) != sysid:
            return (
                f"{name} = {int(values[name])}: the GCS failsafe watches that station's heartbeat, not "
                f"fly's (system {sysid}), and never fires when fly stops"
            )
    fs = int(values.get("FS_GCS_ENABLE", 0))
    if fs == 0:
        return "FS_GCS_ENABLE = 0: with no ground station ArduCopter stays armed in GUIDED and drifts"
    opts = int(values.get("FS_OPTIONS", 0))
    if opts & 16:
        return (
            f"FS_OPTIONS = {opts}: bit 4 (16) ignores the GCS loss in BRAKE and LOITER, "
            "where fly hands the vehicle over"
        )
    return None


def px4_unsafe(values: dict[str, float], sysid: int = 255) -> str | None:
    """Why PX4's failsafes (as read) would leave it flying with no ground station, or None."""
    if float(values.get("COM_OF_LOSS_T", 1.0)) <= 0:
        return f"COM_OF_LOSS_T = {values['COM_OF_LOSS_T']:g}: offboard loss is never detected"
    act = int(values.get("NAV_DLL_ACT", 0))
    if act == 0:
        return "NAV_DLL_ACT = 0: with no ground station PX4 holds in the air until its battery fails"
    return None


def fence_box(corner_lo_m, corner_hi_m) -> tuple[float, float]:
    """(radius from home, ceiling above home) of the cylinder about home that holds a box (m, NWU
    about home): the stacks' own fences are cylinders about home."""
    lo = [float(v) for v in corner_lo_m]
    hi = [float(v) for v in corner_hi_m]
    radius = max((max(abs(lo[0]), abs(hi[0])) ** 2 + max(abs(lo[1]), abs(hi[1])) ** 2) ** 0.5, 0.0)
    return radius, max(hi[2], 0.0)


def ardupilot_fence(policy: str, radius_m: float, ceiling_m: float) -> list[Setting]:
    """ArduCopter's circle + ceiling fence (FENCE_TYPE 3) about home, no tighter than it allows."""
    return [
        Setting("FENCE_TYPE", 3, "ceiling and circle about home"),
        Setting("FENCE_RADIUS", round(max(radius_m, ARDUPILOT_FENCE_MIN_RADIUS_M), 1), "m from home"),
        Setting("FENCE_ALT_MAX", round(max(ceiling_m, ARDUPILOT_FENCE_MIN_ALT_M), 1), "m above home"),
        Setting("FENCE_ACTION", ARDUPILOT_FENCE_ACTION[policy], f"fence breached: {policy}"),
        Setting("FENCE_ENABLE", 1, "the fence on"),
    ]


def px4_fence(policy: str, radius_m: float, ceiling_m: float) -> list[Setting]:
    """PX4's geofence (GF_MAX_HOR_DIST / GF_MAX_VER_DIST about home) and its action."""
    return [
        Setting("GF_MAX_HOR_DIST", round(radius_m, 1), "m from home"),
        Setting("GF_MAX_VER_DIST", round(ceiling_m, 1), "m above home"),
        Setting("GF_ACTION", PX4_FENCE_ACTION[policy], f"fence breached: {policy}"),
    ]
