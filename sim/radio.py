"""A serial link emulator between two pseudo-terminals: a byte rate, a latency and burst loss.

Each end is a new pty pair; a program opens the slave path it is given (ArduCopter SITL with
``--serial1=uart:/dev/pts/N:57600``, ``gcs-regulator sim --listen serial:/dev/pts/N``, ``fly
--connect serial:/dev/pts/M:57600``) and the emulator copies bytes between the two masters
as a link would carry them:

- **rate**: a byte leaves ``1/bytes_per_s`` after the one before it (per direction on a serial
  wire; one schedule for both directions with ``shared``);
- **an air link**: with ``air_bps`` each byte also waits for the air, one schedule of 8 bits a
  byte at ``air_bps`` shared by both directions — a SiK radio's time slots, which give the air to
  one side at a time (the slots' switching overhead is not modelled);
- **latency**: every byte arrives that much after it left;
- **burst loss**: a two-state (Gilbert) channel in transmission time — bursts of mean length
  ``burst_ms`` in which every byte is lost, spaced so that ``loss`` of the time is lost;
- **a bounded buffer**: bytes that would wait longer than ``buffer_s`` to leave are dropped (a
  radio's FIFO overflowing when the sender outruns it).

:class:`Channel` is the schedule (pure, its clock passed in); :func:`run` the shell that owns
the ptys.
"""

from __future__ import annotations

import collections
import errno
import math
import os
import select
import sys
import time
import tty
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Profile:
    """One link's character: ``baud`` bits/s on the wire (10 per byte, 8N1)."""

    baud: int
    latency_ms: float = 0.0
    loss: float = 0.0
    burst_ms: float = 20.0
    shared: bool = False
    buffer_s: float = 0.5
    air_bps: float | None = None

    @property
    def bytes_per_s(self) -> float:
        return self.baud / 10.0


#: the links: a SiK telemetry radio on its 57 600 baud UART with its default air rate (AIR_SPEED
#: 64 kbit/s, time-slotted between the two radios), and a companion computer's UART at 921 600 baud
PROFILES = {
    "sik": Profile(57600, latency_ms=40.0, loss=0.02, burst_ms=20.0, air_bps=64000.0),
    "companion": Profile(921600, latency_ms=1.0),
}


class Gilbert:
    """Good/bad periods with exponential lengths: mean bad ``burst_s``, bad ``loss`` of the time."""

    def __init__(self, loss: float, burst_s: float, rng: np.random.Generator) -> None:
        self.loss, self.burst_s, self.rng = loss, burst_s, rng
        self.bad = False
        self.until = self._length(False)

    def _length(self, bad: bool) -> float:
        if self.loss <= 0:
            return math.inf
        mean = self.burst_s if bad else self.burst_s * (1.0 - self.loss) / self.loss
        return float(self.rng.exponential(mean))

    def lost(self, t: float) -> bool:
        """Whether a byte on the air at time ``t`` (non-decreasing) is lost."""
        while t >= self.until:
            self.bad = not self.bad
            self.until += self._length(self.bad)
        return self.bad


class Channel:
    """One direction's bytes in flight; several channels may share one transmitter schedule."""

    def __init__(
        self, profile: Profile, channel: Gilbert, clock: list[float], air: list[float] | None = None
    ) -> None:
        self.profile = profile
        self.gilbert = channel
        self.clock = clock  # [the time the transmitter is free], shared when the air link is
        self.air = air  # [the time the air is free], one for both directions (Profile.air_bps)
        self.queue: collections.deque = collections.deque()  # (arrival time, bytes)
        self.stats = collections.Counter()

    def send(self, data: bytes, now: float) -> None:
        """Schedule ``data`` sent at ``now``: each byte on the air after the one before it."""
        p = self.profile
        per = 1.0 / p.bytes_per_s
        start = max(now, self.clock[0])
        if start - now > p.buffer_s:  # the FIFO is full: the sender outran the link
            self.stats["dropped_overflow"] += len(data)
            return
        kept = bytearray()
        per_air = 8.0 / p.air_bps if p.air_bps else 0.0
        last = start
        for i, b in enumerate(data):
            t = start + i * per
            if self.air is not None:  # and its turn on the air, after every byte either side sent
                t = max(t, self.air[0])
                self.air[0] = t + per_air
            last = t + per
            if self.gilbert.lost(t):
                self.stats["dropped_loss"] += 1
            else:
                kept.append(b)
        self.clock[0] = start + len(data) * per
        arrival = max(self.clock[0], last)
        self.stats["sent"] += len(data)
        if kept:
            self.queue.append((arrival + p.latency_ms / 1e3, bytes(kept)))

    def due(self, now: float) -> bytes:
        """The bytes that have arrived by ``now``."""
        out = bytearray()
        while self.queue and self.queue[0][0] <= now:
            out += self.queue.popleft()[1]
        self.stats["delivered"] += len(out)
        return bytes(out)

    def next_s(self) -> float:
        return self.queue[0][0] if self.queue else math.inf


def open_pty() -> tuple[int, str]:
    """A new pty pair in raw mode: (master fd, slave path).  The slave stays open here too, so the
    pair survives the other program opening and closing it."""
    master, slave = os.openpty()
    tty.setraw(slave)
    os.set_blocking(master, False)
    return master, os.ttyname(slave)


def run(profile: Profile, seed: int = 0, duration_s: float | None = None, say=print) -> collections.Counter:
    """Make the two ptys, print their paths, and carry bytes between them until stopped."""
    rng = np.random.default_rng(seed)
    (ma, pa), (mb, pb) = open_pty(), open_pty()
    air = [0.0]
    clocks = (air, air) if profile.shared else ([0.0], [0.0])
    slots = [0.0] if profile.air_bps else None
    a_to_b = Channel(profile, Gilbert(profile.loss, profile.burst_ms / 1e3, rng), clocks[0], slots)
    b_to_a = Channel(profile, Gilbert(profile.loss, profile.burst_ms / 1e3, rng), clocks[1], slots)
    on_air = f", air {profile.air_bps:g} bit/s shared" if profile.air_bps else ""
    say(
        f"radio: A {pa}  B {pb}  ({profile.baud} baud{on_air}, {profile.latency_ms:g} ms, loss {profile.loss:g})"
    )
    pending = {ma: b"", mb: b""}  # bytes a master could not take yet
    end = math.inf if duration_s is None else time.monotonic() + duration_s
    try:
        while time.monotonic() < end:
            now = time.monotonic()
            wait = min(a_to_b.next_s(), b_to_a.next_s(), end) - now
            r, _, _ = select.select([ma, mb], [], [], max(0.0, min(wait, 0.05)))
            now = time.monotonic()
            for fd, ch in ((ma, a_to_b), (mb, b_to_a)):
                if fd in r:
                    try:
                        data = os.read(fd, 4096)
                    except OSError as exc:  # EIO: nobody has the slave open (yet)
                        if exc.errno not in (errno.EIO, errno.EAGAIN):
                            raise
                        data = b""
                    if data:
                        ch.send(data, now)
            for fd, ch in ((mb, a_to_b), (ma, b_to_a)):
                pending[fd] += ch.due(now)
                if pending[fd]:
                    try:
                        n = os.write(fd, pending[fd])
                    except BlockingIOError:
                        n = 0
                    pending[fd] = pending[fd][n:]
    except KeyboardInterrupt:
        pass
    stats = collections.Counter()
    for name, ch in (("a_to_b", a_to_b), ("b_to_a", b_to_a)):
        for k, v in ch.stats.items():
            stats[f"{name}_{k}"] = v
    say("radio: " + ", ".join(f"{k} {v}" for k, v in sorted(stats.items())))
    return stats


def main(argv: list[str] | None = None) -> int:
    import argparse

    p = argparse.ArgumentParser(prog="python -m sim.radio", description=__doc__.split("\n")[0])
    p.add_argument("--profile", choices=sorted(PROFILES), default="sik")
    p.add_argument("--baud", type=int, help="bits/s on the wire (the profile's by default)")
    p.add_argument("--latency-ms", type=float)
    p.add_argument("--loss", type=float, help="fraction of the time lost, in bursts")
    p.add_argument("--burst-ms", type=float)
    p.add_argument("--shared", action="store_true", help="one UART schedule for both directions")
    p.add_argument(
        "--air-bps",
        type=float,
        help="the air rate both directions share in time slots (the sik profile: 64000; 0: none)",
    )
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, help="stop after this many s")
    args = p.parse_args(argv)
    base = PROFILES[args.profile]
    fields = {
        "baud": args.baud,
        "latency_ms": args.latency_ms,
        "loss": args.loss,
        "burst_ms": args.burst_ms,
        "shared": args.shared or None,
        "air_bps": args.air_bps,
    }
    prof = Profile(**{**base.__dict__, **{k: v for k, v in fields.items() if v is not None}})
    if prof.air_bps is not None and prof.air_bps <= 0:
        prof = Profile(**{**prof.__dict__, "air_bps": None})
    if prof.baud <= 0 or not 0 <= prof.loss < 1 or prof.latency_ms < 0 or prof.burst_ms <= 0:
        print(f"radio: bad profile {prof}", file=sys.stderr)
        return 2
    import signal

    signal.signal(signal.SIGTERM, signal.default_int_handler)  # stopped by its id: the stats still print
    run(prof, args.seed, args.duration, say=lambda s: print(s, flush=True))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
