"""The link budget: the bytes a flight's telemetry and setpoints need against what the link carries.

A flight streams LOCAL_POSITION_NED and ATTITUDE down and one SET_ATTITUDE_TARGET (or, with
``--setpoints position``, SET_POSITION_TARGET_LOCAL_NED) up per loop tick, beside a fixed
load: the vehicle's and the ground station's HEARTBEATs, EXTENDED_SYS_STATE, and on a real
stack the health streams the guards read.  Each message's size on the wire is MAVLink 2's:
a 10-byte header, the payload as the dialect defines it (MAVLink 2 may trim trailing zeros:
the full payload is the bound), a 2-byte checksum and a 13-byte signature when signed.

A serial port carries ``baud / 10`` bytes per second in each direction at once (8N1: a start
and a stop bit per byte); a telemetry radio's air link, or a router's uplink, is one capacity
that both directions share (``--link-bps``).  The loop may plan on :data:`USABLE_SHARE` of it;
the rest is the stack's own streams, STATUSTEXT, parameter and command traffic.  Pure
arithmetic: the connection shell (:mod:`.mavlink`) owns the device.
"""

from __future__ import annotations

from dataclasses import dataclass

from . import failsafes
from .mavlink import mavlink

#: the loop rates a flight steps down through when the link cannot carry the one asked for (Hz)
LOOP_RATES_HZ = (50.0, 25.0, 20.0, 10.0)
#: MAVLink 2 framing around a payload: STX, len, incompat/compat flags, seq, sysid, compid,
#: a 3-byte message id (10) and the checksum (2)
FRAME_BYTES = 12
#: a MAVLink 2 signature: link id, 6-byte timestamp, 6-byte signature
SIGNATURE_BYTES = 13
#: bits on a serial wire per byte of data (8N1)
SERIAL_BITS_PER_BYTE = 10
#: the share of a link's capacity the loop plans on
USABLE_SHARE = 0.75
#: the fixed streams (message, Hz) down: the vehicle's heartbeat, its landed state (fly asks 2 Hz)
FIXED_DOWN_HZ = (("HEARTBEAT", 1.0), ("EXTENDED_SYS_STATE", 2.0))
#: the health streams the guards read on a real stack, and the rates fly asks them at (Hz; this
#: table is their one owner: fly.session requests them from it)
HEALTH_DOWN_HZ = (("EKF_STATUS_REPORT", 5.0), ("ESTIMATOR_STATUS", 5.0), ("GPS_RAW_INT", 5.0))
#: the ground station's heartbeat (link.gcs, at link.failsafes' rate)
FIXED_UP_HZ = (("HEARTBEAT", failsafes.GCS_HEARTBEAT_HZ),)
#: per loop tick
TICK_DOWN = ("LOCAL_POSITION_NED", "ATTITUDE")
TICK_UP = {"attitude": "SET_ATTITUDE_TARGET", "position": "SET_POSITION_TARGET_LOCAL_NED"}


def frame_bytes(name: str, signed: bool = False) -> int:
    """The bytes of one MAVLink 2 message ``name`` on the wire (its full payload)."""
    payload = mavlink.mavlink_map[getattr(mavlink, f"MAVLINK_MSG_ID_{name}")].unpacker.size
    return payload + FRAME_BYTES + (SIGNATURE_BYTES if signed else 0)


@dataclass(frozen=True)
class Link:
    """What a link carries: ``duplex_bps`` in each direction at once (a serial port), and/or
    ``shared_bps`` for both directions together (a radio's air rate); None: not limited."""

    duplex_bps: float | None = None
    shared_bps: float | None = None
    what: str = "network link, not limited"

    @property
    def limited(self) -> bool:
        return self.duplex_bps is not None or self.shared_bps is not None


def serial_link(device: str, baud: int) -> Link:
    """A serial port at ``baud``: full duplex, ``baud`` bits per second each way.  A USB CDC-ACM
    device (``/dev/ttyACM*``: a flight controller's own USB port) ignores the baud rate and is not
    limited by it."""
    if "ttyACM" in device or "usbmodem" in device:
        return Link(what=f"USB serial {device} (its baud rate {baud} is nominal), not limited")
    return Link(duplex_bps=float(baud), what=f"serial {device} at {baud} baud, full duplex")


def with_shared(link: Link, shared_bps: float | None) -> Link:
    """``link`` with a capacity both directions share (``--link-bps``) on top of its own."""
    if shared_bps is None:
        return link
    shared = f"{shared_bps:g} bit/s shared both ways (--link-bps)"
    return Link(link.duplex_bps, float(shared_bps), f"{link.what}; {shared}" if link.limited else shared)


@dataclass(frozen=True)
class Traffic:
    """Bytes per second down (vehicle → ground) and up at one loop rate."""

    down_bytes_s: float
    up_bytes_s: float


def traffic(
    rate_hz: float, setpoints: str = "attitude", health: bool = True, signed: bool = False
) -> Traffic:
    """The flight's bytes per second at ``rate_hz`` (``health``: the guards' streams, real stacks)."""
    down = rate_hz * sum(frame_bytes(n, signed) for n in TICK_DOWN)
    down += sum(hz * frame_bytes(n, signed) for n, hz in FIXED_DOWN_HZ + (HEALTH_DOWN_HZ if health else ()))
    up = rate_hz * frame_bytes(TICK_UP[setpoints], signed)
    up += sum(hz * frame_bytes(n, signed) for n, hz in FIXED_UP_HZ)
    return Traffic(down, up)


def load(link: Link, t: Traffic) -> tuple[float, float | None]:
    """(needed bit/s, capacity bit/s) on the link's binding constraint: the busier direction on a
    duplex link with wire bits (``serial``: 10 per byte), both directions on a shared one."""
    options = []
    if link.duplex_bps is not None:
        options.append((max(t.down_bytes_s, t.up_bytes_s) * SERIAL_BITS_PER_BYTE, link.duplex_bps))
    if link.shared_bps is not None:
        options.append(((t.down_bytes_s + t.up_bytes_s) * 8.0, link.shared_bps))
    if not options:
        return (t.down_bytes_s + t.up_bytes_s) * 8.0, None
    return max(options, key=lambda o: o[0] / o[1])


def fits(link: Link, t: Traffic) -> bool:
    needed, capacity = load(link, t)
    return capacity is None or needed <= USABLE_SHARE * capacity


@dataclass(frozen=True)
class Budget:
    """The loop rate a link carries: ``planned_hz`` (None: not even the slowest rate fits) and the
    load at it (at the slowest rate when none fits)."""

    link: Link
    requested_hz: float
    planned_hz: float | None
    needed_bps: float
    capacity_bps: float | None
    down_bytes_s: float
    up_bytes_s: float

    def as_dict(self) -> dict:
        return {
            "link": self.link.what,
            "link_capacity_bps": self.capacity_bps,
            "link_needed_bps": round(self.needed_bps, 1),
            "link_usable_share": USABLE_SHARE,
            "loop_rate_requested_hz": self.requested_hz,
            "loop_rate_planned_hz": self.planned_hz,
            "down_bytes_s": round(self.down_bytes_s, 1),
            "up_bytes_s": round(self.up_bytes_s, 1),
        }

    def describe(self) -> str:
        if self.capacity_bps is None:
            return f"{self.link.what}: the loop at {self.planned_hz:g} Hz needs {self.needed_bps:.0f} bit/s"
        share = f"{100 * self.needed_bps / self.capacity_bps:.0f} % of {self.capacity_bps:.0f} bit/s"
        if self.planned_hz is None:
            return (
                f"{self.link.what}: even {LOOP_RATES_HZ[-1]:g} Hz needs {self.needed_bps:.0f} bit/s, {share} "
                f"(at most {100 * USABLE_SHARE:.0f} % is planned on)"
            )
        slower = f", not the {self.requested_hz:g} Hz asked" if self.planned_hz < self.requested_hz else ""
        return f"{self.link.what}: the loop at {self.planned_hz:g} Hz{slower} needs {self.needed_bps:.0f} bit/s, {share}"


def candidate_rates(requested_hz: float) -> list[float]:
    """The rate asked, then each of :data:`LOOP_RATES_HZ` below it."""
    return [requested_hz] + [r for r in LOOP_RATES_HZ if r < requested_hz]


def plan_rate(
    link: Link, requested_hz: float, setpoints: str = "attitude", health: bool = True, signed: bool = False
) -> Budget:
    """The highest of :func:`candidate_rates` whose traffic fits :data:`USABLE_SHARE` of the link."""
    rates = candidate_rates(requested_hz)
    for r in rates:
        t = traffic(r, setpoints, health, signed)
        if fits(link, t):
            break
    else:
        r = None
    needed, capacity = load(link, t)
    return Budget(link, requested_hz, r, needed, capacity, t.down_bytes_s, t.up_bytes_s)


#: common links, for docs/links.md's table (``python -m gcs_regulator.link.budget`` prints it)
EXAMPLES = (
    ("USB to the flight controller (`/dev/ttyACM0`)", serial_link("/dev/ttyACM0", 115200)),
    ("companion computer's UART, 921 600 baud", serial_link("/dev/ttyS1", 921600)),
    ("UART, 115 200 baud", serial_link("/dev/ttyS1", 115200)),
    ("a SiK radio's UART, 57 600 baud", serial_link("/dev/ttyUSB0", 57600)),
    ("a SiK air link, 64 kbit/s (`--link-bps 64000`)", with_shared(Link(), 64000)),
    ("the same with its error correction on (`--link-bps 32000`)", with_shared(Link(), 32000)),
    ("UDP or TCP (a router, a SITL)", Link()),
)


def example_table() -> str:
    """docs/links.md's table: the rate each of :data:`EXAMPLES` carries, on a real stack (the
    guards' health streams) and on the built-in vehicle."""
    lines = [
        "| link | capacity (bit/s) | real stack: loop rate | needs (bit/s) | built-in vehicle: loop rate |",
        "|---|---|---|---|---|",
    ]
    for name, link in EXAMPLES:
        real, plain = plan_rate(link, 50.0, health=True), plan_rate(link, 50.0, health=False)
        cap = "not limited" if real.capacity_bps is None else f"{real.capacity_bps:.0f}"
        lines.append(
            f"| {name} | {cap} | {real.planned_hz:g} Hz | {real.needed_bps:.0f} | {plain.planned_hz:g} Hz |"
        )
    return "\n".join(lines)


if __name__ == "__main__":
    print(example_table())
