"""Input validation at the boundary: one helper per kind of value, each naming the input.

Every failure raises :class:`~gcs_regulator.errors.InputError` with the file, key or flag
in its message, which the CLI turns into one line and exit code 2.
"""

from __future__ import annotations

import math
import os
import re

from .errors import InputError


def finite_vector(value, length: int, name: str) -> list[float]:
    """Validate a user-given vector (from a file) and return it as floats.

    Parameters
    ----------
    value : object
        What the user gave (list, tuple, array).
    length : int
        The required number of entries.
    name : str
        How the value is named in the error message (file and key).
    """
    if isinstance(value, (str, bytes)) or not hasattr(value, "__len__"):
        raise InputError(f"{name}: expected a list of {length} numbers, got {value!r}")
    if len(value) != length:
        raise InputError(f"{name}: expected {length} numbers, got {len(value)}")
    out = []
    for v in value:
        if isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{name}: expected numbers, got {v!r}")
        if not math.isfinite(v):
            raise InputError(f"{name}: values must be finite, got {v!r}")
        out.append(float(v))
    return out


def parse_floats(text: str, name: str, n: tuple[int, ...] | None = None) -> list[float]:
    """Comma-separated numbers from a command-line flag (``--start 1,2,3``).

    Parameters
    ----------
    text : str
        The flag's value.
    name : str
        The flag, for the error message.
    n : tuple of int, optional
        The accepted counts of numbers.
    """
    try:
        vals = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise InputError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    if any(not math.isfinite(v) for v in vals):
        raise InputError(f"{name}: values must be finite, got {text!r}")
    if n is not None and len(vals) not in n:
        raise InputError(f"{name}: expected {' or '.join(map(str, n))} numbers, got {len(vals)}")
    return vals


def check_output_file(path: str, name: str) -> None:
    """A file the command will write, checked before any work: its folder must exist and be
    writable, it must not be a folder, and an existing file must be writable."""
    if "\x00" in path:
        raise InputError(f"{name}: {path!r}: a file name cannot hold a NUL byte")
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise InputError(f"{name}: {path} is a folder, not a file")
    if not os.path.isdir(folder):
        raise InputError(f"{name}: the folder {os.path.dirname(path) or '.'} does not exist (for {path})")
    try:
        os.stat(path)
    except FileNotFoundError:
        pass
    except OSError as exc:  # a name too long, a loop of links, ...
        shown = path if len(path) <= 80 else path[:77] + "..."
        raise InputError(f"{name}: {shown}: {exc.strerror}") from None
    if not os.access(folder, os.W_OK | os.X_OK) or (os.path.exists(path) and not os.access(path, os.W_OK)):
        raise InputError(f"{name}: cannot write {path} (permission denied)")
    _try_writing(path, name)


def _try_writing(path: str, name: str) -> None:
    """Open the file for writing as the command will (created, then removed, when it is not
    there yet): what ``os.access`` cannot tell — root, a read-only or a virtual file system."""
    existed = os.path.exists(path)
    try:
        fd = os.open(path, os.O_WRONLY | os.O_APPEND | (0 if existed else os.O_CREAT | os.O_EXCL), 0o644)
        os.close(fd)
        if not existed:
            os.unlink(path)
    except OSError as exc:
        raise InputError(f"{name}: cannot write {path} ({exc.strerror or exc})") from None


def check_output_dir(path: str, name: str) -> None:
    """A folder the command will create (or write into), checked before any work: not a file,
    and the folder itself or its nearest existing parent writable."""
    if "\x00" in path:
        raise InputError(f"{name}: {path!r}: a folder name cannot hold a NUL byte")
    if os.path.exists(path) and not os.path.isdir(path):
        raise InputError(f"{name}: {path} is a file, not a folder")
    probe = os.path.abspath(path)
    while not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if not os.path.isdir(probe) or not os.access(probe, os.W_OK | os.X_OK):
        raise InputError(f"{name}: cannot write into {path} (permission denied at {probe})")
    import tempfile

    try:  # a file made and removed where the folder (or its first missing part) will be
        fd, made = tempfile.mkstemp(prefix=".gcs-regulator-probe-", dir=probe)
        os.close(fd)
        os.unlink(made)
    except OSError as exc:
        raise InputError(f"{name}: cannot write into {path} ({exc.strerror or exc} at {probe})") from None


#: the physical range of every number a mission, plan or flag gives: name → (low, high, unit)
#: (closed intervals; docs/safety.md).  A value outside is refused before any work.
RANGES = {
    "max_range_m": (1.0, 1.0e6, "m"),  # [mission] max_range_m: how far from home any point may be
    "time_s": (0.0, 86400.0, "s"),  # a waypoint's time: a mission lasts at most 24 h
    "permissible_error_m": (1e-6, 100.0, "m"),
    "yaw_rad": (-100.0, 100.0, "rad"),
    "min_clearance_m": (0.0, 1000.0, "m"),
    "speed_m_s": (0.0, 100.0, "m/s"),
    "angle_rad": (-math.pi, math.pi, "rad"),
    "rate_rad_s": (-50.0, 50.0, "rad/s"),
}
#: the default of [mission] max_range_m: no point farther than this from home (m)
DEFAULT_MAX_RANGE_M = 10_000.0


def in_range(value: float, kind: str, name: str) -> float:
    """``value`` within :data:`RANGES` ``kind``, else one line naming ``name``, the value and the range."""
    lo, hi, unit = RANGES[kind]
    if not (lo <= value <= hi):
        raise InputError(f"{name}: {value:g} {unit} is outside the physical range [{lo:g}, {hi:g}] {unit}")
    return value


def within_range_of_home(p, max_range_m: float, name: str) -> None:
    """A position (m from home) no farther than ``max_range_m`` from it."""
    d = math.hypot(*(float(v) for v in p))
    if d > max_range_m:
        raise InputError(f"{name}: {d:g} m from home, beyond [mission] max_range_m = {max_range_m:g} m")


#: a flag's value that is a negative number or list (``--start -30,0,0``): argparse would read it as an option
_NEGATIVE_VALUE = re.compile(r"^-(\d|\.\d)")


def join_negative_values(argv: list[str]) -> list[str]:
    """``--flag -1,2`` → ``--flag=-1,2``, so that a negative value reaches its flag."""
    out: list[str] = []
    for a in argv:
        if out and _NEGATIVE_VALUE.match(a) and out[-1].startswith("--") and "=" not in out[-1]:
            out[-1] = f"{out[-1]}={a}"
        else:
            out.append(a)
    return out


#: the network schemes pymavlink's mavlink_connection takes (mavutil.py)
NETWORK_SCHEMES = ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin")
#: a serial device's rate when neither the address nor ``--baud`` names one (ArduPilot's and
#: PX4's telemetry ports' default)
DEFAULT_BAUD = 57600


def _is_com_port(name: str) -> bool:
    """A Windows serial port name (``COM3``): a device that no path names."""
    return re.fullmatch(r"COM\d+", name) is not None


def is_serial_path(url: str) -> bool:
    """A plain serial device path (``/dev/ttyACM0``, ``COM3``), not a scheme:address string."""
    return url.startswith(("/", ".")) or _is_com_port(url)


def serial_url(url: str, baud: int | None) -> str:
    """``--connect DEVICE --baud N`` → ``serial:DEVICE:N`` (a network address, or a ``serial:``
    one that names its rate, is returned as it is; ``--baud`` with a network address is refused)."""
    if url.startswith("serial:"):
        if baud is not None and not re.search(r":\d+$", url[len("serial:") :]):
            return f"{url}:{baud}"
        return url
    if is_serial_path(url):
        return f"serial:{url}:{baud if baud is not None else DEFAULT_BAUD}"
    if baud is not None:
        raise InputError(f"--baud {baud}: {url!r} is not a serial device (a network link has no baud rate)")
    return url


def parse_serial(url: str, name: str = "connection") -> tuple[str, int] | None:
    """``serial:DEVICE[:BAUD]`` or a plain device path → (device, baud); None for a network link.
    The device must exist and the baud rate be a whole number in 50..20 000 000."""
    if url.startswith("serial:"):
        rest = url[len("serial:") :]
        device, baud = rest, str(DEFAULT_BAUD)
        m = re.fullmatch(r"(.+):(\w+)", rest)
        if m and not _is_com_port(rest) and not os.path.exists(rest):
            device, baud = m.group(1), m.group(2)
    elif is_serial_path(url):
        device, baud = url, str(DEFAULT_BAUD)
    else:
        return None
    if not baud.isdigit() or not 50 <= int(baud) <= 20_000_000:
        raise InputError(f"{name}: baud rate {baud!r} in {url!r} is not a whole number in 50..20000000")
    if not device or (not os.path.exists(device) and not _is_com_port(device)):
        raise InputError(f"{name}: serial device {device!r} in {url!r} does not exist")
    return device, int(baud)


#: MAVSDK's connection URLs (``scheme://``) and what pymavlink calls the same link
MAVSDK_FORMS = "udp://[HOST][:PORT], udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT, tcpin://HOST:PORT, serial:///DEVICE[:BAUD]"
#: MAVSDK's defaults: a udp:// server on 14540 on every interface, a serial port at 57 600 baud
MAVSDK_UDP_PORT, MAVSDK_BAUD = 14540, 57600


def pymavlink_url(url: str) -> str:
    """A MAVSDK-style URL as pymavlink spells the same link (anything else unchanged):
    ``udp://[HOST][:PORT]`` and ``udpin://`` listen (udpin:, MAVSDK's default 0.0.0.0:14540),
    ``udpout://`` sends, ``tcp://`` and ``tcpout://`` connect (tcp:), ``tcpin://`` listens,
    ``serial:///DEV[:BAUD]`` (57 600 baud by default)."""
    scheme, sep, rest = url.partition("://")
    if not sep:
        return url
    if scheme == "serial":
        dev, colon, baud = rest.rpartition(":")
        if not colon or not baud.isdigit():
            dev, baud = rest, str(MAVSDK_BAUD)
        return f"serial:{dev}:{baud}"
    kind = {
        "udp": "udpin",
        "udpin": "udpin",
        "udpout": "udpout",
        "tcp": "tcp",
        "tcpout": "tcp",
        "tcpin": "tcpin",
    }
    if scheme not in kind:
        raise InputError(
            f"{url!r} is not a connection pymavlink opens: use one of "
            + ", ".join(f"{k}:HOST:PORT" for k in NETWORK_SCHEMES)
            + f", serial:DEVICE:BAUD, or MAVSDK's {MAVSDK_FORMS}"
        )
    if rest.startswith("["):  # [IPv6]:PORT
        host, _, port = rest[1:].partition("]")
        host, port = f"[{host}]", port.lstrip(":")
    elif ":" in rest:
        host, _, port = rest.rpartition(":")
    else:
        host, port = rest, ""
    if scheme == "udp":
        host = host or "0.0.0.0"
        port = port or str(MAVSDK_UDP_PORT)
    if not host or not port:
        raise InputError(f"{url!r}: expected {scheme}://HOST:PORT; MAVSDK forms that work: {MAVSDK_FORMS}")
    return f"{kind[scheme]}:{host}:{port}"


def check_url(url: str, name: str) -> tuple[str, int] | None:
    """A connection string: a network one (``udpin:H:P``, ``udpout:H:P``, ``udp:``, ``tcp:``,
    ``tcpin:``) must have a port in 0..65535 and a host that resolves; a serial one
    (``serial:/dev/ttyACM0:921600``, or the device path) must name a device that exists and a
    whole baud rate.  Returns a serial link's (device, baud), None for a network one."""
    try:
        url = pymavlink_url(url)
    except InputError as exc:
        raise InputError(f"{name}: {exc}") from None
    kind, _, rest = url.partition(":")
    if kind == "serial" or is_serial_path(url):
        return parse_serial(url, name)
    if kind not in NETWORK_SCHEMES:
        raise InputError(
            f"{name}: {url!r} is not a connection pymavlink opens: use one of "
            + ", ".join(f"{k}:HOST:PORT" for k in NETWORK_SCHEMES)
            + ", serial:DEVICE:BAUD or a serial device path (/dev/ttyACM0); or MAVSDK's "
            + MAVSDK_FORMS
        )
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise InputError(f"{name}: expected {kind}:HOST:PORT, got {url!r}")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError(f"{name}: port {port!r} in {url!r} is not a number in 0..65535")
    import socket

    try:
        socket.getaddrinfo(
            host.strip("[]"), int(port), proto=socket.IPPROTO_UDP if kind.startswith("udp") else 0
        )
    except (socket.gaierror, UnicodeError) as exc:
        raise InputError(f"{name}: cannot resolve host {host!r} in {url!r} ({exc})") from None
    return None
