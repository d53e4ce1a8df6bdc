"""Starting and stopping the built-in vehicle (``python -m sim``) as a child process of ``fly``.

The child dies with its parent (Linux ``PR_SET_PDEATHSIG``: a SIGKILLed ``fly`` leaves no
vehicle running on), and its stderr goes to a temporary file that :func:`child_failure`
reads when it exits early, so its own one-line error reaches the user at once.
"""

from __future__ import annotations

import ctypes
import signal
import subprocess
import sys
import tempfile

PR_SET_PDEATHSIG = 1


def die_with_parent(sig: int = signal.SIGTERM) -> None:  # pragma: no cover - runs in the child before exec
    """In a child before exec: ``sig`` when the thread that started it ends (Linux)."""
    try:
        ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, int(sig))
    except (OSError, AttributeError):
        pass  # not Linux: the vehicle then outlives a killed parent


def start_sim(
    port: int,
    start_nwu,
    *,
    speed: float = 1.0,
    loss: float = 0.0,
    delay_ms: float = 0.0,
    autopilot: str = "builtin",
    ground_z_m: float = 0.0,
    signing_key_path: str | None = None,
    extra: tuple = (),
) -> subprocess.Popen:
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
    cmd = [
        sys.executable,
        "-m",
        "sim",
        "--connect",
        f"udpout:127.0.0.1:{port}",
        f"--time-factor={speed!r}",
        f"--loss={loss!r}",
        f"--delay-ms={delay_ms!r}",
        "--quiet",
        "--start=" + ",".join(repr(float(v)) for v in start_nwu),
        "--autopilot",
        autopilot,
        f"--ground-z={float(ground_z_m)!r}",
        *extra,
    ]  # (values with "=": a negative one is not read as an option)
    if signing_key_path:
        cmd += ["--signing-key", signing_key_path]
    err = tempfile.TemporaryFile()
    proc = subprocess.Popen(
        cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, preexec_fn=die_with_parent
    )
    proc.stderr_file = err
    return proc


def child_failure(proc: subprocess.Popen | None) -> str | None:
    """Why the built-in vehicle exited (its last stderr line), or None while it runs."""
    if proc is None or proc.poll() is None:
        return None
    f = getattr(proc, "stderr_file", None)
    text = ""
    if f is not None:
        f.seek(0)
        text = f.read().decode(errors="replace").strip()
    last = text.splitlines()[-1] if text else ""
    return f"the built-in vehicle exited with code {proc.returncode}" + (f": {last}" if last else "")


def stop_process(proc: subprocess.Popen | None, timeout: float = 3.0) -> None:
    """Terminate ``proc`` (then kill it if it does not stop within ``timeout`` s) and reap it."""
    if proc is None:
        return
    if proc.poll() is not None:
        _close_stderr(proc)
        return
    proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout)
    _close_stderr(proc)


def _close_stderr(proc) -> None:
    f = getattr(proc, "stderr_file", None)
    if f is not None and not f.closed:
        f.close()
