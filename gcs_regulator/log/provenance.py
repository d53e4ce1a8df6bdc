"""Where a result came from: the command, the time, the code (a git commit) and the version.

Written into every flight log (``run`` metadata) so that a table built from logs
(docs/measurements.md) names, in each row, what was run, when, and by which code.
"""

from __future__ import annotations

import os
import shlex
import subprocess
import sys
import time


def commit() -> str:
    """The git commit of the checkout this package runs from, ``+dirty`` when its tracked files
    differ from it; ``unknown`` outside a git checkout of its own (an installed wheel, also one
    installed inside another project's repository)."""
    root = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    try:
        head = subprocess.run(
            ["git", "-C", root, "rev-parse", "--show-toplevel", "--short=12", "HEAD"],
            capture_output=True,
            text=True,
            timeout=5,
        )
        lines = head.stdout.split()
        if head.returncode != 0 or len(lines) != 2 or os.path.realpath(lines[0]) != os.path.realpath(root):
            return "unknown"
        dirty = subprocess.run(
            ["git", "-C", root, "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=5,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return lines[1] + ("+dirty" if dirty else "")


def version() -> str:
    from importlib.metadata import PackageNotFoundError, version as v

    try:
        return v("gcs_regulator")
    except PackageNotFoundError:
        return "unknown"


def cli_command(argv: list[str]) -> str:
    """The command as a user types it: ``gcs-regulator`` and its arguments."""
    return "gcs-regulator " + shlex.join(argv)


def provenance(command: str | None = None) -> dict[str, str]:
    """``command`` (the CLI's, :func:`cli_command`; None: called from Python, named by the
    interpreter's own command line), ``started_utc``, ``commit``, ``version``."""
    return {
        "command": command or f"from Python: {shlex.join([os.path.basename(sys.argv[0]), *sys.argv[1:]])}",
        "started_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "commit": commit(),
        "version": version(),
    }
