"""The live view: a Foxglove WebSocket server (``foxglove-sdk``) fed by the flight log's writer.

Every record the MCAP writer serialises is published, as the same bytes on the same topic
with the same JSON schema, to the clients connected at ``HOST:PORT`` (protocol
``foxglove.websocket.v1``).  Publishing happens on the writer's thread, never on the
control loop's, and the SDK queues each client's messages separately and drops them for a
client that cannot keep up — a slow or vanished client costs the loop nothing.

Besides the log's topics the live view derives what a person watching needs:

``/mission/reference``  the exosystem's reference point (foxglove.PoseInFrame, frame nwu)
``/vehicle/trail``      the flown path, last 5 min (foxglove.PosesInFrame, a pose per 0.2 s, sent at 1 Hz)
``/regulator/dwell``    the current segment: time since its waypoint switch, its dwell
                        time from the check, the countdown to it, ε_s and ‖e‖
``/check/segment``      the current segment's row of the check (dwell times, margins)
"""

from __future__ import annotations

import json
import threading

from . import schemas

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
TRAIL_SAMPLE_NS = 200_000_000  # one trail pose per 0.2 s
TRAIL_PUBLISH_NS = 1_000_000_000  # the trail re-sent once a second
TRAIL_MAX_POSES = 1500  # the last five minutes

DWELL = {
    "title": "gcs_regulator.DwellCountdown",
    "description": "The current segment against its dwell time from the pre-flight check",
    "type": "object",
    "properties": {
        "segment": {"type": "integer", "description": "0-based"},
        "phase": {"type": "string"},
        "t_mission_s": {"type": ["number", "null"]},
        "t_in_segment_s": {
            "type": ["number", "null"],
            "description": "time since the segment's waypoint switch",
        },
        "dwell_time_s": {
            "type": ["number", "null"],
            "description": "the check's exact dwell time (robust one when the disturbance model is on)",
        },
        "dwell_remaining_s": {
            "type": ["number", "null"],
            "description": "countdown to the dwell time; <= 0: the error must now stay below eps_s",
        },
        "permissible_error_m": {"type": ["number", "null"]},
        "error_norm_m": {"type": ["number", "null"]},
        "within": {"type": "boolean", "description": "error below eps_s"},
    },
}
CHECK_SEGMENT = {
    "title": "gcs_regulator.CheckSegment",
    "description": "One segment's row of check --json",
    "type": "object",
}
DERIVED = {
    "/mission/reference": schemas.FOXGLOVE_POSE_IN_FRAME,
    "/vehicle/trail": schemas.FOXGLOVE_POSES_IN_FRAME,
    "/regulator/dwell": DWELL,
    "/check/segment": CHECK_SEGMENT,
}


def parse_address(text: str) -> tuple[str, int]:
    """``HOST:PORT`` (``[::1]:PORT`` for IPv6), ``:PORT`` or ``HOST`` → (host, port)."""
    from ..errors import InputError

    host, port = DEFAULT_HOST, DEFAULT_PORT
    t = text.strip()
    if t.startswith("["):
        end = t.find("]")
        if end < 0:
            raise InputError(f"--live: bad address {text!r} (HOST:PORT, e.g. 127.0.0.1:8765)")
        host, rest = t[1:end], t[end + 1 :]
        t = rest[1:] if rest.startswith(":") else rest
        if rest and not rest.startswith(":"):
            raise InputError(f"--live: bad address {text!r} (HOST:PORT, e.g. 127.0.0.1:8765)")
        port_text = t
    elif ":" in t:
        h, port_text = t.rsplit(":", 1)
        host = h or host
    else:
        host, port_text = t or host, ""
    if port_text:
        try:
            port = int(port_text)
        except ValueError:
            raise InputError(f"--live: the port must be a number, got {port_text!r}") from None
        if not 0 <= port <= 65535:
            raise InputError(f"--live: the port must be within 0..65535, got {port}")
    return host, port


#: topics published once (or seldom) whose last message every new subscriber is sent again: a
#: client that opens the live view after the start still sees the path, the check's row, the summary
LATCHED = ("/mission/path", "/flight/summary", "/check/segment", "/events")


def start_live(host: str, port: int, **kw) -> "LiveServer":
    """A :class:`LiveServer`, or one line saying why it cannot listen there (exit 2)."""
    from ..errors import InputError

    try:
        return LiveServer(host, port, **kw)
    except (RuntimeError, OSError, ValueError) as exc:
        raise InputError(f"--live: cannot serve on {host}:{port}: {exc}") from None


class LiveServer:
    """A Foxglove WebSocket server with one channel per topic, created on first use.

    ``port`` 0 picks a free port (see :attr:`port`).  Thread-safe enough for one publishing
    thread (the writer's); the SDK's own threads serve the clients.
    """

    def __init__(
        self,
        host: str = DEFAULT_HOST,
        port: int = DEFAULT_PORT,
        name: str = "gcs_regulator",
        playback_time_range: tuple[int, int] | None = None,
        listener=None,
        capabilities=None,
    ) -> None:
        import foxglove

        self._fg = foxglove
        self.context = foxglove.Context()
        self._latched: dict[str, tuple[bytes, int]] = {}
        self._latch_lock = threading.Lock()
        if listener is None:
            listener = _latch_listener(self)
        self.server = foxglove.start_server(
            name=name,
            host=host,
            port=port,
            context=self.context,
            capabilities=capabilities,
            server_listener=listener,
            playback_time_range=playback_time_range,
        )
        self.host = host
        self._channels: dict[str, object] = {}
        self._segments: list[dict] = []
        self._eps = float("nan")
        self._dwell_key = "dwell_time_exact_s"
        self._trail: list[dict] = []
        self._last_trail_ns = 0
        self._last_trail_sent_ns = 0
        self._last_segment: int | None = None
        self._last_row_ns = 0
        self.published = 0
        for (
            topic,
            schema,
        ) in DERIVED.items():  # advertised from the start: a client subscribes to them before the first tick
            self.channel(topic, schema)

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def channel(
        self,
        topic: str,
        schema: dict | None,
        schema_name: str | None = None,
        schema_data: bytes | None = None,
    ):
        ch = self._channels.get(topic)
        if ch is None:
            if schema_data is None:
                schema_data = schemas.encode(schema)
                schema_name = schema.get("title", topic)
            fs = self._fg.Schema(name=schema_name or topic, encoding="jsonschema", data=schema_data)
            ch = self._fg.Channel(topic, schema=fs, message_encoding="json", context=self.context)
            self._channels[topic] = ch
        return ch

    def publish(self, topic: str, schema, data: bytes, t_ns: int, record: dict | None = None) -> None:
        """One record as the log wrote it (``data``: its JSON bytes), and what it implies.

        ``schema``: the JSON schema as a dict, or (name, its bytes) as a log stores it."""
        ch = (
            self.channel(topic, schema)
            if isinstance(schema, dict)
            else self.channel(topic, None, schema[0], schema[1])
        )
        ch.log(data, log_time=t_ns)
        self.published += 1
        if topic in LATCHED:
            with self._latch_lock:
                self._latched[topic] = (data, t_ns)
        if record is None:
            return
        if topic == "/regulator/tick":
            self._derive_tick(record, t_ns)
        elif topic == "/vehicle/pose":
            self._derive_trail(record, t_ns)

    def on_subscribed(self, topic: str) -> None:
        """A client subscribed to ``topic``: a latched topic's last message goes out again (to
        every subscriber of it: the SDK logs per channel; a repeat of a latched message is harmless)."""
        with self._latch_lock:
            last = self._latched.get(topic)
        ch = self._channels.get(topic)
        if last is not None and ch is not None:
            ch.log(last[0], log_time=last[1])

    def attachment(self, name: str, data: bytes) -> None:
        """The check's JSON attachments give the dwell countdown its numbers."""
        if name not in ("check.json", "check_preflight.json"):
            return
        try:
            check = json.loads(data)
        except ValueError:
            return
        self._segments = list(check.get("segments", []))
        self._eps = float(check.get("permissible_error_m", float("nan")))
        self._dwell_key = (
            "dwell_time_robust_s"
            if check.get("disturbance_m_s2")
            and any(s.get("dwell_time_robust_s") is not None for s in self._segments)
            else "dwell_time_exact_s"
        )
        self._last_segment = None

    def broadcast_time(self, t_ns: int) -> None:
        self.server.broadcast_time(t_ns)

    def close(self, timeout_s: float = 1.0) -> None:
        """Stop serving.  The SDK's ``stop()`` waits for every client's send queue to drain,
        which never happens for a client that stopped reading: it runs in a daemon thread
        given ``timeout_s``, so such a client cannot hold the flight's end (or the exit)."""
        t = threading.Thread(target=self.server.stop, name="live-stop", daemon=True)
        t.start()
        t.join(timeout_s)

    # -- derived topics --------------------------------------------------------------------
    def _log(self, topic: str, schema: dict, record: dict, t_ns: int) -> None:
        self.channel(topic, schema).log(schemas.encode(record), log_time=t_ns)

    def _derive_tick(self, rec: dict, t_ns: int) -> None:
        x, err = rec.get("x"), rec.get("error")
        if x and err and len(x) >= 5 and len(err) >= 3:
            ref = {
                "timestamp": schemas.stamp(t_ns),
                "frame_id": "nwu",
                "pose": {
                    "position": {"x": x[0] - err[0], "y": x[2] - err[1], "z": x[4] - err[2]},
                    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                },
            }
            self._log("/mission/reference", schemas.FOXGLOVE_POSE_IN_FRAME, ref, t_ns)
        j = int(rec.get("segment", 0))
        t_m = rec.get("t_mission_s")
        t_m = t_m if isinstance(t_m, (int, float)) and t_m == t_m else None
        seg = self._segments[j] if 0 <= j < len(self._segments) else None
        t_in = dwell = remaining = None
        if seg is not None and t_m is not None:
            t_in = t_m - float(seg["t_start_s"])
            dwell = seg.get(self._dwell_key)
            if dwell is None:
                dwell = seg.get("dwell_time_exact_s")
            remaining = (float(dwell) - t_in) if dwell is not None else None
        e = rec.get("position_error_m")
        eps = self._eps if self._eps == self._eps else None
        self._log(
            "/regulator/dwell",
            DWELL,
            {
                "segment": j,
                "phase": rec.get("phase", ""),
                "t_mission_s": t_m,
                "t_in_segment_s": t_in,
                "dwell_time_s": dwell,
                "dwell_remaining_s": remaining,
                "permissible_error_m": eps,
                "error_norm_m": e,
                "within": bool(e is not None and eps is not None and e < eps),
            },
            t_ns,
        )
        if seg is not None and (j != self._last_segment or t_ns - self._last_row_ns > 500_000_000):
            self._last_segment, self._last_row_ns = (
                j,
                t_ns,
            )  # re-sent twice a second for a client that joins late
            row = {k: v for k, v in seg.items() if k not in ("control_points_m", "w0")}
            self._log("/check/segment", CHECK_SEGMENT, row, t_ns)

    def _derive_trail(self, pose: dict, t_ns: int) -> None:
        if t_ns - self._last_trail_ns >= TRAIL_SAMPLE_NS:
            self._last_trail_ns = t_ns
            self._trail.append(pose["pose"])
            del self._trail[:-TRAIL_MAX_POSES]
        if t_ns - self._last_trail_sent_ns >= TRAIL_PUBLISH_NS:
            self._last_trail_sent_ns = t_ns
            self._log(
                "/vehicle/trail",
                schemas.FOXGLOVE_POSES_IN_FRAME,
                {"timestamp": schemas.stamp(t_ns), "frame_id": "nwu", "poses": self._trail},
                t_ns,
            )


def _latch_listener(server: "LiveServer"):
    """The server's listener when nobody else listens: re-sends latched topics on subscribe."""
    from foxglove.websocket import ServerListener

    class Latch(ServerListener):
        def on_subscribe(self, client, channel) -> None:
            server.on_subscribed(channel.topic)

    return Latch()
