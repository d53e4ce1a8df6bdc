"""docs/campaign.md is generated from the campaigns kept in docs/campaign/, and every row there
was flown by code no older than the verdict it scores, from a clean tree, with the vehicle file
it names as it is now."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess

import pytest

from conftest import ROOT
from gcs_regulator.cli.campaign_doc import FOLDER, MANIFEST, markdown

#: what a campaign's verdicts are made by: a row flown before the last change here is stale
VERDICT_CODE = (
    "gcs_regulator/verdict",
    "gcs_regulator/theory",
    "gcs_regulator/fly/gate.py",
    "gcs_regulator/scale/campaign.py",
)


def _git(*args) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=60)


def test_the_campaigns_page_is_current():
    assert (ROOT / "docs" / "campaign.md").read_text() == markdown(), (
        "docs/campaign.md is stale: python -m gcs_regulator.cli.campaign_doc > docs/campaign.md"
    )


def _rows():
    for entry in json.loads(MANIFEST.read_text()):
        for row in json.loads((FOLDER / entry["summary"]).read_text())["flights"]:
            yield entry, row


def test_every_row_names_a_clean_commit_and_the_vehicle_file_as_it_is():
    vehicles = {
        hashlib.sha256(p.read_bytes()).hexdigest(): p.name
        for p in (ROOT / "missions" / "vehicles").glob("*.toml")
    }
    for entry, row in _rows():
        assert row["commit"] and "+dirty" not in row["commit"] and row["commit"] != "unknown", (
            entry["summary"],
            row,
        )
        if row["vehicle_sha256"]:
            assert row["vehicle_sha256"] in vehicles, (
                f"{entry['summary']}: flown with a vehicle file no longer shipped"
            )


def test_no_row_is_older_than_the_verdict_code_it_scores():
    if shutil.which("git") is None or _git("rev-parse", "HEAD").returncode != 0:
        pytest.skip("not a git checkout")
    last = _git("log", "-1", "--format=%H", "--", *VERDICT_CODE).stdout.strip()
    for commit in {row["commit"] for _, row in _rows()}:
        r = _git("merge-base", "--is-ancestor", last, commit)
        if r.returncode == 128:
            pytest.skip(f"commit {commit} is not in this clone (a shallow one)")
        assert r.returncode == 0, (
            f"rows flown at {commit}, before the verdict's code last changed ({last[:12]}): fly the campaign again"
        )
