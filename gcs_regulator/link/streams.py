"""The loop's telemetry rates, kept: another ground station on the same vehicle channel resets them.

A router's other clients ask the vehicle for its streams by REQUEST_DATA_STREAM: MAVProxy
asks every stream at 4 Hz at its start and again every 15 s (``set_stream_rates``), and on
ArduPilot that request replaces the interval ``fly`` set with SET_MESSAGE_INTERVAL — the
loop's position and attitude then arrive at 4 Hz, a 0.25 s gap the telemetry guard would
end the flight for.  :class:`StreamKeeper` asks again (without waiting for the ack: the loop
does not stop for it) as soon as the position is :data:`LATE_PERIODS` periods old, and when a
stream's rate over a short window falls below :data:`SLOW_SHARE` of the rate that gets through
(the rate asked, less the share of the vehicle's packets the link is measured to lose).
"""

from __future__ import annotations

import time

from .mavlink import mavlink

#: a stream arriving slower than this share of its rate is asked again
SLOW_SHARE = 0.6
#: the window the rate is measured over (wall s)
WINDOW_S = 0.5
#: a position this many loop periods old is late: the streams are asked again at once
LATE_PERIODS = 3.0
#: the least time between two requests for a late position (wall s)
LATE_REQUEST_GAP_S = 0.25
#: a health report (the estimator guard's) silent this long (wall s) is asked again, at most
#: once per this long; the guard ends the flight when it stays silent
#: (:data:`gcs_regulator.fly.guards.HEALTH_STALE_S`)
HEALTH_SILENT_S = 1.0


class StreamKeeper:
    """Watch ``names`` (message types) on ``link`` at ``rate_hz`` and re-request them.

    ``rate_hz`` is in vehicle time (what SET_MESSAGE_INTERVAL asks); ``speed`` is the vehicle
    clock's rate against the wall clock (a simulated vehicle may run faster), so the streams are
    watched at ``rate_hz * speed`` wall Hz.
    """

    def __init__(
        self,
        link,
        names: tuple[str, ...],
        rate_hz: float,
        speed: float = 1.0,
        on_reassert=None,
        health: tuple[tuple[str, float], ...] = (),
        on_silent=None,
    ) -> None:
        self.link, self.names, self.rate_hz = link, names, rate_hz
        #: the health reports kept too, (name, Hz of vehicle time): each asked again when it has
        #: been heard and then falls silent for HEALTH_SILENT_S (a stack that never sends one is not asked)
        self.health = tuple(health)
        self._health_asked: dict[str, float] = {}
        self.health_requests = 0
        self.on_silent = on_silent  # called with (name, silent for s) when one is asked again
        self.speed = speed
        self.wall_rate_hz = rate_hz * speed
        self.on_reassert = on_reassert
        self.reasserts = 0
        self._t0 = time.monotonic()
        self._counts0 = {n: link.counts.get(n, 0) for n in names}
        self._last_late_request = -1e9
        self.late_requests = 0

    def _request(self, names) -> None:
        for n in names:
            self.link.send_command(
                mavlink.MAV_CMD_SET_MESSAGE_INTERVAL,
                getattr(mavlink, f"MAVLINK_MSG_ID_{n}"),
                1e6 / self.rate_hz,
            )

    def _health(self, now: float) -> None:
        heard = getattr(self.link, "latest_wall", {})
        for name, hz in self.health:
            last = heard.get(name)
            if last is None or now - last < HEALTH_SILENT_S:
                continue
            if now - self._health_asked.get(name, -1e9) >= HEALTH_SILENT_S:
                self._health_asked[name] = now
                self.health_requests += 1
                self.link.send_command(
                    mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), 1e6 / hz
                )
                if self.on_silent is not None:
                    self.on_silent(name, now - last)

    def check(self, now: float | None = None, position_age_s: float | None = None) -> list[str]:
        """The streams asked again now: all of them when the position is late
        (``position_age_s``, wall s), else, once a window has passed, the ones found slow
        (``on_reassert`` gets their rates in vehicle-time Hz, comparable with the rate asked); a
        silent health report whenever it has been silent for :data:`HEALTH_SILENT_S`."""
        now = time.monotonic() if now is None else now
        self._health(now)
        if (
            position_age_s is not None
            and position_age_s > LATE_PERIODS / self.wall_rate_hz
            and now - self._last_late_request >= LATE_REQUEST_GAP_S
        ):
            self._last_late_request = now
            self.late_requests += 1
            self._request(self.names)
        span = now - self._t0
        if span < WINDOW_S:
            return []
        slow = []
        through_hz = self.wall_rate_hz * (1.0 - self.link.measured_loss())
        for n in self.names:
            got = (self.link.counts.get(n, 0) - self._counts0[n]) / span
            if got < SLOW_SHARE * through_hz:
                slow.append((n, got / self.speed))
        if slow:
            self._request([n for n, _ in slow])
            self.reasserts += 1
            if self.on_reassert is not None:
                self.on_reassert(slow)
        self._t0, self._counts0 = now, {n: self.link.counts.get(n, 0) for n in self.names}
        return [n for n, _ in slow]
