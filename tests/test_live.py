"""The live view (``fly --live``, ``replay --live``) seen by a plain Foxglove WebSocket client."""

from __future__ import annotations

import asyncio
import json
import os
import subprocess
import sys
import threading

import jsonschema
import pytest

from gcs_regulator.log.live import LiveServer, parse_address
from gcs_regulator.log.reader import read_messages
from gcs_regulator.log.writer import FlightLogWriter
from gcs_regulator.errors import InputError
from livetools import Client

HERE = os.path.dirname(__file__)
SHORT_HOP = os.path.join(HERE, "..", "missions", "short_hop.toml")


def _validate(client: Client, topic: str) -> int:
    """Every message received on ``topic`` validates against the schema its channel advertised."""
    ch = client.channels[topic]
    assert ch["encoding"] == "json" and ch["schemaEncoding"] == "jsonschema"
    schema = json.loads(ch["schema"])
    for _, payload in client.received.get(topic, []):
        jsonschema.validate(json.loads(payload), schema)
    return len(client.received.get(topic, []))


def test_parse_address():
    assert parse_address("127.0.0.1:9000") == ("127.0.0.1", 9000)
    assert parse_address(":0") == ("127.0.0.1", 0)
    assert parse_address("[::1]:8765") == ("::1", 8765)
    for bad in ("127.0.0.1:x", "127.0.0.1:70000", "[::1"):
        with pytest.raises(InputError, match="--live"):
            parse_address(bad)


def test_the_writer_feeds_the_live_view_the_logged_bytes(tmp_path):
    """Records written to the MCAP reach a subscribed client byte for byte, with the derived
    reference point and dwell countdown computed from the check's attachment."""
    live = LiveServer("127.0.0.1", 0)
    path = str(tmp_path / "w.mcap")

    async def go():
        w = FlightLogWriter(path, live=live)
        w.event("start", "hello")  # creates /events before the client connects
        w.attachment(
            "check.json",
            "application/json",
            json.dumps(
                {
                    "permissible_error_m": 0.01,
                    "segments": [{"index": 0, "t_start_s": 0.0, "t_end_s": 10.0, "dwell_time_exact_s": 2.0}],
                }
            ).encode(),
        )
        c = await Client.connect(live.url)
        await c.pump(lambda c: "/events" in c.channels, 10)
        for k in range(5):  # ticks advertise /regulator/tick, /mission/reference and /regulator/dwell
            w.tick(
                {
                    "tick": k,
                    "t_mission_s": 0.5 * k,
                    "segment": 0,
                    "x": [1.0, 0, 2.0, 0, 3.0, 0],
                    "error": [0.1, 0.2, 0.3],
                    "position_error_m": 0.05 * k,
                    "phase": "mission",
                }
            )
        await c.pump(
            lambda c: {"/regulator/tick", "/regulator/dwell", "/mission/reference"} <= set(c.channels), 10
        )
        await c.subscribe(["/regulator/tick", "/regulator/dwell", "/mission/reference"])
        # probe ticks until one arrives: the subscription has then reached the server (a fixed
        # sleep was too short once on a loaded machine)
        for probe in range(100):
            w.tick(
                {
                    "tick": 100 + probe,
                    "t_mission_s": 0.0,
                    "segment": 0,
                    "x": [1.0, 0, 2.0, 0, 3.0, 0],
                    "error": [0.1, 0.2, 0.3],
                    "position_error_m": 0.0,
                    "phase": "mission",
                }
            )
            try:
                await c.pump(lambda c: bool(c.received.get("/regulator/tick")), 0.2)
                break
            except asyncio.TimeoutError:
                pass
        for k in range(5, 10):
            w.tick(
                {
                    "tick": k,
                    "t_mission_s": 0.5 * k,
                    "segment": 0,
                    "x": [1.0, 0, 2.0, 0, 3.0, 0],
                    "error": [0.1, 0.2, 0.3],
                    "position_error_m": 0.001,
                    "phase": "mission",
                }
            )

        def last_tick(c, topic):
            got = c.received.get(topic, [])
            return (
                bool(got)
                and json.loads(got[-1][1]).get("t_mission_s", json.loads(got[-1][1]).get("tick")) == 4.5
            )

        await c.pump(
            lambda c: (
                last_tick(c, "/regulator/tick")
                and last_tick(c, "/regulator/dwell")
                and len(c.received.get("/mission/reference", [])) >= 5
            ),
            10,
        )
        await c.close()
        w.close()
        return c

    try:
        c = asyncio.run(go())
    finally:
        live.close()
    got = c.received["/regulator/tick"]  # what was logged after the subscription reached the server
    logged = [(t, m) for _, t, m in read_messages(path, topics={"/regulator/tick"}, decode=False)][
        -len(got) :
    ]
    assert len(got) >= 5 and got == [(t, bytes(m)) for t, m in logged]
    dwell = [json.loads(p) for _, p in c.received["/regulator/dwell"]]
    assert [d["dwell_remaining_s"] for d in dwell[-5:]] == pytest.approx(
        [2.0 - 0.5 * k for k in range(5, 10)]
    )
    assert all(d["within"] for d in dwell[-5:]) and dwell[-1]["permissible_error_m"] == 0.01
    ref = json.loads(c.received["/mission/reference"][0][1])["pose"]["position"]
    assert (ref["x"], ref["y"], ref["z"]) == pytest.approx((0.9, 1.8, 2.7))  # position minus error
    for topic in ("/regulator/tick", "/regulator/dwell", "/mission/reference"):
        assert _validate(c, topic) >= 5


def _fly(tmp_path, name, *extra):
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "gcs_regulator.cli",
            "fly",
            SHORT_HOP,
            "--sim",
            "--sim-speed",
            "2",
            "--json",
            "--log",
            str(tmp_path / f"{name}.mcap"),
            *extra,
        ],
        stdin=subprocess.DEVNULL,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        start_new_session=True,
    )


@pytest.mark.slow
def test_fly_live_serves_the_flight_and_a_client_that_leaves_costs_nothing(tmp_path):
    plain = _fly(tmp_path, "plain")
    try:
        out_plain, _ = plain.communicate(timeout=180)
    finally:
        plain.kill()
    proc = _fly(tmp_path, "live", "--live", "127.0.0.1:0")
    url_line: list[str] = []
    err_lines: list[str] = []
    found = threading.Event()

    def read_err():
        for line in proc.stderr:
            err_lines.append(line)
            if "live view on ws://" in line:
                url_line.append(line)
                found.set()

    reader = threading.Thread(target=read_err, daemon=True)
    reader.start()
    try:
        assert found.wait(60), "".join(err_lines)
        url = url_line[0].split("live view on ", 1)[1].split()[0]
        topics = ["/vehicle/pose", "/regulator/tick", "/regulator/dwell", "/mission/reference"]

        async def watch():
            c = await Client.connect(url)
            stalled = await Client.connect(
                url
            )  # a client that subscribes to everything and never reads again
            await c.pump(lambda c: c.server_info is not None and set(topics) <= set(c.channels), 90)
            await stalled.pump(lambda s: set(topics) <= set(s.channels), 30)
            await stalled.subscribe(sorted(stalled.channels))
            await c.subscribe(topics)
            await c.pump(lambda c: all(len(c.received.get(t, [])) >= 50 for t in topics), 60)
            await c.close()  # mid-flight: the flight must not notice
            return c, stalled

        c, stalled = asyncio.run(watch())
        assert c.server_info["name"] == "gcs_regulator"
        for t in topics:
            assert _validate(c, t) >= 50
        out_live = proc.stdout.read()
        assert proc.wait(timeout=180) == 0, "".join(err_lines)
    finally:
        proc.kill()
    live, ref = json.loads(out_live), json.loads(out_plain)
    assert live["completed"] and ref["completed"]
    assert live["live_url"] == url and live["live_error"] is None
    eps = 0.01
    assert max(live["waypoint_errors_m"]) < eps and max(ref["waypoint_errors_m"]) < eps
    for a, b in zip(live["waypoint_errors_m"], ref["waypoint_errors_m"]):
        assert abs(a - b) < 0.002
    assert live["deadline_misses"] <= ref["deadline_misses"] + 5


def _short_log(path: str, n: int = 300) -> None:
    """A short flight-shaped log: ticks and poses at 50 Hz, events, the check attachment."""
    import numpy as np

    t0 = 1_700_000_000_000_000_000
    with FlightLogWriter(path) as w:
        w.attachment(
            "check.json",
            "application/json",
            json.dumps(
                {
                    "permissible_error_m": 0.01,
                    "segments": [{"index": 0, "t_start_s": 0.0, "t_end_s": 6.0, "dwell_time_exact_s": 1.0}],
                }
            ).encode(),
        )
        w.event("mission", "start", 0.0, t_ns=t0)
        for k in range(n):
            t = t0 + k * 20_000_000
            x = np.zeros(12)
            x[0], x[2], x[4] = 0.01 * k, 0.0, 2.0
            w.tick(
                {
                    "tick": k,
                    "t_mission_s": 0.02 * k,
                    "segment": 0,
                    "x": x.tolist(),
                    "error": [0.001, 0.0, 0.0, 0.0],
                    "position_error_m": 0.001,
                    "phase": "mission",
                },
                t_ns=t,
            )
            w.pose(x, t_ns=t + 1)
        w.event("mission", "complete", 0.02 * n, t_ns=t0 + n * 20_000_000)


def test_replay_live_delivers_every_message_of_a_log_in_order(tmp_path):
    from gcs_regulator.replay.live import Player

    path = str(tmp_path / "short.mcap")
    _short_log(path)
    logged = [(topic, t, bytes(m)) for topic, t, m in read_messages(path, decode=False)]
    player = Player(path, "127.0.0.1", 0, speed=20.0, say=lambda s: None)
    result: list[int] = []
    th = threading.Thread(target=lambda: result.append(player.run(wait_s=30, settle_s=0.3)), daemon=True)
    th.start()

    async def watch():
        c = await Client.connect(player.live.url)
        await c.pump(
            lambda c: {"/regulator/tick", "/vehicle/pose", "/events", "/regulator/dwell"} <= set(c.channels),
            10,
        )
        await c.subscribe(sorted(c.channels))
        order: list[int] = []
        orig = c.handle

        def handle(frame):
            if not isinstance(frame, str) and frame[0] == 1:
                order.append(int.from_bytes(frame[5:13], "little"))
            orig(frame)

        c.handle = handle
        await c.pump(
            lambda c: (
                sum(len(c.received.get(t, [])) for t in ("/regulator/tick", "/vehicle/pose", "/events"))
                >= len(logged)
            ),
            30,
        )
        await c.close()
        return c, order

    try:
        c, order = asyncio.run(watch())
        th.join(10)
    finally:
        player.close()
    assert result == [player.sent] and player.sent >= len(logged)
    for topic in ("/regulator/tick", "/vehicle/pose", "/events"):
        want = [(t, m) for tp, t, m in logged if tp == topic]
        assert c.received[topic] == want, topic  # every message, byte for byte, in log-time order
    assert order == sorted(order)  # across topics, too
    dwell = [json.loads(p) for _, p in c.received["/regulator/dwell"]]
    assert len(dwell) == 300 and dwell[-1]["dwell_remaining_s"] == pytest.approx(1.0 - 0.02 * 299)
    assert _validate(c, "/regulator/dwell") == 300 and _validate(c, "/vehicle/trail") >= 5


def test_replay_live_refuses_a_log_cut_short(tmp_path, capsys):
    from gcs_regulator.cli import main

    path = str(tmp_path / "short.mcap")
    _short_log(path)
    data = open(path, "rb").read()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: len(data) // 2])
    assert main(["replay", str(cut), "--live", "127.0.0.1:0"]) == 2
    err = capsys.readouterr().err
    assert "--repair" in err and str(cut) in err


def test_the_shipped_layout_is_the_generated_one_and_names_real_fields():
    """docs/foxglove/layout.json is what log.layout builds, and every topic and field it
    plots exists in the schemas the live view advertises."""
    import re

    from gcs_regulator.log import schemas
    from gcs_regulator.log.layout import layout_json
    from gcs_regulator.log.live import DERIVED

    shipped = open(os.path.join(HERE, "..", "docs", "foxglove", "layout.json")).read()
    assert shipped == layout_json(), (
        "regenerate: python -m gcs_regulator.log.layout > docs/foxglove/layout.json"
    )
    known = {
        "/mission/path": schemas.FOXGLOVE_POSES_IN_FRAME,
        "/vehicle/pose": schemas.FOXGLOVE_POSE_IN_FRAME,
        "/regulator/tick": schemas.TICK,
        "/events": schemas.EVENT,
        **DERIVED,
    }
    doc = json.loads(shipped)
    refs = re.findall(r'"(?:value|topicPath)": "([^"]+)"', shipped)
    topics_3d = [t for t in re.findall(r'"(/[a-z/_]+)": \{', shipped)]
    assert len(refs) >= 10 and len(topics_3d) == 4 and doc["version"] == 1
    for ref in refs + topics_3d:
        topic, _, field = ref.partition(".")
        assert topic in known, ref
        if field:
            name = re.match(r"[a-z_0-9]+", field).group(0)
            assert name in known[topic]["properties"], ref


def test_a_late_subscriber_gets_the_path_published_before_it_came(tmp_path):
    """/mission/path is written once, at the start: a client that connects and subscribes
    afterwards still receives it (latched topics are sent again on subscribe)."""
    live = LiveServer("127.0.0.1", 0)
    w = FlightLogWriter(str(tmp_path / "late.mcap"), live=live)

    async def go():
        w.path_poses([[0.0, 0.0, 1.0], [1.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
        w.event("start", "before any client")
        await asyncio.sleep(0.5)  # the writer's thread has published both by now
        c = await Client.connect(live.url)
        await c.pump(lambda c: "/mission/path" in c.channels, 10)
        await c.subscribe(["/mission/path", "/events"])
        await c.pump(lambda c: c.received.get("/mission/path") and c.received.get("/events"), 10)
        path = json.loads(c.received["/mission/path"][-1][1])
        await c.close()
        return path

    try:
        path = asyncio.run(go())
    finally:
        w.close()
        live.close()
    assert len(path["poses"]) == 3 and path["poses"][1]["position"]["x"] == 1.0
