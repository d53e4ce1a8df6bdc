"""The ground side of a MAVLink link: heartbeat, commands with acks, parameters, telemetry.

Every message received or sent passes through :attr:`on_message` (the flight log).  The
receive path always *drains* the socket and keeps only the freshest sample of each
telemetry type, so control never acts on a stale queued message.  Timeouts raise
:class:`~gcs_regulator.errors.LinkTimeout` (never a silent ``None``).
"""

from __future__ import annotations

import math
import select
import threading
import time
from typing import Callable

from ..errors import LinkError, LinkTimeout
from . import failsafes
from .mavlink import PeerLock, connect, mavlink, param_from_wire, param_to_wire

RESULT_NAMES = {
    v: k[len("MAV_RESULT_") :]
    for k, v in vars(mavlink).items()
    if k.startswith("MAV_RESULT_") and isinstance(v, int) and not k.endswith("ENUM_END")
}


#: the first resend of a request after this long (s); each later one waits twice as long, at most 1 s
FIRST_RESEND_S = 0.25


def resend_times(timeout_s: float) -> list[float]:
    """How long to wait after each send of a request before sending it again: 0.25, 0.5, 1, 1,
    ... s, summing to ``timeout_s`` (a deadline, not a count of tries)."""
    out, total, wait = [], 0.0, FIRST_RESEND_S
    while total < timeout_s - 1e-9:
        w = min(wait, timeout_s - total)
        out.append(w)
        total += w
        wait = min(2 * wait, 1.0)
    return out or [timeout_s]


#: a request gets enough tries that, at the link's measured loss, it fails by loss alone with at
#: most this probability (each try a round trip: the request and its answer both get through)
GIVE_UP_PROBABILITY = 1e-4
#: the vehicle's packets counted before its loss is trusted
LOSS_SAMPLE = 50


def tries_for(p_fail: float) -> int:
    """The fewest independent tries, each failing with probability ``p_fail``, that all fail with
    at most :data:`GIVE_UP_PROBABILITY`: n = ⌈ln P / ln p_fail⌉ (1 when a try cannot fail)."""
    p_fail = min(p_fail, 0.9975)
    if p_fail <= 0.0:
        return 1
    return max(1, math.ceil(math.log(GIVE_UP_PROBABILITY) / math.log(p_fail)))


def tries_needed(loss: float) -> int:
    """Tries a request needs so that all fail with probability :data:`GIVE_UP_PROBABILITY` when
    each direction loses the share ``loss`` of its packets: :func:`tries_for` of 1 − (1 − loss)²."""
    return tries_for(1.0 - (1.0 - min(max(loss, 0.0), 0.95)) ** 2)


def loss_scaled_timeout(timeout_s: float, loss: float) -> float:
    """``timeout_s``, or longer: as long as :func:`resend_times`' schedule takes to give a request
    :func:`tries_needed` tries at ``loss``."""
    tries, total, wait = tries_needed(loss), 0.0, FIRST_RESEND_S
    for _ in range(tries):
        total += wait
        wait = min(2 * wait, 1.0)
    return max(timeout_s, total)


class GroundLink:
    """A ground station's view of one vehicle (system/component learned from its heartbeat)."""

    def __init__(
        self,
        url: str,
        source_system: int = 255,
        source_component: int = 190,
        signing_key: bytes | None = None,
        on_message: Callable | None = None,
    ) -> None:
        self.url = url
        self.source_system = source_system
        self.source_component = source_component
        self.conn = connect(url, source_system, source_component)
        self.peer_lock = PeerLock(self.conn)  # udpin: locked onto the vehicle at its first heartbeat
        if signing_key is not None:
            self.conn.setup_signing(signing_key, sign_outgoing=True)
        self.on_message = on_message
        self.target_system = 0
        self.target_component = 0
        self.heartbeat = None
        self.latest: dict[str, object] = {}
        self.latest_wall: dict[str, float] = {}
        self.counts: dict[str, int] = {}
        self.statustexts: list[str] = []
        self._statustext_parts: dict[int, dict[int, str]] = {}
        self._acks: list = []
        self._params: dict[str, float] = {}
        self._param_types: dict[str, int] = {}
        #: PX4 encodes integer parameters bytewise in the float (the profile says so)
        self.param_bytewise = False
        self.sent = 0
        #: the ground station's HEARTBEAT goes out this often (wall s), connect to close: from every
        #: poll, and from a background thread (:meth:`start_heartbeat`) while the caller computes;
        #: its rate and the GCS-loss timeout fly sets are one owner's (link.failsafes)
        self.heartbeat_period_s = 1.0 / failsafes.GCS_HEARTBEAT_HZ
        self._last_gcs_heartbeat = -math.inf
        self._send_lock = threading.Lock()  # the loop and the heartbeat thread share one pymavlink sender
        self._heartbeat_stop = threading.Event()
        self._heartbeat_thread: threading.Thread | None = None
        #: the HEARTBEAT goes out only while this says the sender is alive (fly: the control loop
        #: has completed a tick recently, fly.handover.Watchdog); heartbeats held back are counted
        self.alive: Callable[[], bool] = lambda: True
        self.heartbeats_withheld = 0
        #: replies of the vehicle addressed to another station (matched on target system and
        #: component), or to our ids for a request we never made, ignored and counted
        self.stray_replies = 0
        #: what showed that another station uses our system id (None: nothing yet)
        self.sysid_clash: str | None = None
        #: the commands sent and not yet acked, and whether a mission transfer of ours is running
        self._commands_open: set[int] = set()
        self._commands_sent: set[int] = set()
        self.mission_transfer = False

    # -- low level ---------------------------------------------------------------------
    def fileno_socket(self):
        return getattr(self.conn, "port", None)

    def start_heartbeat(self) -> None:
        """Send the ground station's HEARTBEAT (:data:`~.failsafes.GCS_HEARTBEAT_HZ`) from a daemon thread until :meth:`close`, so
        that a long computation (a check, a compile) never leaves a gap the stacks' GCS-loss
        failsafes would see."""
        if self._heartbeat_thread is not None:
            return

        def run() -> None:
            while not self._heartbeat_stop.wait(
                max(self._last_gcs_heartbeat + self.heartbeat_period_s - time.monotonic(), 0.01)
            ):
                if time.monotonic() - self._last_gcs_heartbeat >= self.heartbeat_period_s:
                    self.gcs_heartbeat()

        self._heartbeat_thread = threading.Thread(target=run, name="gcs heartbeat", daemon=True)
        self._heartbeat_thread.start()

    def send(self, msg) -> None:
        with self._send_lock:
            self.conn.mav.send(msg)
            self.sent += 1
        if self.on_message is not None:
            self.on_message("out", msg)

    def poll(self, timeout: float = 0.0) -> list:
        """Send the ground station's HEARTBEAT when due, wait up to ``timeout`` s for data, then
        drain everything available."""
        if (
            self._heartbeat_thread is None
            and time.monotonic() - self._last_gcs_heartbeat >= self.heartbeat_period_s
        ):
            self.gcs_heartbeat()
        sock = self.fileno_socket()
        if timeout > 0 and sock is not None:
            select.select([sock], [], [], timeout)
        elif timeout > 0:
            time.sleep(timeout)
        got = []
        while True:
            msg = self.conn.recv_msg()
            if msg is None:
                break
            msg._from_addr = self.peer_lock.last_addr  # the datagram it came in (udpin)
            kind = msg.get_type()
            if kind == "BAD_DATA":
                self.counts["BAD_DATA"] = self.counts.get("BAD_DATA", 0) + 1
                continue
            self.peer_lock.heard(msg._from_addr)
            if kind == "HEARTBEAT" and msg.get_srcSystem() == self.source_system:
                self._clash(
                    f"a HEARTBEAT from {msg.get_srcSystem()}/{msg.get_srcComponent()} (type {msg.type})"
                )
            if self.target_system and msg.get_srcSystem() != self.target_system:
                continue
            if not self._for_us(msg):
                self.stray_replies += 1
                continue
            now = time.monotonic()
            self.counts[kind] = self.counts.get(kind, 0) + 1
            self.latest[kind] = msg
            self.latest_wall[kind] = now
            if kind == "HEARTBEAT" and msg.get_srcComponent() == (
                self.target_component or msg.get_srcComponent()
            ):
                self.heartbeat = msg
            elif kind == "COMMAND_ACK":
                self._acks.append(msg)
                self._commands_open.discard(msg.command)
            elif kind == "PARAM_VALUE":
                pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
                pid = pid.rstrip("\x00")
                self._param_types[pid] = msg.param_type
                self._params[pid] = param_from_wire(msg.param_value, msg.param_type, self.param_bytewise)
            elif kind == "STATUSTEXT":
                self._statustext(msg)
            if self.on_message is not None:
                self.on_message("in", msg)
            got.append(msg)
        return got

    #: the vehicle's replies that answer a mission transfer (and name the station they answer)
    MISSION_REPLIES = (
        "MISSION_COUNT",
        "MISSION_ITEM_INT",
        "MISSION_ITEM",
        "MISSION_REQUEST_INT",
        "MISSION_REQUEST",
        "MISSION_ACK",
    )
    #: every reply that names the station it answers
    ADDRESSED = ("COMMAND_ACK", "PARAM_EXT_VALUE", *MISSION_REPLIES)

    def _for_us(self, msg) -> bool:
        """Whether a reply is ours: one addressed to another system or component is not (a
        target of 0 is a broadcast, or a stack that does not fill it in); one addressed to our
        ids that answers nothing we asked shows another station with our ids (:attr:`sysid_clash`)."""
        kind = msg.get_type()
        if kind not in self.ADDRESSED:
            return True
        ts, tc = getattr(msg, "target_system", 0), getattr(msg, "target_component", 0)
        if (ts and ts != self.source_system) or (tc and tc != self.source_component):
            return False
        if kind == "COMMAND_ACK" and msg.command not in self._commands_open:
            if ts == self.source_system and msg.command not in self._commands_sent:
                self._clash(f"a COMMAND_ACK to {ts}/{tc} for command {msg.command}, never sent from here")
            return False
        if kind in self.MISSION_REPLIES and not self.mission_transfer:
            if ts == self.source_system:
                self._clash(f"a {kind} to {ts}/{tc} while no mission transfer of ours ran")
            return False
        return True

    def _clash(self, what: str) -> None:
        if self.sysid_clash is None:
            self.sysid_clash = what

    def _statustext(self, msg) -> None:
        """Collect a STATUSTEXT; chunks (MAVLink 2 ``id`` ≠ 0, ``chunk_seq``) are joined until one is shorter than 50."""
        text = msg.text if isinstance(msg.text, str) else msg.text.decode(errors="replace")
        text = text.rstrip("\x00")
        sid = getattr(msg, "id", 0)
        if not sid:
            self.statustexts.append(text)
            return
        parts = self._statustext_parts.setdefault(sid, {})
        parts[getattr(msg, "chunk_seq", 0)] = text
        if len(text) < 50:
            self.statustexts.append("".join(parts[k] for k in sorted(parts)))
            del self._statustext_parts[sid]

    # -- steps -------------------------------------------------------------------------
    def wait_heartbeat(self, timeout: float = 10.0):
        """Wait for an autopilot's HEARTBEAT (not a GCS's) and remember its ids."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            for msg in self.poll(
                0.2
            ):  # (a udpin link cannot send before it has heard the peer: poll's heartbeats then go nowhere)
                if (
                    msg.get_type() == "HEARTBEAT"
                    and msg.autopilot != mavlink.MAV_AUTOPILOT_INVALID
                    and msg.type != mavlink.MAV_TYPE_GCS
                ):
                    self.peer_lock.lock(msg._from_addr)  # the sender of this very message: the vehicle
                    self.target_system = msg.get_srcSystem()
                    self.target_component = msg.get_srcComponent()
                    self.heartbeat = msg
                    return msg
        raise LinkTimeout(f"no vehicle heartbeat on {self.url} within {timeout:g} s")

    def command(self, command: int, *params: float, timeout: float = 3.0) -> int:
        """COMMAND_LONG and wait for its COMMAND_ACK, resent with back-off (:func:`resend_times`)
        until ``timeout`` s have passed; returns the MAV_RESULT."""
        p = list(params) + [0.0] * (7 - len(params))
        self._acks = [a for a in self._acks if a.command != command]
        asked, timeout = timeout, loss_scaled_timeout(timeout, self.measured_loss())
        deadline = time.monotonic() + timeout
        for attempt, wait in enumerate(resend_times(timeout)):
            self.send_command(command, *p, confirmation=min(attempt, 255))
            until = min(time.monotonic() + wait, deadline)
            while time.monotonic() < until:
                self.poll(0.02)
                a = self.take_ack(command)
                if a is not None:
                    return int(a.result)
        raise LinkTimeout(
            f"no COMMAND_ACK for command {command} within {timeout:g} s{self._loss_note(asked, timeout)}"
        )

    def measured_loss(self) -> float:
        """The share of the vehicle's packets lost on the way (pymavlink counts the sequence
        numbers' gaps); 0 until :data:`LOSS_SAMPLE` have come."""
        lost, got = int(getattr(self.conn, "mav_loss", 0) or 0), int(getattr(self.conn, "mav_count", 0) or 0)
        return lost / (lost + got) if lost + got >= LOSS_SAMPLE else 0.0

    def _loss_note(self, asked: float, given: float) -> str:
        if given <= asked:
            return ""
        return (
            f" (given {given:.1f} s for the {100 * self.measured_loss():.0f} % of the vehicle's packets lost)"
        )

    def gcs_heartbeat(self) -> None:
        """The ground station's own HEARTBEAT (type GCS, autopilot INVALID): MAVLink expects
        1 Hz, and the stacks' GCS-loss failsafes (FS_GCS_ENABLE, NAV_DLL_ACT) act on it."""
        self._last_gcs_heartbeat = time.monotonic()
        if not self.alive():
            self.heartbeats_withheld += 1
            return
        self.send(
            self.conn.mav.heartbeat_encode(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
        )

    def take_ack(self, command: int):
        """The oldest COMMAND_ACK received for ``command`` (removed from the queue), or None."""
        for a in self._acks:
            if a.command == command:
                self._acks.remove(a)
                return a
        return None

    def send_command(self, command: int, *params: float, confirmation: int = 0) -> None:
        """COMMAND_LONG without waiting: the caller collects the ack with :meth:`take_ack`."""
        p = list(params) + [0.0] * (7 - len(params))
        self._commands_open.add(command)
        self._commands_sent.add(command)
        self.send(
            self.conn.mav.command_long_encode(
                self.target_system, self.target_component, command, confirmation, *p
            )
        )

    def last_statustext(self) -> str | None:
        """The vehicle's latest STATUSTEXT (its reason for a refusal), or None."""
        return self.statustexts[-1] if self.statustexts else None

    def command_ok(self, command: int, *params: float, what: str, timeout: float = 3.0) -> None:
        res = self.command(command, *params, timeout=timeout)
        if res != mavlink.MAV_RESULT_ACCEPTED:
            last = f" (vehicle says: {self.last_statustext()})" if self.statustexts else ""
            raise LinkError(f"{what} refused: {RESULT_NAMES.get(res, res)}{last}")

    def set_message_interval(self, msg_id: int, rate_hz: float) -> None:
        self.command_ok(
            mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
            msg_id,
            1e6 / rate_hz,
            what=f"message interval for id {msg_id}",
        )

    def wait_for(self, kinds: tuple[str, ...], timeout: float) -> None:
        """Wait until every message type in ``kinds`` has been received since now."""
        start = {k: self.counts.get(k, 0) for k in kinds}
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.poll(0.05)
            if all(self.counts.get(k, 0) > start[k] for k in kinds):
                return
        missing = [k for k in kinds if self.counts.get(k, 0) <= start[k]]
        raise LinkTimeout(f"telemetry {', '.join(missing)} did not arrive within {timeout:g} s")

    def _param_exchange(
        self, name: str, request, timeout: float, what: str, want: float | None = None
    ) -> float:
        """Send ``request`` with back-off (:func:`resend_times`) until a PARAM_VALUE for ``name``
        comes back or ``timeout`` s have passed (a lossy link: 30 % loss still arms).  With
        ``want`` (a set), a value other than it is taken only at the deadline: another station's
        parameter download can bring the old value in flight before the vehicle applied ours."""
        self._params.pop(name, None)
        asked, timeout = timeout, loss_scaled_timeout(timeout, self.measured_loss())
        for wait in resend_times(timeout):
            self.send(request)
            until = time.monotonic() + wait
            while time.monotonic() < until:
                self.poll(0.02)
                if name in self._params and (
                    want is None or abs(self._params[name] - want) <= 1e-6 * max(1.0, abs(want))
                ):
                    return self._params[name]
        if name in self._params:
            return self._params[name]
        raise LinkTimeout(f"parameter {name} {what} within {timeout:g} s{self._loss_note(asked, timeout)}")

    def param_get(self, name: str, timeout: float = 8.0) -> float:
        req = self.conn.mav.param_request_read_encode(
            self.target_system, self.target_component, name.encode(), -1
        )
        return self._param_exchange(name, req, timeout, "not received")

    def param_set(self, name: str, value: float, timeout: float = 8.0) -> float:
        kind = self._param_types.get(name, mavlink.MAV_PARAM_TYPE_REAL32)  # as the vehicle last reported it
        req = self.conn.mav.param_set_encode(
            self.target_system,
            self.target_component,
            name.encode(),
            param_to_wire(value, kind, self.param_bytewise),
            kind,
        )
        return self._param_exchange(name, req, timeout, "not confirmed", want=value)

    def close(self) -> None:
        self._heartbeat_stop.set()
        if self._heartbeat_thread is not None:
            self._heartbeat_thread.join(2.0)
        self.conn.close()
