"""One campaign flight as a task, run where it lands: on a Dask worker (or any process) that owns
its SITL slots.  Shared-nothing: a job carries its mission's and vehicle file's *contents*; the
SITL binary is named per stack and resolved here (``GCS_REGULATOR_SITL_ARDUPILOT`` /
``GCS_REGULATOR_SITL_PX4`` override the client's path on this machine); the task returns its
row and the flight log's bytes.

A worker's SITL slots (``dask worker --resources "SITL=K"``; the LocalCluster gives each worker
one) each keep their own instance between flights where the stack allows a re-arm (ArduCopter;
PX4 SIH and the built-in vehicle get a fresh one per flight).  Instance numbers — hence ports —
are claimed machine-wide by a file lock (:class:`InstanceLock`), which the SITL process itself
inherits: two workers on one machine never share one, and a SITL orphaned by a killed worker
keeps its number until it is gone.  Every process started here dies with the thread that
started it (``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import fcntl
import hashlib
import json
import os
import signal
import subprocess
import sys
import tempfile
import threading
import time

from ..errors import LinkError
from ..fly.simproc import die_with_parent as _die_with_parent
from . import sitl
from .campaign import flight_row

#: fly's own limit on one flight (s of wall time), beyond which it is a failed row
FLIGHT_TIMEOUT_S = 900.0
#: the environment variable that names a stack's SITL binary on this machine
BINARY_ENV = {"ardupilot": "GCS_REGULATOR_SITL_ARDUPILOT", "px4": "GCS_REGULATOR_SITL_PX4"}
#: instance numbers tried for a slot (ArduCopter -I i: TCP 5760 + 10 i; PX4 -i i: UDP 14540 + i)
MAX_INSTANCES = 64
LOCK_DIR = os.path.join(tempfile.gettempdir(), "gcs-regulator-instances")


def die_with_parent() -> None:
    """In a child before exec: SIGKILL when the thread that started it ends (Linux)."""
    _die_with_parent(signal.SIGKILL)


class InstanceLock:
    """A machine-wide claim on one SITL instance number: an exclusive ``flock`` on
    ``LOCK_DIR/instance-<i>.lock``, held by this process and inherited by the SITL it starts."""

    def __init__(self, base: int = 0) -> None:
        os.makedirs(LOCK_DIR, exist_ok=True)
        for i in range(base, base + MAX_INSTANCES):
            fd = os.open(os.path.join(LOCK_DIR, f"instance-{i}.lock"), os.O_RDWR | os.O_CREAT, 0o666)
            try:
                fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                os.close(fd)
                continue
            self.index, self.fd = i, fd
            return
        raise LinkError(f"no free SITL instance number in {base}..{base + MAX_INSTANCES - 1} ({LOCK_DIR})")

    def release(self) -> None:
        if self.fd is not None:
            os.close(self.fd)
            self.fd = None


class Slot:
    """One SITL slot of this process: its instance number, the instance running (if any) and
    the boot parameters it was started with."""

    def __init__(self, base: int) -> None:
        self.lock = InstanceLock(base)
        self.inst: sitl.Instance | None = None
        self.params: dict | None = None

    def instance(self, cfg: dict, params: dict) -> sitl.Instance:
        """The running instance for a flight with ``params``, started (again) when there is
        none, it died, the stack cannot re-arm, or the parameters differ."""
        i = self.inst
        if i is not None and (not cfg["reuse"] or params != self.params or i.proc.poll() is not None):
            self.stop()
        if self.inst is None:
            self.inst = sitl.start(
                cfg["stack"],
                resolve_binary(cfg["stack"], cfg.get("binary")),
                self.lock.index,
                speedup=cfg["speedup"],
                params=params,
                pass_fds=(self.lock.fd,),
                preexec_fn=die_with_parent,
            )
            self.params = params
        return self.inst

    def stop(self) -> None:
        if self.inst is not None:
            self.inst.stop()
            self.inst = None

    def close(self) -> None:
        self.stop()
        self.lock.release()


class SlotPool:
    """This process's SITL slots: a slot is taken for one flight and given back after it."""

    def __init__(self, base: int = 0) -> None:
        self.base = base
        self._free: list[Slot] = []
        self._all: list[Slot] = []
        self._guard = threading.Lock()

    def take(self) -> Slot:
        with self._guard:
            if self._free:
                return self._free.pop()
            slot = Slot(self.base)
            self._all.append(slot)
            return slot

    def give_back(self, slot: Slot) -> None:
        with self._guard:
            self._free.append(slot)

    def close(self) -> None:
        with self._guard:
            for s in self._all:
                s.close()
            self._all, self._free = [], []


_POOL: SlotPool | None = None
_POOL_GUARD = threading.Lock()


def pool(base: int = 0) -> SlotPool:
    """The process's slot pool (one per worker process; closed by :class:`SitlPlugin`)."""
    global _POOL
    with _POOL_GUARD:
        if _POOL is None:
            _POOL = SlotPool(base)
        return _POOL


def close_pool() -> None:
    global _POOL
    with _POOL_GUARD:
        if _POOL is not None:
            _POOL.close()
            _POOL = None


try:  # a Dask worker stops its SITLs when it closes
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:  # pragma: no cover - a declared dependency
    WorkerPlugin = object


class SitlPlugin(WorkerPlugin):
    """Registered on every worker: its SITL instances are stopped when the worker closes."""

    name = "gcs-regulator-sitl"

    def teardown(self, worker) -> None:
        close_pool()


def resolve_binary(stack: str, given: str | None) -> str | None:
    """The stack's SITL binary on this machine: the environment variable, else the path given."""
    if stack == "builtin":
        return None
    path = os.environ.get(BINARY_ENV[stack]) or given
    if not (path and os.path.isfile(path) and os.access(path, os.X_OK)):
        raise LinkError(
            f"no {stack} SITL binary on this worker: {path or '(none given)'!r} "
            f"(set {BINARY_ENV[stack]} or pass --sitl {stack}:BIN)"
        )
    return path


def sha256_file(path: str | None) -> str | None:
    """The SHA-256 of a file (None for no file)."""
    if not path:
        return None
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def fly_command(
    job: dict, inst, mission_path: str, vehicle_path: str | None, log_path: str, fault: bool = False
) -> list[str]:
    """``fly --json`` for one job on a running instance (for a fault flight without
    ``--connect``, which goes through the fault's relay, and with its progress lines, which
    tell the segment flown)."""
    cmd = [
        sys.executable, "-m", "gcs_regulator.cli", "fly", mission_path,
        "--autopilot", inst.autopilot, "--set-params", "--force", "--json",
        "--log", log_path, "--setpoints", job["setpoints"],
    ]  # fmt: skip
    if not fault:
        cmd += ["--connect", inst.url, "--quiet"]
    if vehicle_path:
        cmd += ["--vehicle", vehicle_path]
    return cmd


def _write_inputs(job: dict, cfg: dict, folder: str) -> tuple[str, str | None, str]:
    """(mission path, vehicle path or None, log path) of a job's files written into ``folder``."""
    mission_path = os.path.join(folder, f"{job['mission']}.toml")
    with open(mission_path, "w") as fh:
        fh.write(job["mission_toml"])
    vehicle_path = None
    if cfg.get("vehicle_toml"):
        vehicle_path = os.path.join(folder, "vehicle.toml")
        with open(vehicle_path, "w") as fh:
            fh.write(cfg["vehicle_toml"])
    return mission_path, vehicle_path, os.path.join(folder, log_name(job))


def log_name(job: dict) -> str:
    return f"{job['mission']}_{job['setpoints']}.mcap"


def _fly(job: dict, cfg: dict, slot: Slot, folder: str) -> tuple[dict | None, dict | None, str, str]:
    """(fly's summary, replay's analysis, why not, the log's path) of one flight in ``folder``."""
    mission_path, vehicle_path, log_path = _write_inputs(job, cfg, folder)
    inst = slot.instance(cfg, job["params"])
    try:
        p = subprocess.run(
            fly_command(job, inst, mission_path, vehicle_path, log_path),
            capture_output=True,
            text=True,
            timeout=FLIGHT_TIMEOUT_S,
            preexec_fn=die_with_parent,
        )
    except subprocess.TimeoutExpired:
        return None, None, f"fly did not finish in {FLIGHT_TIMEOUT_S:g} s", log_path
    try:
        fl = json.loads(p.stdout)
    except json.JSONDecodeError:
        last = (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]
        return None, None, f"fly failed: {last}", log_path
    if not os.path.exists(log_path):
        return fl, None, "fly wrote no log", log_path
    from .. import replay

    try:
        return fl, replay.analyse(replay.load(log_path)), "", log_path
    except Exception as exc:  # a log too broken to read is a row's reason, not a lost campaign
        return fl, None, f"the log could not be analysed: {type(exc).__name__}: {exc}", log_path


def fly_task(job: dict, cfg: dict) -> dict:
    """One flight, wherever it runs: ``{"row": …, "log_bytes": bytes or None, "log_name": …}``.
    Any failure — a SITL that does not start, fly failing, a bug — is the row's reason."""
    if cfg.get("fault"):
        return fault_task(job, cfg)
    t0 = time.monotonic()
    slots = pool(cfg.get("instance_base", 0))
    slot = slots.take()
    fl = rp = None
    why, log_bytes = "", None
    name = log_name(job)
    try:
        with tempfile.TemporaryDirectory(prefix="campaign-flight-") as folder:
            try:
                fl, rp, why, log_path = _fly(job, cfg, slot, folder)
            finally:
                if os.path.exists(os.path.join(folder, name)):
                    with open(os.path.join(folder, name), "rb") as fh:
                        log_bytes = fh.read()
        if not (fl and fl.get("completed")):
            slot.stop()  # a fresh instance after a failed flight
    except Exception as exc:  # every exception is this flight's row, never a lost campaign
        why = f"{type(exc).__name__}: {exc}"
        slot.stop()
    finally:
        slots.give_back(slot)
    row = flight_row(job, cfg, fl, rp, why, time.monotonic() - t0)
    row["worker_instance"] = slot.lock.index
    return {"row": row, "log_bytes": log_bytes, "log_name": name}


def fault_task(job: dict, cfg: dict) -> dict:
    """One fault flight on a fresh SITL (:mod:`.faultflight`): its row (:data:`.faults.COLUMNS`)
    and its log.  Any failure is the row's reason."""
    from . import faultflight

    t0 = time.monotonic()
    slots = pool(cfg.get("instance_base", 0))
    slot = slots.take()
    row: dict = {}
    why, log_bytes, name = "", None, log_name(job)
    try:
        with tempfile.TemporaryDirectory(prefix="campaign-fault-") as folder:
            mission_path, vehicle_path, log_path = _write_inputs(job, cfg, folder)
            inst = slot.instance(cfg, job["params"])
            binary = resolve_binary(cfg["stack"], cfg.get("binary"))
            cmd = fly_command(job, inst, mission_path, vehicle_path, log_path, fault=True)
            row = faultflight.fly_with_fault(cmd, inst, binary, cfg["fault"], cfg["speedup"], die_with_parent)
            if os.path.exists(log_path):
                with open(log_path, "rb") as fh:
                    log_bytes = fh.read()
    except Exception as exc:  # every exception is this flight's row, never a lost campaign
        why = f"{type(exc).__name__}: {exc}"
    finally:
        slot.stop()  # a fault leaves the SITL in no state to fly again
        slots.give_back(slot)
    row = fault_row(job, cfg, row, why, time.monotonic() - t0)
    row["worker_instance"] = slot.lock.index
    return {"row": row, "log_bytes": log_bytes, "log_name": name}


def fault_row(job: dict, cfg: dict, measured: dict, why: str, seconds: float) -> dict:
    """A fault flight's row: what was flown and with what, the measurements, the limits kept."""
    from . import faults

    fixed = ("mission", "stack", "setpoints", "fault", "segment", "station")
    row = {
        "mission": job["mission"],
        "stack": cfg["stack"],
        "setpoints": job["setpoints"],
        "fault": cfg["fault"]["kind"],
        "segment": cfg["fault"]["segment"],
        "station": bool(cfg["fault"].get("station")),
        **{k: None for k in faults.COLUMNS if k not in fixed},
        "fired": False,
        **measured,
        "seed": job.get("seed"),
        "version": cfg.get("version"),
        "commit": cfg.get("commit"),
        "vehicle_sha256": cfg.get("vehicle_sha256"),
        "sitl_sha256": cfg.get("sitl_sha256"),
        "log": log_name(job),
        "seconds": seconds,
    }
    row["reason"] = why or row.get("reason") or ""
    row["outside"] = faults.outside_limits(row)
    row["within_limits"] = not row["outside"]
    return row
