"""The documentation site builds with warnings as errors, and its API reference shows the public
functions and types with the docstrings' reStructuredText roles rendered, not printed."""

from __future__ import annotations

import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT

PUBLIC = ("Mission", "Vehicle", "Design", "CheckReport", "SegmentCheck", "SimResult", "PlanResult",
          "SweepResult", "FlightSummary", "check_mission", "load_mission", "simulate_mission")  # fmt: skip


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    pytest.importorskip("mkdocs", reason="the docs extras (mkdocs) come with pip install -e '.[test]'")
    out = tmp_path_factory.mktemp("site")
    env = dict(os.environ, NO_MKDOCS_2_WARNING="1")
    p = subprocess.run(
        [sys.executable, "-m", "mkdocs", "build", "--strict", "--quiet", "--site-dir", str(out)],
        cwd=ROOT, capture_output=True, text=True, timeout=300, env=env,
    )  # fmt: skip
    assert p.returncode == 0, p.stderr[-3000:]
    return out


def test_the_api_reference_lists_the_public_types_and_functions(site):
    html = (site / "reference" / "api" / "index.html").read_text()
    missing = [name for name in PUBLIC if not re.search(rf'id="gcs_regulator\.[\w.]*\b{name}"', html)]
    assert not missing, missing
    assert "period_map" not in html  # internals are not the reference


def test_no_page_shows_a_literal_rst_role_or_double_colon(site):
    bad = []
    for page in site.rglob("*.html"):
        text = page.read_text()
        for pattern in (r":(?:class|func|meth|mod|data|attr):<code>", r"::\s*</p>"):
            if re.search(pattern, text):
                bad.append(f"{page.relative_to(site)}: {pattern}")
    assert not bad, bad
