"""Robustness sweeps on an engine: all local cores (threads: the compiled kernel releases the
GIL), or a Dask distributed cluster (``--scheduler tcp://HOST:8786``, or ``local:K`` for a
LocalCluster of K worker processes on loopback).  Samples go out in batches sized so that
the scheduling overhead stays small; results are gathered as they finish and sorted by index,
so the content is the same whatever the engine (:mod:`gcs_regulator.verdict.robustness`).
"""

from __future__ import annotations

import csv
import os
import time
from concurrent.futures import ThreadPoolExecutor, as_completed
from dataclasses import dataclass, field

from ..errors import InputError
from ..verdict.robustness import PARAMETERS, run_batch, wilson95

#: a task is about this long (s) so that scheduling costs well under 5 % of it
TARGET_TASK_S = 1.0


@dataclass
class SweepResult:
    records: list
    engine: str
    workers: int
    elapsed_s: float
    notes: list = field(default_factory=list)

    @property
    def successes(self) -> int:
        return sum(1 for r in self.records if r["metrics"]["success"])

    def summary(self, worst: int = 5) -> dict:
        """The ``sweep --json`` object."""
        n = len(self.records)
        k = self.successes

        def badness(r):
            m = r["metrics"]
            return (
                m["success"],
                -(m["max_waypoint_error_m"] if m["max_waypoint_error_m"] is not None else float("inf")),
            )

        return {
            "samples": n,
            "successes": k,
            "p_success": k / n if n else None,
            "wilson95": list(wilson95(k, n)),
            "engine": self.engine,
            "workers": self.workers,
            "samples_per_s": n / self.elapsed_s if self.elapsed_s > 0 else None,
            "worst": sorted(self.records, key=badness)[:worst],
        }


def _batches(n: int, size: int) -> list[range]:
    return [range(i, min(i + size, n)) for i in range(0, n, size)]


def batch_size(n: int, workers: int, sample_s: float) -> int:
    """Samples per task: about TARGET_TASK_S of work, and at least 4 tasks per worker."""
    by_time = max(1, int(TARGET_TASK_S / max(sample_s, 1e-4)))
    return max(1, min(by_time, -(-n // (4 * max(workers, 1)))))


def run_sweep(
    job: tuple, n: int, *, scheduler: str | None = None, workers: int | None = None, progress=None
) -> SweepResult:
    """Run samples 0 … n−1 of ``job`` (see :func:`robustness.run_batch`); ``progress(done, n)``."""
    t0 = time.perf_counter()
    # one sample in this process first: the compile (cached afterwards) and the cost estimate
    first = run_batch(job, [0])
    sample_s = max(time.perf_counter() - t0, 1e-4) if n == 1 else None
    if n > 1:
        t1 = time.perf_counter()
        first += run_batch(job, [1])
        sample_s = time.perf_counter() - t1
    done = list(first)
    if progress:
        progress(len(done), n)
    rest = n - len(done)
    if scheduler is None:
        engine, k = "local", workers or os.cpu_count() or 1
        if rest > 0:
            size = batch_size(rest, k, sample_s)
            with ThreadPoolExecutor(max_workers=k) as pool:
                futs = [
                    pool.submit(run_batch, job, [len(first) + i for i in b]) for b in _batches(rest, size)
                ]
                try:
                    for f in as_completed(futs):
                        done += f.result()
                        if progress:
                            progress(len(done), n)
                except KeyboardInterrupt:
                    for f in futs:
                        f.cancel()
                    raise
    else:
        engine = "dask"
        more, k = _run_dask(job, n, len(first), scheduler, sample_s, progress)
        done += more
    done.sort(key=lambda r: r["index"])
    return SweepResult(done, engine, k, time.perf_counter() - t0)


def check_scheduler(scheduler: str) -> int | None:
    """``--scheduler``, checked before any work: the K of ``local:K`` (None for an address)."""
    if scheduler.startswith("local:"):
        try:
            k = int(scheduler.split(":", 1)[1])
        except ValueError:
            raise InputError(f"--scheduler: local:K needs a number of workers, got {scheduler!r}") from None
        if not 1 <= k <= 256:
            raise InputError(f"--scheduler: local:K needs 1..256 workers, got {k}")
        return k
    if not scheduler.startswith(("tcp://", "tls://")):
        raise InputError(
            f"--scheduler: expected tcp://HOST:PORT, tls://HOST:PORT or local:K, got {scheduler!r}"
        )
    return None


def _run_dask(job, n, start, scheduler, sample_s, progress) -> tuple[list, int]:
    """Samples start … n−1 on a Dask cluster; (records, number of workers)."""
    try:
        from dask.distributed import Client, LocalCluster, as_completed as dask_completed
    except ImportError:  # pragma: no cover - a declared dependency
        raise InputError(
            "--scheduler: dask.distributed is not installed (pip install 'dask[distributed]')"
        ) from None
    cluster = None
    k = check_scheduler(scheduler)
    if k is not None:
        cluster = LocalCluster(
            n_workers=k, threads_per_worker=1, processes=True, host="127.0.0.1", dashboard_address=None
        )
        client = Client(cluster)
    else:
        try:
            client = Client(scheduler, timeout="10s")
        except OSError as exc:
            raise InputError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    out = []
    try:
        nw = len(client.scheduler_info()["workers"]) or 1
        rest = n - start
        size = batch_size(rest, nw, sample_s)
        job_f = client.scatter(job, broadcast=True)
        futs = [
            client.submit(run_batch, job_f, [start + i for i in b], pure=False) for b in _batches(rest, size)
        ]
        try:
            for f in dask_completed(futs):
                out += f.result()
                if progress:
                    progress(start + len(out), n)
        except KeyboardInterrupt:
            client.cancel(futs)
            raise
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    return out, nw


def flat_rows(records: list) -> list[dict]:
    """One row per sample: index, seed, the drawn parameters, the metrics (columns fixed)."""
    rows = []
    for r in records:
        p = r["parameters"]
        row = {"index": r["index"], "seed": r["seed"]}
        row.update({k: p[k] for k in PARAMETERS})
        row["wind_direction_rad"] = p["wind_direction_rad"]
        row["noise_seed"] = p["noise_seed"]
        row.update({f"start_offset_{a}_m": v for a, v in zip("xyz", p["start_offset_m"])})
        row.update(r["metrics"])
        rows.append(row)
    return rows


def write_results(path: str, records: list) -> None:
    """Per-sample results: CSV for ``.csv``, Parquet for ``.parquet`` (same columns and order)."""
    rows = flat_rows(records)
    if path.endswith(".parquet"):
        import pyarrow as pa
        import pyarrow.parquet as pq

        cols = {k: [r[k] for r in rows] for k in rows[0]} if rows else {}
        pq.write_table(pa.table(cols), path)
    elif path.endswith(".csv"):
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=list(rows[0]) if rows else ["index"])
            w.writeheader()
            w.writerows(rows)
    else:
        raise InputError(f"--out: {path}: the results are written as .csv or .parquet")


def sweep_job(mission, spec, plain: bool, seed: int) -> tuple:
    """The job every engine runs: the mission in the vehicle's frame, the flight design, the
    disturbance model (None with ``plain``: the paper's regulator), the spec and the seed."""
    from ..theory.design import flight_design
    from ..theory.disturbance import disturbance_model

    d = flight_design(mission.vehicle, mission.design.gain, mission.design.poles)
    dm = None if plain else disturbance_model(d, mission.design.estimator_bandwidth_rad_s)
    return (mission.in_vehicle_frame(), d, dm, spec, seed)
