"""Start and stop autopilot SITL instances for a campaign: ArduCopter (``-I i``, its first
link on TCP 5760 + 10 i), PX4 SIH (instance i, its offboard link on UDP 14540 + i), or the
built-in vehicle standing in for a SITL (``sim``, for tests).  Each instance gets a fresh
folder (fresh parameters, its logs) and is stopped by its process id.

The SITL binaries open their sockets on every interface: run a campaign inside a
loopback-only network namespace (``unshare -n``) on any machine with a network.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field

from ..errors import InputError, LinkError

STACKS = ("ardupilot", "px4", "builtin")
#: how long a SITL may take to be ready (s of wall time)
START_TIMEOUT_S = 90.0


@dataclass
class Instance:
    """A running SITL: where ``fly`` connects, its folder, its process."""

    stack: str
    index: int
    url: str
    folder: str
    proc: subprocess.Popen = field(repr=False)
    autopilot: str = "ardupilot"  # fly's --autopilot for it

    @property
    def system_id(self) -> int:
        """The vehicle's MAVLink system id: PX4's SITL sets ``MAV_SYS_ID`` to instance + 1
        (its rcS); ArduCopter's ``-I i`` and the built-in vehicle keep 1."""
        return self.index + 1 if self.stack == "px4" else 1

    def stop(self) -> None:
        """Stop the process (and its group) by its id: SIGTERM, then SIGKILL after 5 s."""
        if self.proc.poll() is None:
            try:
                os.killpg(self.proc.pid, signal.SIGTERM)
            except ProcessLookupError:
                return
            try:
                self.proc.wait(5.0)
            except subprocess.TimeoutExpired:
                os.killpg(self.proc.pid, signal.SIGKILL)
                self.proc.wait(5.0)

    def logs(self, ext: str) -> list[str]:
        """The flight logs the SITL wrote (``.BIN``, ``.ulg``), oldest first."""
        out = []
        for root, _, files in os.walk(self.folder):
            out += [os.path.join(root, f) for f in files if f.lower().endswith(ext)]
        return sorted(out, key=os.path.getmtime)


def _wait_tcp(port: int, proc, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise LinkError(f"the SITL exited with code {proc.returncode} before its port {port} opened")
        with socket.socket() as s:
            s.settimeout(0.5)
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return
        time.sleep(0.2)
    raise LinkError(f"the SITL's port {port} did not open in {timeout_s:g} s")


def _wait_text(path: str, text: str, proc, timeout_s: float) -> None:
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        if proc.poll() is not None:
            raise LinkError(f"the SITL exited with code {proc.returncode} before it said {text!r}")
        try:
            with open(path, errors="replace") as fh:
                if text in fh.read():
                    return
        except FileNotFoundError:
            pass
        time.sleep(0.3)
    raise LinkError(f"the SITL did not say {text!r} in {timeout_s:g} s (its console: {path})")


def start(
    stack: str,
    binary: str | None,
    index: int,
    *,
    speedup: float = 1.0,
    params: dict | None = None,
    **popen,
) -> Instance:
    """A fresh SITL instance ``index`` of ``stack``; ``params`` are extra parameters at boot
    (ArduPilot: a defaults file; PX4: set once it is ready, a refusal raising :class:`LinkError`;
    the built-in vehicle: ``SIM_WIND_*`` flown as its wind and turbulence).  ``popen``: more
    keywords for the process (``pass_fds``, ``preexec_fn``)."""
    if stack not in STACKS:
        raise InputError(f"--sitl: unknown stack {stack!r} (known: {', '.join(STACKS)})")
    folder = tempfile.mkdtemp(prefix=f"campaign-{stack}-{index}-")
    log = open(os.path.join(folder, "console.log"), "w")
    starter = {"ardupilot": _start_ardupilot, "px4": _start_px4, "builtin": _start_builtin}[stack]
    return starter(binary, index, folder, log, speedup, params or {}, popen)


def _start_ardupilot(binary, index, folder, log, speedup, params, popen) -> Instance:
    """ArduCopter ``-I index``, the copter defaults and ``params`` as one more defaults file."""
    binary = os.path.abspath(binary)
    parm = os.path.join(
        os.path.dirname(binary), "..", "..", "..", "Tools", "autotest", "default_params", "copter.parm"
    )
    defaults = [os.path.normpath(parm)]
    if params:
        extra = os.path.join(folder, "extra.parm")
        with open(extra, "w") as fh:
            fh.writelines(f"{k} {v}\n" for k, v in params.items())
        defaults.append(extra)
    cmd = [
        binary,
        "--model",
        "+",
        "--speedup",
        f"{speedup:g}",
        "--defaults",
        ",".join(defaults),
        f"-I{index}",
        "-w",
    ]
    proc = subprocess.Popen(
        cmd, cwd=folder, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, **popen
    )
    inst = Instance("ardupilot", index, f"tcp:127.0.0.1:{5760 + 10 * index}", folder, proc, "ardupilot")
    try:
        _wait_tcp(5760 + 10 * index, proc, START_TIMEOUT_S)
    except LinkError:
        inst.stop()
        raise
    return inst


def _start_px4(binary, index, folder, log, speedup, params, popen) -> Instance:
    """PX4 SIH instance ``index`` in its own rootfs; ``params`` set once it is ready."""
    binary = os.path.abspath(binary)
    build = os.path.dirname(os.path.dirname(binary))
    rootfs = os.path.join(folder, "rootfs")
    os.makedirs(rootfs)
    env = dict(os.environ, PX4_SYS_AUTOSTART="10040", PX4_SIMULATOR="sihsim", PX4_SIM_MODEL="sihsim_quadx")
    cmd = [binary, "-i", str(index), "-d", "-w", rootfs, os.path.join(build, "etc")]
    proc = subprocess.Popen(
        cmd, cwd=rootfs, stdout=log, stderr=subprocess.STDOUT, env=env, start_new_session=True, **popen
    )
    inst = Instance("px4", index, f"udpin:127.0.0.1:{14540 + index}", folder, proc, "px4")
    try:
        _wait_text(os.path.join(folder, "console.log"), "Ready for takeoff", proc, START_TIMEOUT_S)
        for k, v in params.items():
            r = subprocess.run(
                [os.path.join(build, "bin", "px4-param"), "--instance", str(index), "set", k, str(v)],
                cwd=rootfs, capture_output=True, text=True, timeout=10, check=False,
            )  # fmt: skip
            if r.returncode != 0:
                raise LinkError(
                    f"PX4 refused the parameter {k} = {v}: {(r.stderr or r.stdout).strip()[-200:]}"
                )
    except LinkError:
        inst.stop()
        raise
    return inst


def _start_builtin(binary, index, folder, log, speedup, params, popen) -> Instance:
    """The stand-in: the built-in vehicle on its instance's port, flying ``params``' wind."""
    port = 24550 + 10 * index
    cmd = [
        sys.executable, "-m", "gcs_regulator.cli", "sim", "--listen", f"udpin:127.0.0.1:{port}",
        "--autopilot", "builtin", "--time-factor", f"{speedup:g}", "--quiet", *builtin_wind_args(params),
    ]  # fmt: skip
    proc = subprocess.Popen(
        cmd, cwd=folder, stdout=log, stderr=subprocess.STDOUT, start_new_session=True, **popen
    )
    time.sleep(0.5)
    if proc.poll() is not None:
        raise LinkError(f"the built-in vehicle exited with code {proc.returncode} (see {folder}/console.log)")
    return Instance("builtin", index, f"udpout:127.0.0.1:{port}", folder, proc, "builtin")


def builtin_wind_args(params: dict) -> list[str]:
    """ArduPilot's ``SIM_WIND_SPD`` (m/s), ``SIM_WIND_DIR`` (degrees, where it blows from,
    clockwise from north) and ``SIM_WIND_TURB`` (m/s) as the built-in vehicle's ``--wind`` and
    ``--turbulence`` forces (N, model frame NWU): the paper vehicle's quadratic drag on the air
    speed, F = c v |v|, with c the quadratic drag ArduPilot's SITL frame flies
    (:data:`ARDUPILOT_SITL_DRAG_PER_KG`) on the built-in vehicle's mass: the same wind pushes
    both alike."""
    import math

    from ..theory.vehicle import Vehicle

    spd = float(params.get("SIM_WIND_SPD", 0.0))
    turb = float(params.get("SIM_WIND_TURB", 0.0))
    if spd <= 0.0 and turb <= 0.0:
        return []
    c = ARDUPILOT_SITL_DRAG_PER_KG * Vehicle().mass_kg
    frm = math.radians(float(params.get("SIM_WIND_DIR", 0.0)))
    # blowing from `frm` (clockwise from north): the air moves towards frm + 180°; NWU y is west
    vn, ve = -spd * math.cos(frm), -spd * math.sin(frm)
    fx, fy = c * vn * abs(vn), -c * ve * abs(ve)
    out = ["--wind-force", f"{fx:.6g},{fy:.6g},0"]
    if turb > 0.0:
        ft = c * turb * turb
        out += ["--turbulence", f"{ft:.6g},{ft:.6g},{ft / 2:.6g}"]
    return out


#: ArduPilot's SITL quadrotor's quadratic drag per unit mass, 0.5 ρ / EK3_DRAG_BCOEF at CMAC
#: (N per (m/s)² per kg; see Vehicle.drag_quadratic_n_s2_m2)
ARDUPILOT_SITL_DRAG_PER_KG = 0.0336
