"""The ground side of the MAVLink mission protocol: download and upload a vehicle's mission.

Download: MISSION_REQUEST_LIST → MISSION_COUNT → per item MISSION_REQUEST_INT →
MISSION_ITEM_INT → MISSION_ACK.  Upload: MISSION_COUNT → the vehicle's MISSION_REQUEST_INT
(or MISSION_REQUEST) per item, answered with MISSION_ITEM_INT → its MISSION_ACK.  Every
request is retried (``RETRY_S``, ``TRIES`` times) and the whole exchange has a deadline: a
lossy link completes, or fails with one :class:`~gcs_regulator.errors.LinkTimeout` saying
where it stopped.  The vehicle stores an upload only when it is complete.
"""

from __future__ import annotations

import functools
import time

from ..errors import LinkError, LinkTimeout
from ..mission.qgc_plan import CMD_WAYPOINT, FRAME_AMSL, PlanItem, classify, mission_from_items
from .mavlink import mavlink

RETRY_S = 0.5
TRIES = 8
MISSION = mavlink.MAV_MISSION_TYPE_MISSION
MISSION_RESULT_NAMES = {
    v: k
    for k, v in vars(mavlink).items()
    if k.startswith("MAV_MISSION_") and isinstance(v, int) and not k.startswith("MAV_MISSION_TYPE")
}


def _transfer(fn):
    """Mark the link as in a mission transfer of ours while ``fn`` runs: the vehicle's mission
    replies are taken as ours only then (link.gcs.GroundLink._for_us)."""

    @functools.wraps(fn)
    def run(link, *args, **kwargs):
        was = getattr(link, "mission_transfer", False)
        link.mission_transfer = True
        try:
            return fn(link, *args, **kwargs)
        finally:
            link.mission_transfer = was

    return run


def _wait(link, match, timeout_s: float):
    """The first received message for which ``match(msg)`` is true, or None after ``timeout_s``."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        for msg in link.poll(min(max(left, 0.0), 0.05)):
            if match(msg):
                return msg
        if left <= 0:
            return None


def item_from_message(msg) -> PlanItem:
    """MISSION_ITEM_INT (lat/lon ×1e7) or MISSION_ITEM (degrees) → a :class:`PlanItem`."""
    if msg.get_type() == "MISSION_ITEM_INT":
        lat, lon = msg.x / 1e7, msg.y / 1e7
    else:
        lat, lon = float(msg.x), float(msg.y)
    return PlanItem(
        int(msg.command),
        int(msg.frame),
        (float(msg.param1), float(msg.param2), float(msg.param3), float(msg.param4)),
        lat,
        lon,
        float(msg.z),
        int(msg.autocontinue),
    )


@_transfer
def download(link, mission_type: int = MISSION, timeout_s: float = 30.0, say=None) -> list[PlanItem]:
    """The vehicle's stored mission items, in order."""
    ts, tc = link.target_system, link.target_component
    deadline = time.monotonic() + timeout_s
    count = None
    for _ in range(TRIES):
        link.send(link.conn.mav.mission_request_list_encode(ts, tc, mission_type))
        m = _wait(
            link,
            lambda m: m.get_type() == "MISSION_COUNT" and getattr(m, "mission_type", 0) == mission_type,
            RETRY_S * 2,
        )
        if m is not None:
            count = int(m.count)
            break
    if count is None:
        raise LinkTimeout(f"mission download: no MISSION_COUNT after {TRIES} MISSION_REQUEST_LIST")
    items: list[PlanItem] = []
    for seq in range(count):
        got = None
        for _ in range(TRIES):
            if time.monotonic() > deadline:
                raise LinkTimeout(
                    f"mission download: item {seq} of {count} not received within {timeout_s:g} s"
                )
            link.send(link.conn.mav.mission_request_int_encode(ts, tc, seq, mission_type))
            got = _wait(
                link,
                lambda m, s=seq: (
                    m.get_type() in ("MISSION_ITEM_INT", "MISSION_ITEM")
                    and m.seq == s
                    and getattr(m, "mission_type", 0) == mission_type
                ),
                RETRY_S,
            )
            if got is not None:
                break
        if got is None:
            raise LinkTimeout(f"mission download: item {seq} of {count} not received after {TRIES} requests")
        items.append(item_from_message(got))
    link.send(link.conn.mav.mission_ack_encode(ts, tc, mavlink.MAV_MISSION_ACCEPTED, mission_type))
    if say:
        say(f"mission: downloaded {count} items")
    return items


@_transfer
def upload(
    link, items: list[PlanItem], mission_type: int = MISSION, timeout_s: float = 30.0, say=None
) -> None:
    """Store ``items`` on the vehicle (replacing its mission).  Raises unless the vehicle acknowledged it."""
    ts, tc = link.target_system, link.target_component
    n = len(items)
    deadline = time.monotonic() + timeout_s
    last_heard = None

    def send_count():
        link.send(link.conn.mav.mission_count_encode(ts, tc, n, mission_type))

    send_count()
    sent_count_t = time.monotonic()
    highest = -1
    while time.monotonic() < deadline:
        m = _wait(
            link,
            lambda m: (
                m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_ACK")
                and getattr(m, "mission_type", 0) == mission_type
            ),
            RETRY_S,
        )
        if m is None:
            if last_heard is None or time.monotonic() - last_heard > 4 * RETRY_S:
                # nothing heard (the count, or the final ack, was lost): start again from the count
                if time.monotonic() - sent_count_t > 2 * RETRY_S:
                    send_count()
                    sent_count_t = time.monotonic()
            continue
        last_heard = time.monotonic()
        if m.get_type() == "MISSION_ACK":
            if m.type == mavlink.MAV_MISSION_ACCEPTED and (highest == n - 1 or n == 0):
                if say:
                    say(f"mission: uploaded {n} items")
                return
            if m.type != mavlink.MAV_MISSION_ACCEPTED:
                why = link.last_statustext()
                raise LinkError(
                    f"mission upload refused by the vehicle: {MISSION_RESULT_NAMES.get(m.type, m.type)}"
                    + (f" ({why})" if why else "")
                )
            continue  # an old acknowledgement
        seq = int(m.seq)
        if not 0 <= seq < n:
            continue
        highest = max(highest, seq)
        it = items[seq]
        link.send(
            link.conn.mav.mission_item_int_encode(
                ts,
                tc,
                seq,
                it.frame,
                it.command,
                1 if seq == 0 else 0,
                it.autocontinue,
                *it.params,
                int(round(it.lat_deg * 1e7)),
                int(round(it.lon_deg * 1e7)),
                float(it.alt_m),
                mission_type,
            )
        )
    raise LinkTimeout(
        f"mission upload: not acknowledged within {timeout_s:g} s (the vehicle keeps its previous mission)"
    )


def home(link, timeout_s: float = 5.0):
    """The vehicle's HOME_POSITION as ((lat, lon, alt AMSL), home's local position NWU); requested if it is not streamed."""
    m = link.latest.get("HOME_POSITION")
    for _ in range(3):
        if m is not None:
            break
        link.send_command(
            mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAVLINK_MSG_ID_HOME_POSITION, 0, 0, 0, 0, 0, 0
        )
        m = _wait(link, lambda m: m.get_type() == "HOME_POSITION", timeout_s / 3)
    if m is None:
        raise LinkTimeout(
            f"the vehicle sent no HOME_POSITION within {timeout_s:g} s (is its position known?)"
        )
    return (m.latitude / 1e7, m.longitude / 1e7, m.altitude / 1000.0), (float(m.x), -float(m.y), -float(m.z))


def home_item_first(link) -> bool:
    """ArduPilot keeps home as item 0 of its mission (uploads carry it, downloads return it)."""
    hb = link.heartbeat
    return hb is not None and hb.autopilot == mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA


def vehicle_mission(
    link, speed_m_s: float, skip_unsupported: bool = False, vehicle=None, say=None, warn=None
):
    """The vehicle's stored mission as a :class:`~gcs_regulator.mission.core.Mission` about its home
    (``fly --from-vehicle``, ``check --from-vehicle``)."""
    items = download(link, say=say)
    if home_item_first(link) and items:
        items = items[1:]
    if not items:
        raise LinkError(
            "the vehicle has no mission stored (upload one: gcs-regulator mission upload FILE --connect URL)"
        )
    home_lla, _ = home(link)
    return mission_from_items(
        classify(items),
        home_lla,
        f"the vehicle's mission ({link.url})",
        speed_m_s,
        skip_unsupported,
        warn,
        vehicle,
        name="vehicle_mission",
        kind="vehicle",
    )


def with_home_item(link, items: list[PlanItem], home_lat_lon_alt) -> list[PlanItem]:
    """The items as the vehicle stores them: ArduPilot's home item first."""
    if not home_item_first(link):
        return items
    return [PlanItem(CMD_WAYPOINT, FRAME_AMSL[0], (0.0, 0.0, 0.0, 0.0), *home_lat_lon_alt)] + list(items)
