"""``replay LOG --live``: a recorded flight served to Foxglove as it was flown.

The log's channels are advertised with their own schemas, then — once a client has
subscribed — every message is published in log-time order at the recorded timing divided
by ``speed``, with the live view's derived topics (reference, trail, dwell countdown) as
during the flight.  The Foxglove app's playback bar works: play, pause, speed and seek
(``Capability.PlaybackControl`` with the log's time range).
"""

from __future__ import annotations

import threading
import time

from foxglove.websocket import ServerListener

from ..errors import LogError
from ..log.live import start_live
from ..log.reader import loads, open_log

DERIVED_FROM = ("/regulator/tick", "/vehicle/pose")
TIME_PERIOD_NS = 50_000_000  # the server time broadcast, at most 20 Hz of log time


class Player(ServerListener):
    """Play one MCAP log to a :class:`~gcs_regulator.log.live.LiveServer`."""

    def __init__(self, path: str, host: str, port: int, speed: float = 1.0, say=print) -> None:
        from foxglove.websocket import Capability

        from mcap.reader import make_reader

        self.path, self.speed, self.say = path, float(speed), say
        self._fh = open_log(path)
        try:
            self.reader = make_reader(self._fh)
            summary = self.reader.get_summary()
        except Exception as exc:  # noqa: BLE001 - mcap raises its own and struct errors for a cut file
            raise LogError(
                f"{path}: not a complete MCAP log ({type(exc).__name__}: {exc}); `replay --repair OUT` first"
            ) from None
        if summary is None or summary.statistics is None or not summary.statistics.message_count:
            raise LogError(
                f"{path}: no indexed messages to serve; `replay --repair OUT` first if the flight was cut short"
            )
        self.start_ns = summary.statistics.message_start_time
        self.end_ns = summary.statistics.message_end_time
        self.total = summary.statistics.message_count
        self._cond = threading.Condition()
        self._playing = True
        self._seek_ns: int | None = None
        self._position_ns = self.start_ns
        self._request_id: str | None = None
        self.subscribed = threading.Event()
        self.live = start_live(
            host,
            port,
            playback_time_range=(self.start_ns, self.end_ns),
            listener=self,
            capabilities=[Capability.PlaybackControl, Capability.Time],
        )
        for att in self.reader.iter_attachments():
            self.live.attachment(att.name, att.data)  # the check's numbers for the dwell countdown
        for ch in summary.channels.values():  # every channel advertised before the first message
            sc = summary.schemas.get(ch.schema_id)
            self.live.channel(ch.topic, None, sc.name if sc else ch.topic, sc.data if sc else b"{}")
        self.sent = 0

    # -- the server's listener (the SDK's threads) ----------------------------------------
    def on_subscribe(self, client, channel) -> None:
        self.subscribed.set()
        self.live.on_subscribed(channel.topic)

    def on_playback_control_request(self, req):
        from foxglove.websocket import PlaybackCommand

        with self._cond:
            self._playing = req.playback_command == PlaybackCommand.Play
            if req.playback_speed and req.playback_speed > 0:
                self.speed = float(req.playback_speed)
            if req.seek_time is not None:
                self._seek_ns = min(max(int(req.seek_time), self.start_ns), self.end_ns)
                self._position_ns = self._seek_ns
            self._request_id = req.request_id
            self._cond.notify_all()
            return self._state(did_seek=req.seek_time is not None)

    def _state(self, did_seek: bool = False, ended: bool = False):
        from foxglove.websocket import PlaybackState, PlaybackStatus

        status = (
            PlaybackStatus.Ended
            if ended
            else (PlaybackStatus.Playing if self._playing else PlaybackStatus.Paused)
        )
        return PlaybackState(
            status=status,
            current_time=int(self._position_ns),
            playback_speed=self.speed,
            did_seek=did_seek,
            request_id=self._request_id,
        )

    # -- playing ---------------------------------------------------------------------------
    def run(self, wait_s: float | None = None, settle_s: float = 0.5, stay: bool = False) -> int:
        """Wait for a subscriber (``wait_s`` None: as long as it takes), then play to the end;
        ``stay``: then keep serving, a seek from the client plays again (until Ctrl-C).
        Returns the number of messages published."""
        self.say(
            f"replay: serving {self.path} on {self.live.url} ({self.total} messages); waiting for a Foxglove client"
        )
        if not self.subscribed.wait(wait_s):
            raise LogError(f"replay --live: no client subscribed within {wait_s:g} s on {self.live.url}")
        time.sleep(settle_s)  # the client's other subscriptions arrive together with the first
        start: int | None = self.start_ns
        while start is not None:
            while start is not None:
                start = self._play_from(start)
            with self._cond:
                self._position_ns = self.end_ns
                self.live.server.broadcast_playback_state(self._state(ended=True))
            self.say(
                f"replay: published {self.sent} messages at {self.speed:g}x"
                + ("; seek in Foxglove to play again, Ctrl-C to stop" if stay else "")
            )
            while stay and start is None:
                with self._cond:
                    self._cond.wait(0.5)
                    start, self._seek_ns = self._seek_ns, None
        return self.sent

    def _play_from(self, start_ns: int) -> int | None:
        """Publish from ``start_ns``; returns a seek target when the client seeks, None at the end."""
        wall0, log0 = time.monotonic(), start_ns
        last_time_ns = 0
        for schema, channel, message in self.reader.iter_messages(starting_at=start_ns, log_time_order=True):
            t = message.log_time
            with self._cond:
                while not self._playing and self._seek_ns is None:
                    self._cond.wait(0.2)
                    wall0, log0 = time.monotonic(), t  # resume from here at the new pace
                if self._seek_ns is not None:
                    seek, self._seek_ns = self._seek_ns, None
                    return seek
                speed = self.speed
            delay = wall0 + (t - log0) / 1e9 / speed - time.monotonic()
            if delay > 0:
                time.sleep(delay)
            record = loads(message.data) if channel.topic in DERIVED_FROM else None
            self.live.publish(
                channel.topic,
                (schema.name if schema else channel.topic, schema.data if schema else b"{}"),
                message.data,
                t,
                record,
            )
            self.sent += 1
            self._position_ns = t
            if t - last_time_ns >= TIME_PERIOD_NS:
                self.live.broadcast_time(t)
                last_time_ns = t
        return None

    def close(self) -> None:
        self.live.close()
        self._fh.close()


def serve(
    path: str,
    host: str,
    port: int,
    speed: float = 1.0,
    say=print,
    wait_s: float | None = None,
    stay: bool = True,
) -> int:
    """``replay --live``: serve ``path``; played once to the end, then (``stay``) on a seek again until Ctrl-C."""
    p = Player(path, host, port, speed, say)
    try:
        return p.run(wait_s, stay=stay)
    except KeyboardInterrupt:
        say(f"replay: stopped after {p.sent} messages")
        return p.sent
    finally:
        p.close()
