"""The documentation's figures are made by the code as it is: docs/figures.stamp.json holds the
digest of the sources that made docs/reproduction and docs/flight (``gcs-regulator reproduce
--docs`` writes both)."""

from __future__ import annotations

import json

from gcs_regulator.cli.docs_figures import STAMP, sources_digest


def test_the_docs_figures_are_not_older_than_the_code_they_plot():
    stamp = json.loads(STAMP.read_text())
    assert stamp["sources_sha256"] == sources_digest(), (
        f"docs/reproduction and docs/flight were made by older code (commit {stamp['commit']}): "
        "run `gcs-regulator reproduce --docs` and commit what it writes"
    )


def test_the_digest_changes_with_any_source(tmp_path):
    (tmp_path / "gcs_regulator").mkdir()
    src = tmp_path / "gcs_regulator" / "a.py"
    src.write_text("x = 1\n")
    one = sources_digest(tmp_path)
    src.write_text("x = 2\n")
    assert sources_digest(tmp_path) != one
