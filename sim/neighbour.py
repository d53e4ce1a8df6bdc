"""A second ground station beside ``fly``, as QGroundControl behaves on a shared vehicle.

Every second a GCS HEARTBEAT.  When it first hears the vehicle, what QGroundControl does as it
connects: the stream rates of its ArduPilot plugin (``APMFirmwarePlugin::initializeStreamRates``:
REQUEST_DATA_STREAM for seven groups at its default rates, SET_MESSAGE_INTERVAL of HOME_POSITION
and EXTENDED_SYS_STATE at 1 Hz; PX4 ignores the first), a parameter list request, a mission
download (MISSION_REQUEST_LIST → MISSION_REQUEST_INT per item → MISSION_ACK) and a
MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION — the traffic whose replies ``fly`` must not take
for its own.  With ``--every S`` it does all of it again every S s (a harsher station than
QGroundControl, which downloads once).  Used to rehearse a flight through a router (MAVProxy
``--out`` to two ports).

    python -m sim.neighbour udp:127.0.0.1:14551 --sysid 254 --duration 120
"""

from __future__ import annotations

import argparse
import collections
import sys
import time

from gcs_regulator.link.mavlink import connect, mavlink

#: QGroundControl's default ArduPilot stream rates (Hz; APMMavlinkStreamRateSettings)
QGC_STREAM_RATES_HZ = (
    (mavlink.MAV_DATA_STREAM_RAW_SENSORS, 2),
    (mavlink.MAV_DATA_STREAM_EXTENDED_STATUS, 2),
    (mavlink.MAV_DATA_STREAM_RC_CHANNELS, 2),
    (mavlink.MAV_DATA_STREAM_POSITION, 3),
    (mavlink.MAV_DATA_STREAM_EXTRA1, 10),
    (mavlink.MAV_DATA_STREAM_EXTRA2, 10),
    (mavlink.MAV_DATA_STREAM_EXTRA3, 3),
)


def run(
    url: str, sysid: int, compid: int, every_s: float, duration_s: float, say=print
) -> collections.Counter:
    conn = connect(url, sysid, compid)
    got: collections.Counter = collections.Counter()
    target = None
    next_hb, next_round, end = 0.0, 0.0, time.monotonic() + duration_s
    items_left: list[int] = []
    try:
        while time.monotonic() < end:
            now = time.monotonic()
            if now >= next_hb:
                conn.mav.heartbeat_send(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
                next_hb = now + 1.0
                got["heartbeats_sent"] += 1
            if target is not None and now >= next_round:
                ts, tc = target
                for stream, hz in QGC_STREAM_RATES_HZ:
                    conn.mav.request_data_stream_send(ts, tc, stream, hz, 1)
                for msg_id in (
                    mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                    mavlink.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                ):
                    conn.mav.command_long_send(
                        ts, tc, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0, msg_id, 1e6, 0, 0, 0, 0, 0
                    )
                conn.mav.param_request_list_send(ts, tc)
                conn.mav.mission_request_list_send(ts, tc, mavlink.MAV_MISSION_TYPE_MISSION)
                conn.mav.command_long_send(
                    ts,
                    tc,
                    mavlink.MAV_CMD_REQUEST_MESSAGE,
                    0,
                    mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                )
                got["rounds"] += 1
                next_round = now + every_s if every_s > 0 else float("inf")
            msg = conn.recv_match(blocking=True, timeout=0.05)
            if msg is None:
                continue
            kind = msg.get_type()
            got[kind] += 1
            if kind == "HEARTBEAT" and target is None and msg.type != mavlink.MAV_TYPE_GCS:
                target = (msg.get_srcSystem(), msg.get_srcComponent())
            elif kind == "MISSION_COUNT" and getattr(msg, "target_system", sysid) == sysid and target:
                items_left = list(range(msg.count))
                if not items_left:
                    conn.mav.mission_ack_send(
                        *target, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION
                    )
            if kind in ("MISSION_COUNT", "MISSION_ITEM_INT") and items_left and target:
                if kind == "MISSION_ITEM_INT" and msg.seq in items_left:
                    items_left.remove(msg.seq)
                if items_left:
                    conn.mav.mission_request_int_send(
                        *target, items_left[0], mavlink.MAV_MISSION_TYPE_MISSION
                    )
                else:
                    conn.mav.mission_ack_send(
                        *target, mavlink.MAV_MISSION_ACCEPTED, mavlink.MAV_MISSION_TYPE_MISSION
                    )
                    got["missions_downloaded"] += 1
    except KeyboardInterrupt:
        pass
    finally:
        conn.close()
    keys = ("heartbeats_sent", "rounds", "PARAM_VALUE", "missions_downloaded", "COMMAND_ACK", "HEARTBEAT")
    say("neighbour: " + ", ".join(f"{k} {got[k]}" for k in keys))
    return got


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim.neighbour", description=__doc__.split("\n")[0])
    p.add_argument("url", help="where the vehicle (or the router's second output) is")
    p.add_argument("--sysid", type=int, default=255, help="this station's system id (QGroundControl: 255)")
    p.add_argument("--compid", type=int, default=190, help="its component id (QGroundControl: 190)")
    p.add_argument(
        "--every",
        type=float,
        default=0.0,
        help="s between rounds of requests (default 0: one round as it connects, as QGroundControl)",
    )
    p.add_argument("--duration", type=float, default=120.0)
    args = p.parse_args(argv)
    import signal

    signal.signal(signal.SIGTERM, signal.default_int_handler)
    run(
        args.url,
        args.sysid,
        args.compid,
        args.every,
        args.duration,
        say=lambda s: print(s, file=sys.stderr, flush=True),
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
