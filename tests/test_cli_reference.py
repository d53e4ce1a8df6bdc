"""docs/cli.md is the parser's own help: regenerate it with
``python -m gcs_regulator.cli.reference > docs/cli.md`` when a flag changes."""

from conftest import ROOT
from gcs_regulator.cli.reference import markdown


def test_cli_reference_is_current():
    assert (ROOT / "docs" / "cli.md").read_text() == markdown(), (
        "docs/cli.md is stale: python -m gcs_regulator.cli.reference > docs/cli.md"
    )
