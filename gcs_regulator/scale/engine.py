"""The campaign engine: one Dask task per flight, each needing one SITL slot.

``local:K`` starts a LocalCluster of K single-threaded worker processes on 127.0.0.1, each
declaring one slot; ``tcp://HOST:PORT`` uses a running scheduler whose workers declare their
own (``dask worker tcp://HOST:PORT --nthreads K --resources "SITL=K"``).  Results are taken as
they finish (``as_completed``): every row is appended to the results file at once
(:class:`RowsFile`), a lost worker costs the flight it was flying (Dask runs it again on
another), and a progress bar counts flights done, agreeing and per minute.
"""

from __future__ import annotations

import csv
import json
import os
import sys
import time

from ..errors import InputError
from .campaign import COLUMNS
from .flights import SitlPlugin, fly_task

#: how a results file is written, by its name's ending
FORMATS = (".jsonl", ".csv", ".parquet")


class RowsFile:
    """A campaign's results, one row appended the moment its flight ends.

    ``.jsonl``: one JSON object a line; ``.csv``: lists and dicts as JSON in their cells;
    ``.parquet``: a folder of one-row parts (``part-<mission>-<setpoints>.parquet``, every
    cell text as in the CSV; pyarrow reads the folder as one table).  Each write is flushed to disk before the next
    flight is taken."""

    def __init__(self, path: str, columns: tuple = COLUMNS) -> None:
        self.path, self.columns = path, columns
        self.kind = next((k for k in FORMATS if path.lower().endswith(k)), None)
        if self.kind is None:
            raise InputError(
                f"--out: a {', '.join(FORMATS)} file (rows are appended as flights end), got {path!r}"
            )

    def read(self) -> list[dict]:
        """The rows already there (for ``--resume``); [] when there is no file yet."""
        if not os.path.exists(self.path):
            return []
        if self.kind == ".jsonl":
            with open(self.path) as fh:
                return [json.loads(line) for line in fh if line.strip()]
        if self.kind == ".csv":
            with open(self.path, newline="") as fh:
                return [_csv_row(r) for r in csv.DictReader(fh)]
        import pyarrow.parquet as pq

        parts = sorted(p for p in os.listdir(self.path) if p.endswith(".parquet"))
        return [_csv_row(r) for p in parts for r in pq.read_table(os.path.join(self.path, p)).to_pylist()]

    def append(self, row: dict) -> None:
        flat = {k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in row.items()}
        if self.kind == ".jsonl":
            with open(self.path, "a") as fh:
                fh.write(json.dumps(row, allow_nan=False, default=str) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
        elif self.kind == ".csv":
            new = not os.path.exists(self.path) or os.path.getsize(self.path) == 0
            with open(self.path, "a", newline="") as fh:
                w = csv.DictWriter(
                    fh, fieldnames=list(self.columns) + ["worker_instance"], extrasaction="raise"
                )
                if new:
                    w.writeheader()
                w.writerow(flat)
                fh.flush()
                os.fsync(fh.fileno())
        else:
            import pyarrow as pa
            import pyarrow.parquet as pq

            os.makedirs(self.path, exist_ok=True)
            safe = "".join(
                c if c.isalnum() or c in "-_" else "_" for c in f"{row['mission']}-{row['setpoints']}"
            )
            cells = {k: ("" if v is None else str(v)) for k, v in flat.items()}  # one schema for every part
            pq.write_table(pa.Table.from_pylist([cells]), os.path.join(self.path, f"part-{safe}.parquet"))


def _csv_row(r: dict) -> dict:
    """A row read back from text cells: JSON cells decoded, booleans and numbers as such."""
    out = {}
    for k, v in r.items():
        if isinstance(v, str):
            try:
                v = (
                    {"True": True, "False": False}.get(v)
                    if v in ("True", "False")
                    else (json.loads(v) if v else None)
                )
            except json.JSONDecodeError:
                pass
        out[k] = v
    return out


def _connect(scheduler: str | None, k: int):
    """(client, cluster or None, slots): a LocalCluster of ``k`` one-slot workers, or the
    scheduler's cluster (its workers' declared SITL slots counted)."""
    from dask.distributed import Client, LocalCluster

    from .sweep import check_scheduler

    local_k = k if scheduler is None else check_scheduler(scheduler)
    if local_k is not None:
        cluster = LocalCluster(
            n_workers=local_k,
            threads_per_worker=1,
            processes=True,
            host="127.0.0.1",
            dashboard_address=None,
            resources={"SITL": 1},
        )
        return Client(cluster), cluster, local_k
    try:
        client = Client(scheduler, timeout="10s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    slots = sum(
        int(w.get("resources", {}).get("SITL", 0)) for w in client.scheduler_info()["workers"].values()
    )
    if slots == 0:
        client.close()
        raise InputError(
            f"--scheduler {scheduler}: no worker declares SITL slots (start them with "
            f'`dask worker {scheduler} --nthreads K --resources "SITL=K"`)'
        )
    return client, None, slots


def run(
    jobs: list[dict], cfg: dict, scheduler: str | None, k: int, on_result, progress: bool = True
) -> tuple:
    """Every job as a task; ``on_result(result)`` for each as it finishes (in the order they
    finish).  (engine, slots)."""
    from dask.distributed import as_completed

    client, cluster, slots = _connect(scheduler, k)
    bar = _bar(len(jobs), progress)
    try:
        client.register_plugin(SitlPlugin())
        futures = [
            client.submit(
                fly_task,
                job,
                cfg,
                resources={"SITL": 1},
                pure=False,
                key=f"flight-{n}-{job['mission']}-{job['setpoints']}",
            )
            for n, job in enumerate(jobs)
        ]
        by_key = {f.key: job for f, job in zip(futures, jobs)}
        agreed, t0 = 0, time.monotonic()
        for fut in as_completed(futures):
            try:
                res = fut.result()
            except Exception as exc:  # the task could not run at all (its workers kept dying)
                res = {"row": _lost_row(by_key[fut.key], cfg, exc), "log_bytes": None, "log_name": ""}
            on_result(res)
            row = res["row"]
            agreed += bool(row.get("agrees") if "agrees" in row else row.get("within_limits"))
            if bar is not None:
                per_min = (bar.n + 1) / max((time.monotonic() - t0) / 60.0, 1e-9)
                word = "within limits" if cfg.get("fault") else "agreeing"
                bar.set_postfix_str(f"{word} {agreed}, {per_min:.1f}/min")
                bar.update(1)
    finally:
        if bar is not None:
            bar.close()
        client.close()
        if cluster is not None:
            cluster.close()
    return ("dask" if scheduler and not scheduler.startswith("local:") else "local"), slots


def _lost_row(job: dict, cfg: dict, exc: Exception) -> dict:
    from .campaign import flight_row
    from .flights import fault_row

    if cfg.get("fault"):
        return fault_row(job, cfg, {}, f"the task was lost: {type(exc).__name__}: {exc}", 0.0)
    return flight_row(job, cfg, None, None, f"the task was lost: {type(exc).__name__}: {exc}", 0.0)


def _bar(n: int, progress: bool):
    if not progress:
        return None
    from tqdm import tqdm

    return tqdm(total=n, unit="flight", desc="campaign", file=sys.stderr, dynamic_ncols=True)
