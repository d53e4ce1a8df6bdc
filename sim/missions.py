"""The built-in vehicle's side of the MAVLink mission protocol (upload, download, clear, current).

Upload (GCS → vehicle): MISSION_COUNT → the vehicle requests every item with
MISSION_REQUEST_INT (re-requesting one that does not arrive within ``RETRY_S`` of vehicle
time, at most ``MAX_RETRIES`` times) → MISSION_ITEM_INT (or the older MISSION_ITEM) →
MISSION_ACK.  The new list replaces the stored one only when the last item has arrived: an
upload that stalls is cancelled (MISSION_ACK ``MAV_MISSION_OPERATION_CANCELLED``) and the
previous mission stays — never a half-stored mission.

Download (vehicle → GCS): MISSION_REQUEST_LIST → MISSION_COUNT; MISSION_REQUEST_INT →
MISSION_ITEM_INT (MISSION_REQUEST → MISSION_ITEM).  MISSION_CLEAR_ALL empties a list;
MISSION_SET_CURRENT sets the current item; MISSION_CURRENT is sent once a second.  The
three lists (mission, fence, rally) are kept apart by ``mission_type``.
"""

from __future__ import annotations

from dataclasses import dataclass

from gcs_regulator.link.mavlink import mavlink

RETRY_S = 0.5
MAX_RETRIES = 10
CURRENT_PERIOD_S = 1.0


@dataclass(frozen=True)
class StoredItem:
    """One item as MISSION_ITEM_INT carries it."""

    frame: int
    command: int
    autocontinue: int
    params: tuple[float, float, float, float]
    x: int
    y: int
    z: float


def stored(msg) -> StoredItem:
    if msg.get_type() == "MISSION_ITEM":  # lat/lon in degrees as floats
        x, y = int(round(msg.x * 1e7)), int(round(msg.y * 1e7))
    else:
        x, y = int(msg.x), int(msg.y)
    return StoredItem(
        int(msg.frame),
        int(msg.command),
        int(msg.autocontinue),
        (msg.param1, msg.param2, msg.param3, msg.param4),
        x,
        y,
        float(msg.z),
    )


class MissionServer:
    """The mission lists of one vehicle and the exchange that fills and reads them.

    ``core`` is the vehicle: it provides ``send(msg)``, ``conn.mav`` (the encoder) and ``t``
    (vehicle time, s); :meth:`handle` takes every MISSION_* message, :meth:`tick` runs the
    retries and the MISSION_CURRENT broadcast."""

    def __init__(self, core) -> None:
        self.core = core
        self.lists: dict[int, list[StoredItem]] = {0: [], 1: [], 2: []}
        self.current = 0
        self.upload: dict | None = None
        self.counters = {"uploads": 0, "uploads_cancelled": 0, "downloads": 0, "re_requests": 0}
        self._last_current_t = -1e9

    @property
    def mav(self):
        return self.core.conn.mav

    def handle(self, msg) -> bool:
        """Handle a MISSION_* message; False when it is not one of the protocol's."""
        h = getattr(self, "on_" + msg.get_type(), None)
        if h is None:
            return False
        h(msg)
        return True

    # -- upload -------------------------------------------------------------------------
    def on_MISSION_COUNT(self, msg) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype not in self.lists:
            self._ack(msg, mavlink.MAV_MISSION_UNSUPPORTED, mtype)
            return
        if msg.count == 0:
            self.lists[mtype] = []
            self._ack(msg, mavlink.MAV_MISSION_ACCEPTED, mtype)
            return
        self.upload = {
            "type": mtype,
            "count": int(msg.count),
            "items": [],
            "peer": (msg.get_srcSystem(), msg.get_srcComponent()),
            "requested_t": self.core.t,
            "retries": 0,
        }
        self._request_next()

    def _request_next(self) -> None:
        u = self.upload
        self.core.send(
            self.mav.mission_request_int_encode(u["peer"][0], u["peer"][1], len(u["items"]), u["type"])
        )
        u["requested_t"] = self.core.t

    def _item(self, msg) -> None:
        u = self.upload
        if u is None or int(getattr(msg, "mission_type", 0)) != u["type"]:
            return
        if msg.seq != len(u["items"]):  # a duplicate or an early one: ask again for the one we need
            self._request_next()
            return
        u["items"].append(stored(msg))
        u["retries"] = 0
        if len(u["items"]) < u["count"]:
            self._request_next()
            return
        self.lists[u["type"]] = u["items"]  # complete: replace the stored list in one step
        if u["type"] == 0:
            self.current = 0
        self.upload = None
        self.counters["uploads"] += 1
        self.core.send(
            self.mav.mission_ack_encode(u["peer"][0], u["peer"][1], mavlink.MAV_MISSION_ACCEPTED, u["type"])
        )

    on_MISSION_ITEM_INT = _item
    on_MISSION_ITEM = _item

    # -- download, clear, current -----------------------------------------------------------
    def on_MISSION_REQUEST_LIST(self, msg) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        items = self.lists.get(mtype, [])
        self.counters["downloads"] += 1
        self.core.send(
            self.mav.mission_count_encode(msg.get_srcSystem(), msg.get_srcComponent(), len(items), mtype)
        )

    def _send_item(self, msg, as_int: bool) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        items = self.lists.get(mtype, [])
        if not 0 <= msg.seq < len(items):
            self._ack(msg, mavlink.MAV_MISSION_INVALID_SEQUENCE, mtype)
            return
        it = items[msg.seq]
        cur = 1 if (mtype == 0 and msg.seq == self.current) else 0
        if as_int:
            m = self.mav.mission_item_int_encode(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                msg.seq,
                it.frame,
                it.command,
                cur,
                it.autocontinue,
                *it.params,
                it.x,
                it.y,
                it.z,
                mtype,
            )
        else:
            m = self.mav.mission_item_encode(
                msg.get_srcSystem(),
                msg.get_srcComponent(),
                msg.seq,
                it.frame,
                it.command,
                cur,
                it.autocontinue,
                *it.params,
                it.x / 1e7,
                it.y / 1e7,
                it.z,
                mtype,
            )
        self.core.send(m)

    def on_MISSION_REQUEST_INT(self, msg) -> None:
        self._send_item(msg, as_int=True)

    def on_MISSION_REQUEST(self, msg) -> None:
        self._send_item(msg, as_int=False)

    def on_MISSION_ACK(self, msg) -> None:
        pass  # the end of a download: nothing to keep

    def on_MISSION_CLEAR_ALL(self, msg) -> None:
        mtype = int(getattr(msg, "mission_type", 0))
        if mtype == mavlink.MAV_MISSION_TYPE_ALL:
            for k in self.lists:
                self.lists[k] = []
        elif mtype in self.lists:
            self.lists[mtype] = []
        self.current = 0
        self.upload = None
        self._ack(msg, mavlink.MAV_MISSION_ACCEPTED, mtype)

    def on_MISSION_SET_CURRENT(self, msg) -> None:
        if 0 <= msg.seq < max(len(self.lists[0]), 1):
            self.current = int(msg.seq)
        self._send_current()

    def _send_current(self) -> None:
        self.core.send(
            self.mav.mission_current_encode(
                self.current,
                len(self.lists[0]),
                mavlink.MISSION_STATE_NOT_STARTED if self.lists[0] else mavlink.MISSION_STATE_NO_MISSION,
            )
        )
        self._last_current_t = self.core.t

    def _ack(self, msg, result: int, mtype: int) -> None:
        self.core.send(
            self.mav.mission_ack_encode(msg.get_srcSystem(), msg.get_srcComponent(), result, mtype)
        )

    # -- timers -----------------------------------------------------------------------------
    def tick(self) -> None:
        t = self.core.t
        u = self.upload
        if u is not None and t - u["requested_t"] > RETRY_S:
            if u["retries"] >= MAX_RETRIES:
                self.upload = None
                self.counters["uploads_cancelled"] += 1
                self.core.send(
                    self.mav.mission_ack_encode(
                        u["peer"][0], u["peer"][1], mavlink.MAV_MISSION_OPERATION_CANCELLED, u["type"]
                    )
                )
            else:
                u["retries"] += 1
                self.counters["re_requests"] += 1
                self._request_next()
        if t - self._last_current_t >= CURRENT_PERIOD_S:
            self._send_current()
