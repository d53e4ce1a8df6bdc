"""Where the vehicle is, as its stack says: whether it stands on the ground, and its home
(a geodetic mission — a plan, coordinates — is flown about it)."""

from __future__ import annotations

from ..errors import LinkTimeout
from ..link import missions
from ..link.mavlink import mavlink
from ..mission.qgc_plan import with_home


def landed_state(link) -> int | None:
    """The stack's EXTENDED_SYS_STATE landed_state (asked for at 2 Hz, 1.5 s to come), or None."""
    if "EXTENDED_SYS_STATE" not in link.latest:
        link.set_message_interval(mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE, 2.0)
        try:
            link.wait_for(("EXTENDED_SYS_STATE",), timeout=1.5)
        except LinkTimeout:
            return None
    state = int(link.latest["EXTENDED_SYS_STATE"].landed_state)
    return state if state != mavlink.MAV_LANDED_STATE_UNDEFINED else None


def place_geodetic(mission, link, max_home_distance_m: float, event):
    """The geodetic ``mission`` in the vehicle's local frame, about the vehicle's own home;
    refused (InputError) when its home is farther than ``max_home_distance_m`` from it."""
    home_lla, home_local = missions.home(link)
    placed = with_home(mission, home_lla, home_local, max_home_distance_m).in_vehicle_frame()
    event(
        "placed",
        f"geodetic mission about the vehicle's home {home_lla[0]:.7f}, {home_lla[1]:.7f}, {home_lla[2]:.1f} m "
        f"(local {home_local[0]:.2f}, {home_local[1]:.2f}, {home_local[2]:.2f} m NWU)",
    )
    return placed
