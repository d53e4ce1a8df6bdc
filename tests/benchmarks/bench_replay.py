"""Benchmark of ``replay`` summary throughput on a large generated flight log (a script).

    python tests/benchmarks/bench_replay.py --ticks 125000      # ≈ 1 M messages

Generates a log shaped like a 200 Hz flight (per tick: LOCAL_POSITION_NED and ATTITUDE in,
decoded and raw; SET_ATTITUDE_TARGET out, decoded and raw; the tick; the pose) with the
real writer, then times ``replay.load`` + ``replay.analyse`` in a fresh process and reports
messages/s and the peak resident memory.  Target: ≥ 200 000 messages/s, ≤ 200 MB.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time

import numpy as np

ROOT = os.path.join(os.path.dirname(__file__), "..", "..")
sys.path.insert(0, ROOT)
from results import keep  # noqa: E402


def generate(path: str, n_ticks: int) -> int:
    from gcs_regulator.verdict.check import run_check
    from gcs_regulator.theory.design import design
    from gcs_regulator.link.mavlink import mavlink
    from gcs_regulator.log.writer import FlightLogWriter
    from gcs_regulator.mission.toml_file import load_mission, mission_to_toml
    from gcs_regulator.theory.plants import make_plant

    mission = load_mission(os.path.join(ROOT, "missions", "paper_example.toml"))
    d = design(make_plant("attitude"))
    chk = run_check(mission, d)
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    exo = mission.exosystem()
    with FlightLogWriter(path) as log:
        log.attachment("mission_model_frame.toml", "application/toml", mission_to_toml(mission).encode())
        log.attachment("check.json", "application/json", json.dumps(chk.to_json()).encode())
        log.metadata("design", {"plant": "attitude", "gain": "lqr", "alpha": d.alpha})
        t0 = time.time_ns()
        for k in range(n_ticks):
            t_m = (k * 5) / 1000.0 % 120.0
            ms = k * 5
            w = exo(np.array([t_m]))[0]
            x = d.Pi @ w
            tn = t0 + ms * 1_000_000
            for m in (
                mav.local_position_ned_encode(ms, x[0], -x[2], -x[4], x[1], -x[3], -x[5]),
                mav.attitude_encode(ms, x[6], -x[8], -x[10], 0, 0, 0),
            ):
                m.pack(mav)
                log.mavlink("in", m, tn)
            m = mav.set_attitude_target_encode(ms, 1, 1, 7, [1, 0, 0, 0], 0, 0, 0, 0.04)
            m.pack(mav)
            log.mavlink("out", m, tn)
            log.tick(
                {
                    "tick": k,
                    "time_boot_ms": ms,
                    "t_mission_s": t_m,
                    "segment": 0,
                    "tau": 0.0,
                    "x": x,
                    "w": w,
                    "error": [0.0] * 4,
                    "error_norm_m": 0.001,
                    "position_error_m": 0.001,
                    "u": [9.81, 0, 0, 0],
                    "q_wxyz_ned_frd": [1, 0, 0, 0],
                    "thrust": 0.04,
                    "latency_ms": 0.4,
                    "period_ms": 5.0,
                    "deadline_miss": False,
                    "telemetry_gap": False,
                    "telemetry_age_ms": 1.0,
                    "phase": "mission",
                },
                tn,
            )
            log.pose(x, tn)
            if k % 20000 == 0:
                print(f"generated {k}/{n_ticks} ticks", file=sys.stderr)
    return n_ticks * 8


def peak_rss_mb() -> float:
    """This process's own peak resident memory (MiB): Linux's VmHWM, which starts anew at exec —
    ``ru_maxrss`` is kept across exec, so a measuring child of the generating process would
    report the generator's peak."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def measure(path: str) -> dict:
    t = time.perf_counter()
    from gcs_regulator import replay

    log = replay.load(path)
    report = replay.analyse(log)
    el = time.perf_counter() - t
    n = log.status.messages
    return {
        "messages": n,
        "seconds": el,
        "messages_per_s": n / el,
        "peak_rss_mb": peak_rss_mb(),
        "file_mb": os.path.getsize(path) / 2**20,
        "ticks": report["metrics"]["ticks"],
    }


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--ticks", type=int, default=125_000)
    ap.add_argument("--log")
    ap.add_argument("--measure-only", action="store_true")
    a = ap.parse_args()
    if a.measure_only:
        print(json.dumps(measure(a.log)))
        return 0
    path = a.log or os.path.join(tempfile.mkdtemp(), "big.mcap")
    if not os.path.exists(path):
        t = time.perf_counter()
        n = generate(path, a.ticks)
        print(f"generated {n} messages in {time.perf_counter() - t:.1f} s: {path}", file=sys.stderr)
    out = subprocess.run(
        [sys.executable, __file__, "--measure-only", "--log", path],
        capture_output=True,
        text=True,
        check=True,
    )
    print(out.stdout.strip())
    keep("replay", {"ticks_generated": a.ticks, **json.loads(out.stdout)})
    return 0


if __name__ == "__main__":
    sys.exit(main())
