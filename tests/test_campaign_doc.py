"""docs/campaign.md is generated from the campaigns kept in docs/campaign/, and every row there
scores the verdict the code gives now (its campaign's verdict fingerprint is today's; the gate
and the scoring no older than the rows), flown from a clean tree, with the vehicle file it names
as it is now."""

from __future__ import annotations

import hashlib
import json


from conftest import ROOT, stale_commits
from gcs_regulator.cli.campaign_doc import FOLDER, MANIFEST, markdown

#: how a flight's verdict is asked and scored: a row flown before the last change here is stale
#: (the verdict's own answers are held by the fingerprint: tests/verdict_fingerprint.py)
GATE_AND_SCORING = (
    "gcs_regulator/fly/gate.py",
    "gcs_regulator/fly/airborne.py",
    "gcs_regulator/identify/air.py",
    "gcs_regulator/scale/campaign.py",
)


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


def test_every_campaign_scores_the_verdict_the_code_gives_now():
    """Each campaign's fingerprint (``python tests/verdict_fingerprint.py`` run at its rows'
    commit) is the code's today: the check answers every reference question as it did then."""
    from verdict_fingerprint import fingerprint

    now = fingerprint()
    for entry in json.loads(MANIFEST.read_text()):
        assert entry.get("verdict_fingerprint") == now, (
            f"{entry['summary']}: flown with a verdict that answers otherwise today "
            f"({entry.get('verdict_fingerprint')} != {now}): fly the campaign again"
        )


def test_no_row_is_older_than_the_gate_and_the_scoring():
    last, stale = stale_commits(GATE_AND_SCORING, {row["commit"] for _, row in _rows()})
    assert not stale, (
        f"rows flown at {stale}, before the gate or the scoring last changed ({last[:12]}): fly the campaign again"
    )


def test_every_standalone_agreement_is_of_todays_verdict():
    """A campaign's stand-alone check results (tests/standalone_check.py) were computed by the
    verdict code of today (its fingerprint) for that campaign's rows."""
    from gcs_regulator.cli.campaign_doc import standalone_file
    from verdict_fingerprint import fingerprint

    now = fingerprint()
    for entry in json.loads(MANIFEST.read_text()):
        path = standalone_file(entry)
        if not path.exists():
            continue
        sa = json.loads(path.read_text())
        assert sa["verdict_fingerprint"] == now, (
            f"{path.name} is stale: python tests/standalone_check.py again"
        )
        flights = {r["mission"]: r for r in json.loads((FOLDER / entry["summary"]).read_text())["flights"]}
        for r in sa["rows"]:
            assert flights[r["mission"]]["met_eps"] == r["met_eps"], (path.name, r["mission"])
