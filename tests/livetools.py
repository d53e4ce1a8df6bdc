"""A plain Foxglove WebSocket client for the tests (``websockets``, ``foxglove.websocket.v1``).

Only what the protocol says: the server's JSON ``serverInfo`` and ``advertise`` ops, the
client's ``subscribe``/``unsubscribe``, and binary message-data frames (opcode 1, uint32
subscription id, uint64 log time in ns, payload), all little-endian.

The client offers the protocol under both its names: ``foxglove.websocket.v1`` (the
ws-protocol specification) and ``foxglove.sdk.v1``, the same protocol renamed, which is the
only name ``foxglove-sdk`` ≥ 0.30's server accepts.
"""

from __future__ import annotations

import asyncio
import json
import struct

import websockets

SUBPROTOCOLS = ["foxglove.websocket.v1", "foxglove.sdk.v1"]
OP_MESSAGE_DATA = 1


class Client:
    def __init__(self, ws) -> None:
        self.ws = ws
        self.server_info: dict | None = None
        self.channels: dict[str, dict] = {}  # topic -> advertised channel
        self.subs: dict[int, str] = {}  # subscription id -> topic
        self.received: dict[str, list[tuple[int, bytes]]] = {}

    @classmethod
    async def connect(cls, url: str) -> "Client":
        ws = await websockets.connect(url, subprotocols=SUBPROTOCOLS, max_size=None, open_timeout=10)
        return cls(ws)

    async def pump(self, until, timeout_s: float) -> None:
        """Handle frames until ``until(self)`` is true (or raise TimeoutError)."""

        async def loop():
            while not until(self):
                frame = await self.ws.recv()
                self.handle(frame)

        await asyncio.wait_for(loop(), timeout_s)

    def handle(self, frame) -> None:
        if isinstance(frame, str):
            op = json.loads(frame)
            if op.get("op") == "serverInfo":
                self.server_info = op
            elif op.get("op") == "advertise":
                for ch in op["channels"]:
                    self.channels[ch["topic"]] = ch
            elif op.get("op") == "unadvertise":
                ids = set(op["channelIds"])
                self.channels = {t: c for t, c in self.channels.items() if c["id"] not in ids}
            return
        if frame[0] == OP_MESSAGE_DATA:
            sub_id, t_ns = struct.unpack_from("<IQ", frame, 1)
            topic = self.subs.get(sub_id)
            if topic is not None:
                self.received.setdefault(topic, []).append((t_ns, bytes(frame[13:])))

    async def subscribe(self, topics) -> None:
        subs = []
        for topic in topics:
            sid = len(self.subs) + 1
            self.subs[sid] = topic
            subs.append({"id": sid, "channelId": self.channels[topic]["id"]})
        await self.ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    async def close(self) -> None:
        await self.ws.close()
