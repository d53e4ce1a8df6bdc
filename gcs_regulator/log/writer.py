"""The MCAP flight log: one file per flight, written by a background thread.

The control loop only enqueues plain tuples (cheap); the writer thread serialises them to
JSON and writes them with ``mcap``.  Chunks are closed every ``flush_period_s`` (≈1 s) with
``Writer.flush()`` so a killed process loses at most the open chunk — the last second —
and the non-seeking reader recovers everything before it.  Use as a context manager:
leaving it (normally or by an exception) writes the summary and footer.
"""

from __future__ import annotations

import base64
import queue
import threading
import time

from mcap.well_known import MessageEncoding, SchemaEncoding
from mcap.writer import CompressionType, Writer

from . import schemas

PROFILE = "gcs_regulator"


class FlightLogWriter:
    """The flight log: a background thread writes every record to one MCAP file (zstd chunks
    closed about every ``flush_period_s``, so a killed process loses at most that much)."""

    def __init__(self, path: str, flush_period_s: float = 1.0, clock=time.monotonic, live=None) -> None:
        self.path = path
        self.flush_period_s = flush_period_s
        self.clock = clock  # the flush schedule's time source (a test passes a simulated one)
        self._fh = open(path, "wb")
        self._w = Writer(self._fh, chunk_size=4 * 1024 * 1024, compression=CompressionType.ZSTD)
        self._w.start(profile=PROFILE, library="gcs_regulator")
        self._channels: dict[str, int] = {}
        self._q: queue.SimpleQueue = queue.SimpleQueue()
        self._thread = threading.Thread(target=self._run, name="mcap-writer", daemon=True)
        self._closed = False
        self.error: BaseException | None = None
        self.live = live  # a :class:`~gcs_regulator.log.live.LiveServer` fed the same records, or None
        self.live_error: str | None = None
        self.counts: dict[str, int] = {}
        self._thread.start()

    # -- API used by the flight (any thread) -------------------------------------------
    def mavlink(self, direction: str, msg, t_ns: int | None = None) -> None:
        """A MAVLink message that was received ("in") or sent ("out"): decoded and raw."""
        self._q.put(("mav", direction, msg, t_ns or time.time_ns()))

    def tick(self, record: dict, t_ns: int | None = None) -> None:
        self._q.put(("json", "/regulator/tick", schemas.TICK, record, t_ns or time.time_ns()))

    def pose(self, x, t_ns: int | None = None) -> None:
        self._q.put(("pose", x, t_ns or time.time_ns()))

    def event(self, kind: str, text: str, t_mission_s: float = float("nan"), t_ns: int | None = None) -> None:
        self._q.put(
            (
                "json",
                "/events",
                schemas.EVENT,
                {"kind": kind, "text": text, "t_mission_s": t_mission_s},
                t_ns or time.time_ns(),
            )
        )

    def json(self, topic: str, schema: dict, record: dict, t_ns: int | None = None) -> None:
        self._q.put(("json", topic, schema, record, t_ns or time.time_ns()))

    def metadata(self, name: str, data: dict[str, str]) -> None:
        self._q.put(("meta", name, data))

    def attachment(self, name: str, media_type: str, data: bytes) -> None:
        self._q.put(("attach", name, media_type, data, time.time_ns()))

    def path_poses(self, points_nwu, t_ns: int | None = None) -> None:
        """The planned path as foxglove.PosesInFrame (frame ``nwu``)."""
        t = t_ns or time.time_ns()
        rec = {
            "timestamp": schemas.stamp(t),
            "frame_id": "nwu",
            "poses": [
                {
                    "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
                    "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
                }
                for p in points_nwu
            ],
        }
        self._q.put(("json", "/mission/path", schemas.FOXGLOVE_POSES_IN_FRAME, rec, t))

    def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._q.put(None)
        self._thread.join()
        try:
            if self.error is None:
                self._w.finish()
        except (OSError, ValueError) as exc:
            self.error = exc
        finally:
            self._fh.close()

    @property
    def log_error(self) -> str | None:
        """Why the log is incomplete (the first failed write), or None when it is whole."""
        if self.error is None:
            return None
        return f"writing {self.path} failed: {type(self.error).__name__}: {self.error}"

    def __enter__(self) -> "FlightLogWriter":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- writer thread ---------------------------------------------------------------------
    def _channel(self, topic: str, schema: dict, encoding: str = MessageEncoding.JSON) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            sid = self._w.register_schema(
                name=schema.get("title", topic),
                encoding=SchemaEncoding.JSONSchema,
                data=schemas.encode(schema),
            )
            cid = self._w.register_channel(topic=topic, message_encoding=encoding, schema_id=sid)
            self._channels[topic] = cid
        return cid

    def _write(self, topic: str, schema: dict, record: dict, t_ns: int) -> None:
        cid = self._channel(topic, schema)
        data = schemas.encode(record)
        self._w.add_message(channel_id=cid, log_time=t_ns, publish_time=t_ns, data=data)
        self.counts[topic] = self.counts.get(topic, 0) + 1
        if self.live is not None:
            self._live(self.live.publish, topic, schema, data, t_ns, record)
            time.sleep(
                0
            )  # hand the interpreter back: the control loop must not wait for the live view's work

    def _live(self, fn, *args) -> None:
        """A live-view failure ends the live view, never the log."""
        try:
            fn(*args)
        except Exception as exc:  # noqa: BLE001 - whatever the SDK raises, the log goes on
            self.live_error = f"live view stopped: {type(exc).__name__}: {exc}"
            self.live = None

    def _run(self) -> None:
        last_flush = self.clock()
        while True:
            try:
                item = self._q.get(timeout=0.2)
            except queue.Empty:
                item = ()
            if item is None:
                return
            if self.error is not None:
                continue  # the file is broken: drain the queue, write nothing more
            try:
                if item:
                    self._handle(item)
                if self.clock() - last_flush >= self.flush_period_s:
                    self._w.flush()
                    last_flush = self.clock()
            except (OSError, ValueError, TypeError, KeyError, AttributeError) as exc:
                # a failed write (disk full, unencodable record): kept for :attr:`log_error`,
                # which the flight summary reports; what was flushed before stays readable
                self.error = exc

    def _handle(self, item) -> None:
        kind = item[0]
        if kind == "mav":
            _, direction, msg, t = item
            mtype = msg.get_type()
            d = msg.to_dict()
            self._write(f"/mavlink/{direction}/{mtype}", schemas.mavlink_schema(msg), d, t)
            buf = msg.get_msgbuf()
            if buf:
                self._write(
                    f"/mavlink/raw/{direction}",
                    schemas.RAW,
                    {
                        "direction": direction,
                        "msg_type": mtype,
                        "src_system": msg.get_srcSystem(),
                        "data_b64": base64.b64encode(bytes(buf)).decode(),
                    },
                    t,
                )
        elif kind == "json":
            _, topic, schema, rec, t = item
            self._write(topic, schema, rec, t)
        elif kind == "pose":
            _, x, t = item
            from ..theory.frames import euler_to_quaternion

            q = euler_to_quaternion(float(x[6]), float(x[8]), float(x[10]))
            rec = {
                "timestamp": schemas.stamp(t),
                "frame_id": "nwu",
                "pose": {
                    "position": {"x": float(x[0]), "y": float(x[2]), "z": float(x[4])},
                    "orientation": {"w": q[0], "x": q[1], "y": q[2], "z": q[3]},
                },
            }
            self._write("/vehicle/pose", schemas.FOXGLOVE_POSE_IN_FRAME, rec, t)
        elif kind == "meta":
            self._w.add_metadata(item[1], {k: str(v) for k, v in item[2].items()})
        elif kind == "attach":
            _, name, media, data, t = item
            self._w.add_attachment(create_time=t, log_time=t, name=name, media_type=media, data=data)
            if self.live is not None:
                self._live(self.live.attachment, name, data)
