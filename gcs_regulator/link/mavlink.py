"""pymavlink at the edge: the one place that imports it (MAVLink 2 forced).

pymavlink chooses MAVLink 1 or 2 when ``pymavlink.mavutil`` is first imported, from the
``MAVLINK20`` environment variable; signing needs MAVLink 2, so this module sets it before
that import.  Everything else imports ``mavutil``/``mavlink`` from here.
"""

from __future__ import annotations

import os
import struct

os.environ.setdefault("MAVLINK20", "1")

from pymavlink import mavutil  # noqa: E402

mavlink = mavutil.mavlink

if mavlink.WIRE_PROTOCOL_VERSION != "2.0":  # pragma: no cover - imported elsewhere first with MAVLINK20 unset
    mavutil.set_dialect("ardupilotmega")
    mavlink = mavutil.mavlink


def connect(url: str, source_system: int, source_component: int):
    """Open a pymavlink connection (``udpin:H:P``, ``udpout:H:P``, ``tcp:H:P``,
    ``serial:DEVICE:BAUD`` or a device path, read by pyserial).

    Auto-switching to MAVLink 1 on a first MAVLink-1 byte is disabled: signing needs v2.
    """
    import contextlib
    import io

    from ..errors import InputError, LinkError
    from ..validate import check_url, pymavlink_url

    serial = check_url(url, "connection")
    url = pymavlink_url(url)  # a MAVSDK-style URL, as pymavlink spells it
    device, baud = serial if serial is not None else (url, 115200)
    try:
        with contextlib.redirect_stdout(
            io.StringIO()
        ):  # pymavlink prints its retries ("Connection refused sleeping") there
            conn = mavutil.mavlink_connection(
                device,
                baud=baud,
                source_system=source_system,
                source_component=source_component,
                autoreconnect=False,
            )
    except (ValueError, OverflowError) as exc:
        raise InputError(f"connection {url!r}: {exc}") from None
    except OSError as exc:
        raise LinkError(f"connection {url!r}: {exc.strerror or exc}") from None
    conn.first_byte = False
    conn.mav.robust_parsing = True
    if isinstance(conn, mavutil.mavtcp):
        _end_on_close(conn, url)
    return conn


def _end_on_close(conn, url: str) -> None:
    """A TCP link whose peer has gone is a :class:`~gcs_regulator.errors.LinkError` on the next read.

    Without autoreconnect pymavlink's ``mavtcp`` prints "EOF on TCP socket" to stdout (into
    ``--json`` output) and reads nothing again at every poll, for ever: a link cut between
    ``fly`` and the vehicle would never end the flight.  Here the peer's close or reset closes
    the socket, every read after it raises, and writes after it are dropped (the heartbeat
    thread keeps running without the link)."""
    from ..errors import LinkError

    why: list[str] = []

    def closed(reason: str):
        def handler() -> None:
            why.append(reason)
            if conn.port is not None:
                conn.port.close()
                conn.port = None

        return handler

    conn.handle_eof = closed("the vehicle's end closed the TCP connection")
    conn.handle_disconnect = closed("the TCP connection was reset")
    conn.reconnect = lambda: None
    close = conn.close
    conn.close = lambda: close() if conn.port is not None else None
    read = conn.recv

    def recv(n=None):
        if conn.port is None:
            raise LinkError(f"connection {url!r}: {why[0] if why else 'closed'}")
        try:
            data = read(n)
        except OSError as exc:
            raise LinkError(f"connection {url!r}: {exc.strerror or exc}") from None
        if conn.port is None:
            raise LinkError(f"connection {url!r}: {why[0]}")
        return data

    conn.recv = recv


class PeerLock:
    """One peer for a listening (``udpin``) link.

    pymavlink's udpin adds every sender as a recipient for ever, so one stray packet from
    anywhere makes every later setpoint go there too.  This wraps the connection's ``recv``:
    until :meth:`lock` it remembers the address of the latest datagram, and a sender becomes a
    recipient only once a valid MAVLink message came from it (:meth:`heard`) — garbage earns no
    replies; after, the connection sends only to the locked peer and drops — and counts —
    every datagram from any other address.  Other link kinds pass untouched.
    """

    def __init__(self, conn) -> None:
        self.conn = conn
        self.peer = None
        self.last_addr = None
        self.foreign_datagrams = 0
        self.foreign_peers = 0
        self._seen: set = set()
        if getattr(conn, "udp_server", False):
            conn.recv = self._recv

    def _recv(self, n=None):
        import errno
        import socket

        while True:
            try:
                data, addr = self.conn.port.recvfrom(65535)
            except socket.error as e:
                if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return ""
                raise
            if self.peer is not None and addr != self.peer:
                self.foreign_datagrams += 1
                if len(self._seen) < 100_000 and addr not in self._seen:
                    self._seen.add(addr)
                    self.foreign_peers += 1
                continue  # read on: a flood must not starve the peer's datagrams
            self.last_addr = addr
            return data

    def heard(self, addr) -> None:
        """A valid MAVLink message came from ``addr``: before the lock, replies may go there."""
        import time

        if self.peer is None and addr is not None and getattr(self.conn, "udp_server", False):
            self.conn.clients.add(addr)
            self.conn.clients_last_alive[addr] = time.time()

    def lock(self, addr=None) -> None:
        """Lock onto ``addr`` (default: the sender of the latest datagram, i.e. of the message
        just parsed): from now on only it is heard and sent to."""
        if not getattr(self.conn, "udp_server", False) or self.peer is not None:
            return
        self.peer = addr or self.last_addr
        if self.peer is None:
            return
        self.foreign_peers = len(self.conn.clients - {self.peer})
        self.conn.clients = {self.peer}
        self.conn.clients_last_alive = {self.peer: self.conn.clients_last_alive.get(self.peer, 0.0)}

    @property
    def locked(self) -> bool:
        return self.peer is not None


def local_port(conn) -> int:
    """The bound local UDP port of a pymavlink udp connection (for ``udpin:127.0.0.1:0``)."""
    return conn.port.getsockname()[1]


def load_signing_key(path: str) -> bytes:
    """A MAVLink 2 signing key: a file with 32 raw bytes or 64 hex digits."""
    from ..errors import InputError

    try:
        data = open(path, "rb").read()
    except (OSError, ValueError) as exc:
        raise InputError(f"--signing-key {path!r}: {getattr(exc, 'strerror', None) or exc}") from None
    text = data.strip()
    if len(data) == 32:
        return data
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (ValueError, UnicodeDecodeError):
        key = b""
    if len(key) != 32:
        raise InputError(f"--signing-key {path}: expected 32 raw bytes or 64 hex digits")
    return key


#: the integer MAV_PARAM_TYPEs (a parameter of one of these is an integer on the vehicle)
INT_PARAM_TYPES = {
    mavlink.MAV_PARAM_TYPE_UINT8: "<B",
    mavlink.MAV_PARAM_TYPE_INT8: "<b",
    mavlink.MAV_PARAM_TYPE_UINT16: "<H",
    mavlink.MAV_PARAM_TYPE_INT16: "<h",
    mavlink.MAV_PARAM_TYPE_UINT32: "<I",
    mavlink.MAV_PARAM_TYPE_INT32: "<i",
}


def param_to_wire(value: float, param_type: int, bytewise: bool) -> float:
    """A parameter value as PARAM_VALUE / PARAM_SET carry it: cast to float (ArduPilot), or with
    ``bytewise`` (PX4: MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE) an integer's bytes in the float."""
    fmt = INT_PARAM_TYPES.get(param_type)
    if not bytewise or fmt is None:
        return float(value)
    raw = struct.pack(fmt, int(round(value))).ljust(4, b"\0")
    return struct.unpack("<f", raw)[0]


def param_from_wire(wire_value: float, param_type: int, bytewise: bool) -> float:
    """The inverse of :func:`param_to_wire`."""
    fmt = INT_PARAM_TYPES.get(param_type)
    if not bytewise or fmt is None:
        return float(wire_value)
    raw = struct.pack("<f", wire_value)[: struct.calcsize(fmt)]
    return float(struct.unpack(fmt, raw)[0])
