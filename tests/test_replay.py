import json
import os
import socket
import struct
from collections import Counter

import numpy as np
import pytest

from conftest import ROOT
from gcs_regulator import replay
from gcs_regulator.cli import main
from gcs_regulator.fly import FlyOptions, fly
from gcs_regulator.log.reader import ReadStatus, read_messages
from gcs_regulator.mission.toml_file import load_mission

pytestmark = pytest.mark.network
HOP = str(ROOT / "missions" / "short_hop.toml")


@pytest.fixture(scope="module")
def hop_flight(tmp_path_factory):
    path = str(tmp_path_factory.mktemp("replay") / "hop.mcap")
    # its velocity estimate 2 cm/s off its position's rate in x, as a real autopilot's can be (sim/estimate.py)
    s = fly(
        load_mission(HOP),
        FlyOptions(
            sim=True,
            sim_speed=4.0,
            log_path=path,
            quiet=True,
            hover_s=2.0,
            sim_extra=("--velocity-bias", "0.02,0,-0.01"),
        ),
    )
    assert s.completed
    return s, path


def test_replay_summary_equals_fly_summary(hop_flight, capsys):
    s, path = hop_flight
    assert main(["replay", path, "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    m = r["metrics"]
    for key in (
        "waypoint_errors_m",
        "max_error_after_dwell_m",
        "rms_error_after_dwell_m",
        "loop_rate_hz",
        "deadline_misses",
        "telemetry_gaps",
        "ticks",
        "latency_p50_ms",
        "latency_p99_ms",
        "jitter_ms",
        "arrival_s",
        "max_error_after_each_dwell_m",
    ):
        assert m[key] == pytest.approx(getattr(s, key), rel=1e-12, abs=1e-12), key
    assert m["error_after_each_dwell_m"] == pytest.approx(s.error_after_each_dwell_m, rel=1e-12)
    assert r["fly_summary"]["waypoint_errors_m"] == pytest.approx(s.waypoint_errors_m)
    assert (
        r["complete"] and r["mission"] == "short-hop-lead-in"
    )  # from the ground: the lead-in from the measured hover is what was flown
    assert r["velocity_bias"]["mean_m_s"] == pytest.approx(
        [0.02, 0.0, -0.01], abs=5e-4
    )  # what the bias estimate removed
    assert r["velocity_bias"]["bandwidth_rad_s"] == 5.0
    assert main(["replay", path]) == 0
    out = capsys.readouterr().out
    assert "the flight agrees with the check" in out and "/regulator/tick" in out
    assert "velocity estimate less the position's rate (x, y, z): mean [" in out
    assert "ATTITUDE paired with each position: " in out


def test_replay_gives_the_attitude_age_the_streams_had(hop_flight, capsys):
    """Each tick's attitude age, against the raw messages of the same log: the position's stamp
    less the age is the stamp of an ATTITUDE that came over the link (the built-in face starts
    each stream when asked, so their phases differ by chance); replay's median and largest
    are those of the mission's and hover's ticks."""
    s, path = hop_flight
    assert main(["replay", path, "--json"]) == 0
    age = json.loads(capsys.readouterr().out)["attitude_age_ms"]
    att, ticks = set(), []
    for topic, _, m in read_messages(path, topics={"/mavlink/in/ATTITUDE", "/regulator/tick"}):
        if topic == "/mavlink/in/ATTITUDE":
            att.add(m["time_boot_ms"])
        elif m["phase"] in ("mission", "hover"):
            ticks.append((m["time_boot_ms"], m["attitude_age_ms"]))
    assert len(ticks) > 100
    assert all(round(ms - a) in att for ms, a in ticks)
    ages = np.array([a for _, a in ticks])
    assert age["median"] == pytest.approx(float(np.median(ages))) and age["max"] == pytest.approx(
        float(np.max(np.abs(ages)))
    )
    assert -20.0 < age["median"] < 20.0 and age["max"] <= 50.0


def test_export_tlog_counts_match(hop_flight, tmp_path):
    from gcs_regulator.link.mavlink import mavutil

    s, path = hop_flight
    assert main(["replay", path, "--export", "tlog", str(tmp_path)]) == 0
    tlog = next(tmp_path.glob("*.tlog"))
    conn = mavutil.mavlink_connection(str(tlog))
    got = Counter()
    while True:
        m = conn.recv_match()
        if m is None:
            break
        if m.get_type() != "BAD_DATA":
            got[m.get_type()] += 1
    want = Counter()
    for topic, _, _ in read_messages(path, decode=False):
        if topic.startswith(("/mavlink/in/", "/mavlink/out/")):  # both directions, as a MAVProxy tlog
            want[topic.split("/")[-1]] += 1
    assert got == want and sum(got.values()) > 500
    assert got["SET_ATTITUDE_TARGET"] > 500 and got["HEARTBEAT"] > 10


def test_export_csv(hop_flight, tmp_path):
    import csv

    s, path = hop_flight
    files = replay.export_csv(path, str(tmp_path))
    tick_csv = [f for f in files if f.endswith("regulator__tick.csv")][0]
    rows = list(csv.DictReader(open(tick_csv)))
    assert len(rows) > s.ticks and "error_norm_m" in rows[0]
    assert not any(k.split(".")[-1].isdigit() for k in rows[0]), "the tick's arrays have named entries"
    ticks = [m for _, _, m in read_messages(path, topics={"/regulator/tick"})]
    assert len(rows) == len(ticks)
    for row, tick in zip(rows[::97], ticks[::97]):  # the named columns hold the record's entries
        assert float(row["x.vz_m_s"]) == pytest.approx(tick["x"][5])
        assert float(row["w.ref_yaw_d1_rad_s"]) == pytest.approx(tick["w"][13])
        assert float(row["u.thrust_n"]) == pytest.approx(tick["u"][0])
        assert float(row["d_hat_m_s2.z"]) == pytest.approx(tick["d_hat_m_s2"][2])


def test_export_keeps_every_field_and_parquet_types_them(tmp_path):
    """A field only later records have is a column (none is dropped), in CSV and in Parquet;
    Parquet's columns are typed (an int column that also holds floats is float)."""
    import csv

    import pyarrow.parquet as pq

    p = _foreign_log(
        tmp_path / "fields.mcap",
        [{"a": 1}, {"a": 2.5, "late": "yes"}, {"a": 3, "nested": {"b": True}, "v": [1, 2]}],
    )
    assert main(["replay", str(p), "--export", "csv", str(tmp_path / "csv")]) == 0
    assert main(["replay", str(p), "--export", "parquet", str(tmp_path / "pq")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "csv" / "other__topic.csv")))
    assert set(rows[0]) == {"log_time_ns", "a", "late", "nested.b", "v.0", "v.1"}
    assert [r["late"] for r in rows] == ["", "yes", ""]
    table = pq.read_table(tmp_path / "pq" / "other__topic.parquet")
    assert table.schema.field("a").type == "double" and table.schema.field("nested.b").type == "bool"
    assert table.column("a").to_pylist() == [1.0, 2.5, 3.0]
    assert table.column("late").to_pylist() == [None, "yes", None]


def test_parquet_export_holds_what_the_log_holds(hop_flight, tmp_path):
    import pyarrow.parquet as pq

    _, path = hop_flight
    files = replay.export_parquet(path, str(tmp_path))
    counts = Counter(t for t, _, _ in read_messages(path, decode=False))
    assert len(files) == len(counts)
    tick = pq.read_table(tmp_path / "regulator__tick.parquet")
    assert tick.num_rows == counts["/regulator/tick"]
    ticks = [m for _, _, m in read_messages(path, topics={"/regulator/tick"})]
    assert tick.column("x.z_m").to_pylist() == pytest.approx([m["x"][4] for m in ticks])
    assert tick.column("phase").to_pylist() == [m["phase"] for m in ticks]


def test_replay_of_a_tlog_counts_what_it_holds_and_refuses_mcap_only_actions(hop_flight, tmp_path, capsys):
    """An exported tlog read back (pymavlink's reader): messages per sender as the log counted
    them, the vehicle's system, its arming, the path's top near the mission's."""
    s, path = hop_flight
    tlog = tmp_path / "hop.tlog"
    assert main(["replay", path, "--export", "tlog", str(tlog)]) == 0
    capsys.readouterr()
    assert main(["replay", str(tlog), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["format"] == "tlog" and r["vehicle_system"] == 1
    got = Counter()
    for name, c in r["channels"].items():
        got[name.split(" from ")[0]] += c["messages"]
    want = Counter(
        t.split("/")[-1]
        for t, _, _ in read_messages(path, decode=False)
        if t.startswith(("/mavlink/in/", "/mavlink/out/"))
    )
    assert got == want
    assert any(m["armed"] for m in r["modes"]) and r["armed_s"] > 5.0
    ticks = [m for _, _, m in read_messages(path, topics={"/regulator/tick"})]
    assert r["path"]["max_m"][2] == pytest.approx(max(m["x"][4] for m in ticks), abs=0.05)
    assert main(["replay", str(tlog)]) == 0
    assert "vehicle: system 1" in capsys.readouterr().out
    assert main(["replay", str(tlog), "--plot", str(tmp_path / "p")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "--plot" in err and "MCAP" in err


def test_stream_delivers_in_order_with_timing(hop_flight):
    """Every recorded vehicle packet arrives, in order and intact, over loopback, and the
    send schedule is the recorded timing / speed — on a simulated clock, so the test does
    not depend on how the machine schedules processes."""
    from gcs_regulator.link.mavlink import mavlink

    s, path = hop_flight
    packets = list(replay.raw_vehicle_packets(path))
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 8 << 20)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(2.0)
    port = sock.getsockname()[1]
    now = [0.0]

    def sleep(dt):
        now[0] += dt

    sent = []
    received = []
    parser = mavlink.MAVLink(None)

    def on_send(t, buf):  # drain as we go: the receive buffer never overflows
        sent.append((t, bytes(buf)))
        data = sock.recv(4096)
        msg = parser.parse_char(data)
        assert msg is not None and msg.get_type() != "BAD_DATA"
        received.append(bytes(msg.get_msgbuf()))

    speed = 2.0
    try:
        n = replay.stream(
            path,
            f"udpout:127.0.0.1:{port}",
            speed,
            say=lambda s: None,
            clock=lambda: now[0],
            sleep=sleep,
            on_send=on_send,
        )
    finally:
        sock.close()
    assert n == len(packets)
    assert received == [b for _, b in packets]
    t_rec = (np.array([t for t, _ in packets]) - packets[0][0]) / 1e9
    t_sent = np.array([t for t, _ in sent])
    np.testing.assert_allclose(t_sent, t_rec / speed, rtol=0, atol=1e-9)


def test_truncated_logs_recovered_with_warning(hop_flight, tmp_path, capsys):
    s, path = hop_flight
    data = open(path, "rb").read()
    full = sum(1 for _ in read_messages(path, decode=False))
    rng = np.random.default_rng(11)
    for cut in sorted(rng.integers(len(data) // 10, len(data) - 100, 4)):
        p = tmp_path / f"cut{cut}.mcap"
        p.write_bytes(data[:cut])
        st = ReadStatus(str(p), 0)
        n = sum(1 for _ in read_messages(str(p), st, decode=False))
        assert not st.complete and 0 < n < full
        assert main(["replay", str(p)]) == 0
        err = capsys.readouterr().err
        assert "cut short" in err and "recovered" in err


@pytest.mark.parametrize("content", [b"", os.urandom(5000), b"\x89MCAP0\r\n" + os.urandom(300)])
def test_garbage_files_exit_2(tmp_path, capsys, content):
    p = tmp_path / "bad.mcap"
    p.write_bytes(content)
    assert main(["replay", str(p)]) == 2
    err = capsys.readouterr().err
    assert str(p) in err and err.count("\n") <= 2
    assert "not an MCAP" in err or "empty" in err or "no readable" in err


def _foreign_log(p, records):
    """An MCAP of another library's: JSON ``records`` on one channel, /other/topic."""
    from mcap.writer import Writer

    with open(p, "wb") as fh:
        w = Writer(fh)
        w.start(profile="", library="other")
        sid = w.register_schema("x", "jsonschema", b"{}")
        cid = w.register_channel("/other/topic", "json", sid)
        for i, rec in enumerate(records):
            w.add_message(cid, log_time=i * 1000, publish_time=i * 1000, data=json.dumps(rec).encode())
        w.finish()
    return p


def test_foreign_mcap_generic_summary(tmp_path, capsys):
    p = _foreign_log(tmp_path / "foreign.mcap", [{"v": i} for i in range(10)])
    assert main(["replay", str(p)]) == 0
    out = capsys.readouterr().out
    assert "/other/topic" in out and "generic summary" in out
    assert main(["replay", str(p), "--export", "csv", str(tmp_path / "csv")]) == 0
    assert (tmp_path / "csv" / "other__topic.csv").exists()
    assert main(["replay", str(p), "--reanalyse"]) == 2


def test_plots_and_reanalysis(hop_flight, tmp_path, capsys):
    s, path = hop_flight
    assert (
        main(["replay", path, "--plot", str(tmp_path), "--reanalyse", "--plant", "attitude", "--gain", "lqr"])
        == 0
    )
    out = capsys.readouterr().out
    assert "re-analysis with design attitude/lqr" in out
    rms = float(out.split("RMS difference flown vs simulated position error: ")[1].split()[0])
    assert rms < 0.02
    for f in ("path3d", "tracking", "error", "timer", "setpoints", "timing"):
        assert (tmp_path / f"{f}.png").stat().st_size > 10_000


def test_fast_reader_equals_mcap_reader(hop_flight):
    from mcap.reader import make_reader

    s, path = hop_flight
    ours = [(t, ts, bytes(m)) for t, ts, m in read_messages(path, decode=False)]
    with open(path, "rb") as fh:
        theirs = [
            (c.topic, m.log_time, m.data) for _, c, m in make_reader(fh).iter_messages(log_time_order=False)
        ]
    assert ours == theirs and len(ours) > 1000


def test_ground_station_heartbeat_at_its_rate_from_connect_to_close(hop_flight):
    """The flight's own HEARTBEAT (type GCS) goes out at link.failsafes' rate in wall time from
    connect to close: before arming, through the loop, after it."""
    from gcs_regulator.link import failsafes
    from gcs_regulator.link.mavlink import mavlink

    period = 1.0 / failsafes.GCS_HEARTBEAT_HZ
    s, path = hop_flight
    beats = [(t, m) for topic, t, m in read_messages(path, topics={"/mavlink/out/HEARTBEAT"})]
    assert beats and all(
        m["type"] == mavlink.MAV_TYPE_GCS and m["autopilot"] == mavlink.MAV_AUTOPILOT_INVALID
        for _, m in beats
    )
    ticks = [t for topic, t, _ in read_messages(path, decode=False, topics={"/regulator/tick"})]
    span_s = (ticks[-1] - ticks[0]) / 1e9
    in_loop = [t for t, _ in beats if ticks[0] <= t <= ticks[-1]]
    assert len(in_loop) >= int(0.9 * span_s / period) - 1
    gaps = np.diff(np.array(in_loop)) / 1e9
    # at its rate: the log stamps a beat when it is written, and on a loaded machine one written
    # late is followed by one on time, so the median is the period, not every gap
    assert np.median(gaps) == pytest.approx(period, rel=0.3)
    every = np.array([t for t, _ in beats])
    out = [t for topic, t, _ in read_messages(path, decode=False, topics={"/mavlink/raw/out"})]
    arm = next(
        t
        for topic, t, m in read_messages(path, topics={"/mavlink/out/COMMAND_LONG"})
        if m["command"] == mavlink.MAV_CMD_COMPONENT_ARM_DISARM
    )
    assert (
        every[0] < arm and every[0] - out[0] < 0.1e9
    )  # the first packet the ground station sends is a heartbeat, long before arming
    assert every[-1] > ticks[-1] - 0.6e9  # ... and they go on to the end
    assert (
        np.max(np.diff(every)) / 1e9 < 1.0 and len(every) >= int(0.9 * (out[-1] - out[0]) / 1e9 / period) - 1
    )


def test_repair_writes_a_complete_indexed_log(hop_flight, tmp_path, capsys):
    """A log cut at 60 % (as a killed fly leaves it): the indexed reader cannot use it; replay
    --repair writes every whole record into a file mcap.make_reader reads in full."""
    from mcap.reader import make_reader

    s, path = hop_flight
    cut = tmp_path / "cut.mcap"
    data = open(path, "rb").read()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    with open(cut, "rb") as fh:
        with pytest.raises(Exception):
            make_reader(fh).get_summary() or next(iter(make_reader(fh).iter_messages()))
    st = ReadStatus(str(cut), 0)
    recoverable = sum(1 for _ in read_messages(str(cut), st, decode=False))
    out = tmp_path / "repaired.mcap"
    assert main(["replay", str(cut), "--repair", str(out), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert not r["source_complete"] and r["messages"] == recoverable > 1000
    with open(out, "rb") as fh:
        reader = make_reader(fh)
        assert (
            reader.get_summary() is not None and reader.get_summary().statistics.message_count == recoverable
        )
        assert sum(1 for _ in reader.iter_messages()) == recoverable
        assert {a.name for a in reader.iter_attachments()} >= {"mission.toml"}
    assert main(["replay", str(out)]) == 0  # and replay reads it without a warning
    assert "cut short" not in capsys.readouterr().err


def test_every_logged_message_matches_its_channels_schema(hop_flight):
    """Each JSON message of a flight log validates against the JSON schema of its channel."""
    import jsonschema
    from mcap.reader import make_reader

    s, path = hop_flight
    with open(path, "rb") as fh:
        reader = make_reader(fh)
        validators = {}
        n = 0
        for schema, channel, message in reader.iter_messages():
            if channel.message_encoding != "json":
                continue
            v = validators.get(channel.id)
            if v is None:
                v = validators[channel.id] = jsonschema.Draft202012Validator(json.loads(schema.data))
            errors = list(v.iter_errors(json.loads(message.data)))
            assert not errors, (channel.topic, errors[0].message)
            n += 1
    assert n > 5000 and len(validators) > 10


#: struct codes of the dataflash format characters the fixture writes (pymavlink's DFReader reads
#: 'L' as an int32 of 1e-7 degrees)
_DF = {"Q": "Q", "B": "B", "L": "i", "f": "f"}


def _dataflash(path, records) -> None:
    """A minimal ArduPilot dataflash log: one FMT record per (name, format, labels, rows), then
    its rows (header 0xA3 0x95, type id)."""
    out = bytearray()
    for k, (name, fmt, labels, rows) in enumerate(records):
        tid, body = 200 + k, "<" + "".join(_DF[c] for c in fmt)
        out += struct.pack(
            "<3BBB4s16s64s",
            0xA3,
            0x95,
            128,
            tid,
            3 + struct.calcsize(body),
            name.encode(),
            fmt.encode(),
            labels.encode(),
        )
        for row in rows:
            out += struct.pack("<3B", 0xA3, 0x95, tid) + struct.pack(body, *row)
    path.write_bytes(bytes(out))


def test_replay_truth_measures_the_flight_against_the_simulators_truth(hop_flight, tmp_path, capsys):
    """An ArduPilot SITL's truth (SIM: Lat, Lng, Alt at each tick's time, about ORGN, the EKF
    origin) put 4 / −7 / 3 cm off the estimate the flight fed back: replay --truth finds the
    estimate that far off, and its errors in truth are those computed here from the ticks and
    the truth as logged (pymap3d's NED of the rounded Lat, Lng); a dataflash log without SIM
    records is one line, exit 2."""
    import pymap3d

    from gcs_regulator.mission.geodesy import nwu_to_geodetic

    s, path = hop_flight
    ticks = [m for _, _, m in read_messages(path, topics={"/regulator/tick"}) if m["phase"] == "mission"]
    t = np.array([m["time_boot_ms"] for m in ticks]) / 1000.0
    est = np.array([np.asarray(m["x"])[[0, 2, 4]] for m in ticks])
    ref = est - np.array([m["error"][:3] for m in ticks])
    offset = np.array([0.04, -0.07, 0.03])
    origin = (-35.363261, 149.165230, 584.0)
    geo = nwu_to_geodetic(est - offset, origin)
    sim = [
        (int(round(tk * 1e6)), int(round(g[0] * 1e7)), int(round(g[1] * 1e7)), float(g[2]))
        for tk, g in zip(t, geo)
    ]
    orgn = [(int(round(t[0] * 1e6)), 0, int(round(origin[0] * 1e7)), int(round(origin[1] * 1e7)), origin[2])]
    bin_path = tmp_path / "00000001.BIN"
    _dataflash(
        bin_path,
        [("ORGN", "QBLLf", "TimeUS,Type,Lat,Lng,Alt", orgn), ("SIM", "QLLf", "TimeUS,Lat,Lng,Alt", sim)],
    )
    assert main(["replay", path, "--truth", str(bin_path), "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    tr = r["truth"]
    # the truth as logged: 1e-7° steps (≈ 1 cm), Alt as a float32
    n, e, d = pymap3d.geodetic2ned(
        np.array([q[1] for q in sim]) / 1e7,
        np.array([q[2] for q in sim]) / 1e7,
        np.array([q[3] for q in sim], np.float32).astype(float),
        origin[0],
        origin[1],
        origin[2],
    )
    truth = np.column_stack([n, -e, -d])
    assert tr["estimate_less_truth_mean_m"] == pytest.approx((est - truth).mean(axis=0).tolist(), abs=1e-6)
    assert tr["estimate_less_truth_mean_m"] == pytest.approx(
        offset.tolist(), abs=0.006
    )  # half a step: ≤ 5.6 mm
    err = np.linalg.norm(truth - ref, axis=1)
    tm = np.array([m["t_mission_s"] for m in ticks])
    after = tm >= r["segments"][0]["predicted_exact_s"]
    assert tr["rms_error_after_dwell_m"] == pytest.approx(float(np.sqrt(np.mean(err[after] ** 2))), rel=1e-6)
    assert tr["max_error_after_dwell_m"] == pytest.approx(float(err[after].max()), rel=1e-6)
    want = [err[int(np.argmin(np.abs(tm - tj)))] for tj in replay.load(path).mission().times_s[1:]]
    assert tr["waypoint_errors_m"] == pytest.approx(want, abs=1e-6)
    assert main(["replay", path, "--truth", str(bin_path)]) == 0
    assert "in the simulator's truth: waypoint errors [" in capsys.readouterr().out
    _dataflash(bin_path, [("ORGN", "QBLLf", "TimeUS,Type,Lat,Lng,Alt", orgn)])
    assert main(["replay", path, "--truth", str(bin_path)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and "0 SIM records" in lines[0], lines


def test_replay_json_is_one_object_with_the_reanalysis_and_numbers(hop_flight, capsys):
    """With --json stdout is one JSON object: the reanalysis inside it (not text after it) and
    the vehicle's numbers as numbers (the log's metadata holds repr()s)."""
    s, path = hop_flight
    assert main(["replay", path, "--reanalyse", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)  # one object: json.loads refuses trailing text
    assert r["reanalysis"]["segments"] and isinstance(r["vehicle"]["mass_kg"], float)


def test_a_table_row_is_the_flights_own_summary_and_its_run(hop_flight, tmp_path):
    """replay.table: one row per log, from the log's summary and its ``run`` metadata."""
    from gcs_regulator.replay.table import main as table_main, render

    s, path = hop_flight
    rows = tmp_path / "rows.json"
    assert table_main(["rows", path, "--into", str(rows), "--group", "Built-in", "--title", "hop"]) == 0
    (r,) = json.loads(rows.read_text())
    assert r["waypoint_errors_m"] == pytest.approx(s.waypoint_errors_m)
    assert r["rms_error_after_dwell_m"] == pytest.approx(s.rms_error_after_dwell_m)
    assert r["command"].startswith("from Python: ")  # fly() called in-process, not the CLI
    assert r["commit"] and r["started_utc"].endswith("Z")
    assert r["mission"] == "short-hop" and r["eps_s_m"] == 0.02 and r["completed"]
    page = render([r])
    assert "## Built-in" in page and f"commit `{r['commit']}`" in page


def test_the_flights_page_is_its_rows_rendered():
    from gcs_regulator.replay.table import render

    rows = json.loads((ROOT / "docs" / "measurements" / "flights.json").read_text())
    page = (ROOT / "docs" / "measurements.md").read_text()
    assert page == render(rows), (
        "docs/measurements.md is stale: python -m gcs_regulator.replay.table render "
        "docs/measurements/flights.json > docs/measurements.md"
    )


def test_last_is_the_newest_log_in_flights(tmp_path):
    """``replay --last`` and ``identify --last`` take the newest ``flights/*.mcap``; with no log
    and no --last, or --last and no flights, one line and exit 2."""
    import os
    import shutil
    import subprocess
    import sys

    src = ROOT / "tests" / "data" / "arducopter_sitl_identify.mcap"
    (tmp_path / "flights").mkdir()
    old, new = tmp_path / "flights" / "a.mcap", tmp_path / "flights" / "b.mcap"
    shutil.copy(src, old)
    shutil.copy(src, new)
    os.utime(old, (1_000_000_000, 1_000_000_000))

    def run(*args):
        return subprocess.run([sys.executable, "-m", "gcs_regulator.cli", *args], cwd=tmp_path,
                              capture_output=True, text=True, timeout=300)  # fmt: skip

    for cmd in ("replay", "identify"):  # (the trimmed identification log: identify reads it, replay names it)
        r = run(cmd, "--last")
        said = r.stdout + r.stderr
        assert "flights/b.mcap" in said and "a.mcap" not in said, said[-500:]
    r = run("replay")
    assert r.returncode == 2 and "--last" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    shutil.rmtree(tmp_path / "flights")
    r = run("identify", "--last")
    assert r.returncode == 2 and "no .mcap flight log" in r.stderr


def test_every_measurement_row_names_a_clean_commit():
    rows = json.loads((ROOT / "docs" / "measurements" / "flights.json").read_text())
    dirty = [r["title"] for r in rows if "+dirty" in r["commit"] or r["commit"] == "unknown"]
    assert not dirty, f"flown from a dirty tree or an unknown commit: {dirty} (fly them again)"
