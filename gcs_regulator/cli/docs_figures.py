"""The documentation's figures and the stamp that says which code made them.

``gcs-regulator reproduce --docs`` regenerates docs/reproduction (the paper's results, as
``reproduce --out docs/reproduction``) and docs/flight (``fly missions/paper_example.toml
--sim`` then ``replay --plot``, its text summary in summary.txt), then writes
docs/figures.stamp.json: the commit and the SHA-256 of every source file the figures are made
by (:data:`SOURCES`).  A test recomputes that digest: when the code changed since the figures
were made, it fails and names this command.
"""

from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
STAMP = ROOT / "docs" / "figures.stamp.json"
#: what the figures are made by: the math, the simulation, the flight and its analysis, the plots
SOURCES = ("gcs_regulator/*.py", "gcs_regulator/theory/*.py", "gcs_regulator/verdict/*.py",
           "gcs_regulator/mission/*.py", "gcs_regulator/identify/*.py", "gcs_regulator/scale/*.py",
           "gcs_regulator/fly/*.py", "gcs_regulator/replay/*.py", "gcs_regulator/log/*.py",
           "gcs_regulator/link/*.py", "sim/*.py", "missions/paper_example.toml")  # fmt: skip


def sources_digest(root: Path = ROOT) -> str:
    """SHA-256 over the sorted paths and contents of :data:`SOURCES` (line endings as stored)."""
    h = hashlib.sha256()
    files = sorted({p for pattern in SOURCES for p in root.glob(pattern) if p.is_file()})
    for p in files:
        h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes() + b"\0")
    return h.hexdigest()


def regenerate(say=print) -> int:
    """docs/reproduction, docs/flight and the stamp; the exit code of the first step that failed."""
    from ..log.provenance import commit

    made_by = commit()  # before the steps rewrite the tracked figures
    cli = [sys.executable, "-m", "gcs_regulator.cli"]
    log = ROOT / "flights" / "docs_flight.mcap"
    os.makedirs(log.parent, exist_ok=True)
    steps = [
        ("the paper's results", [*cli, "reproduce", "--out", "docs/reproduction"], None),
        (
            "the docs flight",
            [
                *cli,
                "fly",
                "missions/paper_example.toml",
                "--sim",
                "--log",
                str(log.relative_to(ROOT)),
                "--quiet",
            ],
            None,
        ),  # fmt: skip
        ("its figures", [*cli, "replay", str(log.relative_to(ROOT)), "--plot", "docs/flight"], None),
        (
            "its summary",
            [*cli, "replay", str(log.relative_to(ROOT))],
            ROOT / "docs" / "flight" / "summary.txt",
        ),
    ]
    for what, cmd, out in steps:
        say(f"reproduce --docs: {what}: {' '.join(cmd[2:])}")
        r = subprocess.run(cmd, cwd=ROOT, capture_output=out is not None, text=True)
        if r.returncode != 0:
            say(
                f"reproduce --docs: {what} failed (exit {r.returncode})"
                + (f": {r.stderr[-400:]}" if out else "")
            )
            return r.returncode
        if out is not None:
            out.write_text(r.stdout)
    stamp = {"commit": made_by, "sources_sha256": sources_digest(), "sources": list(SOURCES)}
    STAMP.write_text(json.dumps(stamp, indent=1) + "\n")
    say(f"reproduce --docs: stamped {STAMP.relative_to(ROOT)} (commit {stamp['commit']})")
    return 0
