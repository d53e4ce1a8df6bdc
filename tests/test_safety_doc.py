"""docs/safety.md's fault campaigns are generated from the rows kept in docs/safety/campaigns/,
and every row there was flown from a clean tree, by the fault-handling code as it is now, with
a vehicle file still shipped."""

from __future__ import annotations

import hashlib
import json


from conftest import ROOT, stale_commits
from gcs_regulator.cli.safety_doc import MANIFEST, PAGE, block, page_with_block, rows
from gcs_regulator.scale import faults

#: what decides a fault flight's outcome: a row flown before the last change here is stale
SAFETY_CODE = (
    "gcs_regulator/scale/faults.py",
    "gcs_regulator/scale/faultflight.py",
    "gcs_regulator/link/failsafes.py",
    "gcs_regulator/fly/handover.py",
)


def _all_rows():
    for entry in json.loads(MANIFEST.read_text()):
        for row in rows(entry):
            yield entry, row


def test_the_safety_page_block_is_current():
    text = PAGE.read_text()
    assert page_with_block(text) == text, (
        "docs/safety.md's fault campaigns are stale: python -m gcs_regulator.cli.safety_doc --write"
    )
    assert block() in text


def test_every_campaign_has_its_rows_and_every_row_its_judgement():
    entries = json.loads(MANIFEST.read_text())
    assert entries
    for entry, row in _all_rows():
        assert set(faults.COLUMNS) <= set(row), entry["rows"]
        # the judgement kept is the one the limits give now
        assert row["outside"] == faults.outside_limits(row), (entry["rows"], row["mission"])
        assert row["within_limits"] == (not row["outside"])
        assert f"--fault {row['fault']}" in entry["command"]


def _vehicle_at(commit: str, path: str) -> bytes | None:
    """The vehicle file ``path`` as it was at ``commit`` (None outside a git checkout or a shallow one)."""
    import subprocess

    r = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:{path}"], capture_output=True, timeout=60)
    return r.stdout if r.returncode == 0 else None


def test_every_fault_row_names_a_clean_commit_and_a_vehicle_that_flies_as_the_shipped_one():
    """A fault flight's outcome is decided by the vehicle's physics (its mass, drag, attitude loop,
    delay: what the design and the flight use), not by the check's floors (noise, gusts, drift,
    their processes: what only the verdict reads, and fault flights are flown with --force).  So a
    row flown with a file the repository has re-identified since stays valid while the file it
    names — as it was at the row's commit, its SHA-256 the row's — has the physics of the file
    shipped under that name now."""
    import re

    import pytest

    import tomllib

    from gcs_regulator.theory.vehicle import SCALAR_NAMES, vehicle_from_table

    def parse(data: bytes):
        return vehicle_from_table(tomllib.loads(data.decode())["vehicle"])

    shipped = {p.name: p for p in (ROOT / "missions" / "vehicles").glob("*.toml")}
    for entry, row in _all_rows():
        assert row["commit"] and "+dirty" not in row["commit"] and row["commit"] != "unknown", entry
        path = re.search(r"--vehicle (\S+)", entry["command"]).group(1)
        now = shipped[path.rsplit("/", 1)[-1]]
        if hashlib.sha256(now.read_bytes()).hexdigest() == row["vehicle_sha256"]:
            continue
        then = _vehicle_at(row["commit"].removesuffix("+dirty"), path)
        if then is None:
            pytest.skip("the row's commit is not in this clone")
        assert hashlib.sha256(then).hexdigest() == row["vehicle_sha256"], (
            f"{entry['rows']}: flown with another file than {path}"
        )
        a, b = parse(then), parse(now.read_bytes())
        assert {k: getattr(a, k) for k in SCALAR_NAMES} == {k: getattr(b, k) for k in SCALAR_NAMES}, (
            f"{entry['rows']}: flown with a {path} whose physics is no longer the shipped one's: fly them again"
        )


def test_no_fault_row_is_older_than_the_code_that_handles_faults():
    last, stale = stale_commits(SAFETY_CODE, {row["commit"] for _, row in _all_rows()})
    assert not stale, f"fault rows flown at {stale}, before {last[:12]}: fly them again"
