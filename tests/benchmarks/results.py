"""A benchmark's figures, kept: ``tests/benchmarks/results/NAME.json`` holds what the script
measured, the command that measured it, the commit it ran (``+dirty`` when the tree differed) and
the machine; the pages that quote a figure link the file (tests/doc_numbers.py traces them)."""

from __future__ import annotations

import json
import os
import platform
import shlex
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))
from gcs_regulator.log.provenance import commit  # noqa: E402

FOLDER = Path(__file__).resolve().parent / "results"


def keep(name: str, figures: dict) -> Path:
    """Write ``figures`` as benchmark ``name``'s result; the path written."""
    FOLDER.mkdir(exist_ok=True)
    script = os.path.relpath(os.path.abspath(sys.argv[0]), FOLDER.parents[2])
    record = {
        "command": shlex.join(["python", script, *sys.argv[1:]]),
        "commit": commit(),
        "date": time.strftime("%Y-%m-%d", time.gmtime()),
        "machine": {
            "cpus": os.cpu_count(),
            "python": platform.python_version(),
            "system": platform.platform(),
        },
        "figures": figures,
    }
    path = FOLDER / f"{name}.json"
    path.write_text(json.dumps(record, indent=1) + "\n")
    print(f"kept in {path.relative_to(FOLDER.parents[2])}", file=sys.stderr)
    return path
