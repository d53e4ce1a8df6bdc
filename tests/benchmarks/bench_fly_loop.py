"""Benchmark of the fly loop against the built-in vehicle (a script, not a test).

    python tests/benchmarks/bench_fly_loop.py --rate 200 --speed 1
    python tests/benchmarks/bench_fly_loop.py --rate 200 --speed 1 --live   # a Foxglove client subscribed to every topic

Flies the paper mission with logging on and prints the achieved loop rate (vehicle time
and wall), deadline misses, tick latency p50/p99 (telemetry received → setpoint sent) and
period jitter.  Targets (fly issue): 200 Hz with no deadline misses over 60 s, p99 ≤ 2 ms;
with ``--live`` (live issue) p99 within 10 % of the run without.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import os
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from gcs_regulator.fly import FlyOptions, fly  # noqa: E402
from gcs_regulator.log.reader import read_messages  # noqa: E402
from gcs_regulator.mission.toml_file import load_mission  # noqa: E402
from results import keep  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--rate", type=float, default=200.0)
    ap.add_argument("--speed", type=float, default=1.0)
    ap.add_argument(
        "--mission",
        default=os.path.join(os.path.dirname(__file__), "..", "..", "missions", "paper_example.toml"),
    )
    ap.add_argument(
        "--live",
        action="store_true",
        help="serve the flight live, with a client (its own process) subscribed to the layout's topics",
    )
    ap.add_argument(
        "--live-all", action="store_true", help="with --live: the client subscribes to every topic"
    )
    ap.add_argument(
        "--loop-delay-ms",
        type=float,
        default=None,
        help="predict over this loop delay (fly --loop-delay-ms): its cost per tick",
    )
    a = ap.parse_args()
    path = os.path.join(tempfile.mkdtemp(), "bench.mcap")
    clients: list = []

    def say(
        line: str,
    ) -> (
        None
    ):  # the client (its own process, as the Foxglove app) connects when fly says where the live view is
        if "live view on ws://" in line:
            url = line.split("live view on ", 1)[1].split()[0]
            clients.append(
                subprocess.Popen(
                    [sys.executable, os.path.join(os.path.dirname(__file__), "live_client.py"), url]
                    + (["--all"] if a.live_all else []),
                    stdout=subprocess.PIPE,
                    text=True,
                )
            )

    t0 = time.monotonic()
    s = fly(
        load_mission(a.mission),
        FlyOptions(
            sim=True,
            sim_speed=a.speed,
            rate_hz=a.rate,
            log_path=path,
            quiet=True,
            live=("127.0.0.1", 0) if a.live else None,
            loop_delay_ms=a.loop_delay_ms,
        ),
        say=say,
    )
    wall = time.monotonic() - t0
    received = json.loads(clients[0].communicate(timeout=60)[0] or "{}") if clients else {}
    ticks = [
        m for _, _, m in read_messages(path, topics={"/regulator/tick"}) if m["phase"] in ("mission", "hover")
    ]
    lat = np.array([t["latency_ms"] for t in ticks])
    per = np.diff([t["time_boot_ms"] for t in ticks])
    out = {
        "rate_hz_requested": a.rate,
        "speed": a.speed,
        "completed": s.completed,
        "ticks": len(ticks),
        "duration_vehicle_s": (ticks[-1]["time_boot_ms"] - ticks[0]["time_boot_ms"]) / 1000.0,
        "loop_rate_hz_vehicle": s.loop_rate_hz,
        "loop_rate_hz_wall": s.loop_rate_hz * a.speed,
        "deadline_misses": s.deadline_misses,
        "telemetry_gaps": s.telemetry_gaps,
        "latency_p50_ms": float(np.percentile(lat, 50)),
        "latency_p99_ms": float(np.percentile(lat, 99)),
        "latency_max_ms": float(lat.max()),
        "period_jitter_ms": float(np.std(per)),
        "period_max_ms": float(per.max()),
        "waypoint_errors_m": s.waypoint_errors_m,
        "wall_s": wall,
        "log_bytes": os.path.getsize(path),
        "loop_delay_s": s.loop_delay_s,
        "live": a.live,
        "live_all_topics": a.live_all,
        "live_messages_received": sum(received.values()),
        "live_ticks_received": received.get("/regulator/tick", 0),
    }
    print(json.dumps(out, indent=1))
    if not a.live:
        keep(f"fly_loop_{a.rate:g}hz", out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
