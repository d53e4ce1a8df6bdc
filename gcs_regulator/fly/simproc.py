"""Starting and stopping the built-in vehicle (``python -m sim``) as a child process of ``fly``."""

from __future__ import annotations

import subprocess
import sys


def start_sim(port: int, start_nwu, *, speed: float = 1.0, loss: float = 0.0, delay_ms: float = 0.0, autopilot: str = "builtin",
              ground_z_m: float = 0.0, signing_key_path: str | None = None, extra: tuple = ()) -> subprocess.Popen:
    """The built-in vehicle as a child process, sending to our loopback ``port``.

    Parameters
    ----------
    port : int
        The ground link's local UDP port (127.0.0.1).
    start_nwu : sequence of 4 floats
        Start x, y, z (m, model frame NWU) and yaw (rad).
    ground_z_m : float
        The ground plane's height in the model frame (m).
    """
    cmd = [sys.executable, "-m", "sim", "--connect", f"udpout:127.0.0.1:{port}", "--speed", repr(speed), "--loss", repr(loss),
           "--delay-ms", repr(delay_ms), "--quiet", "--start", ",".join(repr(float(v)) for v in start_nwu), "--autopilot", autopilot,
           "--ground-z", repr(float(ground_z_m)), *extra]
    if signing_key_path:
        cmd += ["--signing-key", signing_key_path]
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop_process(proc: subprocess.Popen | None, timeout: float = 3.0) -> None:
    """Terminate ``proc`` (then kill it if it does not stop within ``timeout`` s) and reap it."""
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout)
