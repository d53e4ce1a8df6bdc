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
    """A file the command will write: its folder must exist and it must not be a folder."""
    folder = os.path.dirname(os.path.abspath(path))
    if os.path.isdir(path):
        raise InputError(f"{name}: {path} is a folder, not a file")
    if not os.path.isdir(folder):
        raise InputError(f"{name}: the folder {os.path.dirname(path) or '.'} does not exist (for {path})")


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


def check_url(url: str, name: str) -> None:
    """A network connection string (``udpin:H:P``, ``udpout:H:P``, ``udp:``, ``tcp:``, ``tcpin:``):
    its port must be a number in 0..65535 (serial devices and files pass unchecked)."""
    kind, _, rest = url.partition(":")
    if kind not in ("udpin", "udpout", "udp", "udpbcast", "tcp", "tcpin"):
        return
    host, sep, port = rest.rpartition(":")
    if not sep or not host:
        raise InputError(f"{name}: expected {kind}:HOST:PORT, got {url!r}")
    if not port.isdigit() or not 0 <= int(port) <= 65535:
        raise InputError(f"{name}: port {port!r} in {url!r} is not a number in 0..65535")
