"""Benchmarks of the built-in vehicle (a script).

    python tests/benchmarks/bench_sim.py

1. Simulated seconds per wall second with no client (``--speed`` very large, so the loop
   runs as fast as it can).  Target ≥ 50×.
2. CPU used at real time with ATTITUDE and LOCAL_POSITION_NED at 50 Hz, as a subprocess,
   measured from /proc (user + system time over 20 s).  Target ≤ 10 % of one core.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import threading
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))

from gcs_regulator.link.gcs import GroundLink  # noqa: E402
from gcs_regulator.link.mavlink import local_port, mavlink  # noqa: E402
from sim.vehicle import SimConfig, SimVehicle  # noqa: E402


def speed_no_client(wall_s: float = 5.0) -> float:
    v = SimVehicle(SimConfig(url="udpout:127.0.0.1:9", speed=1e6))  # discard port, nobody listens
    th = threading.Thread(target=v.run, daemon=True)
    v.step_to(0.01)  # compile
    t_sim0, t0 = v.t, time.monotonic()
    th.start()
    time.sleep(wall_s)
    v.stop()
    th.join(5)
    return (v.t - t_sim0) / (time.monotonic() - t0)


def cpu_real_time(seconds: float = 20.0) -> dict:
    link = GroundLink("udpin:127.0.0.1:0")
    port = local_port(link.conn)
    proc = subprocess.Popen(
        [sys.executable, "-m", "sim", "--connect", f"udpout:127.0.0.1:{port}", "--quiet"],
        stdin=subprocess.DEVNULL,
    )
    try:
        link.wait_heartbeat(15)
        for mid in (mavlink.MAVLINK_MSG_ID_ATTITUDE, mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED):
            link.set_message_interval(mid, 50.0)
        link.poll(1.0)

        def cpu():
            f = open(f"/proc/{proc.pid}/stat").read().split()
            return (int(f[13]) + int(f[14])) / os.sysconf("SC_CLK_TCK")

        c0, t0, n0 = cpu(), time.monotonic(), link.counts.get("ATTITUDE", 0)
        while time.monotonic() - t0 < seconds:
            link.poll(0.05)
        c1, t1 = cpu(), time.monotonic()
        return {
            "cpu_percent_of_one_core": 100.0 * (c1 - c0) / (t1 - t0),
            "attitude_rate_hz": (link.counts["ATTITUDE"] - n0) / (t1 - t0),
        }
    finally:
        proc.terminate()
        proc.wait(5)
        link.close()


if __name__ == "__main__":
    out = {"sim_seconds_per_wall_second_no_client": speed_no_client()}
    out.update(cpu_real_time())
    print(json.dumps(out, indent=1))
