"""Sweep throughput (reported, not asserted): full paper missions (120 s each, the disturbance
model, the default spec) per second locally and on a Dask LocalCluster of 1 and 2 workers.

    python tests/benchmarks/bench_sweep.py [--samples 400]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", ".."))

from gcs_regulator.cli.sweep import load_spec  # noqa: E402
from gcs_regulator.scale.sweep import sweep_job  # noqa: E402
from gcs_regulator.mission.toml_file import load_mission  # noqa: E402
from gcs_regulator.scale.sweep import run_sweep  # noqa: E402
from results import keep  # noqa: E402

PAPER = os.path.join(os.path.dirname(__file__), "..", "..", "missions", "paper_example.toml")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--samples", type=int, default=400)
    n = ap.parse_args().samples
    job = sweep_job(load_mission(PAPER), load_spec(None), False, 0)
    run_sweep(job, 2)  # compile once
    from dask.distributed import LocalCluster

    rates = {}

    def timed(name, **kw):
        t0 = time.perf_counter()
        res = run_sweep(job, n, **kw)
        dt = time.perf_counter() - t0
        rates[name] = n / dt
        print(
            f"{name:34s} {n} samples in {dt:6.2f} s: {n / dt:7.1f} samples/s = {60 * n / dt:7.0f} paper missions/min "
            f"(P(success) {res.successes / n:.3f})"
        )

    timed("local (threads, all cores)")
    for k in (1, 2):
        with LocalCluster(
            n_workers=k, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        ) as cluster:
            run_sweep(
                job, 2 * k, scheduler=cluster.scheduler_address
            )  # the workers compile (or load the cache)
            timed(f"dask LocalCluster {k} worker(s), warm", scheduler=cluster.scheduler_address)
    r1, r2 = rates["dask LocalCluster 1 worker(s), warm"], rates["dask LocalCluster 2 worker(s), warm"]
    print(f"scaling efficiency 1 -> 2 workers: {r2 / (2 * r1):.0%}")
    keep(
        "sweep",
        {
            "samples": n,
            "samples_per_s": rates,
            "missions_per_min_local": 60 * rates["local (threads, all cores)"],
            "scaling_1_to_2_workers": r2 / (2 * r1),
        },
    )


if __name__ == "__main__":
    main()
