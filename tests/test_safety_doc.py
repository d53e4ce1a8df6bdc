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


def test_every_fault_row_names_a_clean_commit_and_a_shipped_vehicle_file():
    vehicles = {
        hashlib.sha256(p.read_bytes()).hexdigest() for p in (ROOT / "missions" / "vehicles").glob("*.toml")
    }
    for entry, row in _all_rows():
        assert row["commit"] and "+dirty" not in row["commit"] and row["commit"] != "unknown", entry
        assert row["vehicle_sha256"] in vehicles, f"{entry['rows']}: a vehicle file no longer shipped"


def test_no_fault_row_is_older_than_the_code_that_handles_faults():
    last, stale = stale_commits(SAFETY_CODE, {row["commit"] for _, row in _all_rows()})
    assert not stale, f"fault rows flown at {stale}, before {last[:12]}: fly them again"
