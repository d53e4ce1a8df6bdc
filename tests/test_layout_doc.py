"""docs/layout.md is the tree as the code has it; the house keeps its domains in packages."""

from __future__ import annotations

import importlib
import pkgutil

from conftest import ROOT

from gcs_regulator.cli.layout_doc import PACKAGES, first_sentence, markdown


def test_layout_page_is_current():
    assert (ROOT / "docs" / "layout.md").read_text() == markdown(), (
        "docs/layout.md is stale: python -m gcs_regulator.cli.layout_doc > docs/layout.md"
    )


def test_every_package_is_on_the_page_and_says_what_lives_there():
    found = {str(p.parent.relative_to(ROOT)) for p in ROOT.glob("gcs_regulator/**/__init__.py")}
    found.add("sim")
    assert found - {"gcs_regulator/data"} == set(PACKAGES)
    for pkg in PACKAGES:
        doc = importlib.import_module(pkg.replace("/", ".")).__doc__ or ""
        assert len(doc.split()) >= 8, f"{pkg}/__init__.py says too little of what lives there"


def test_at_most_six_modules_directly_under_the_package():
    top = sorted(p.name for p in (ROOT / "gcs_regulator").glob("*.py"))
    assert top == ["__init__.py", "api.py", "errors.py", "plots.py", "report.py", "validate.py"]


def test_first_sentence_stops_at_the_first_full_stop_not_at_an_abbreviation():
    assert first_sentence("One thing, e.g. two. Three.") == "One thing, e.g. two."
    assert first_sentence("No stop\nacross lines\n\nSecond paragraph.") == "No stop across lines"
    assert first_sentence("v1.16 SIH. Rest.") == "v1.16 SIH."


def test_no_package_re_exports_a_name_equal_to_one_of_its_submodules():
    """``import gcs_regulator.replay.analysis as A`` must give the module, and every dotted name
    that is a submodule must be that submodule (not a function re-exported under its name)."""
    clashes = []
    for pkg in PACKAGES:
        name = pkg.replace("/", ".")
        mod = importlib.import_module(name)
        for info in pkgutil.iter_modules(mod.__path__):
            attr = mod.__dict__.get(info.name)
            if attr is not None and getattr(attr, "__name__", None) != f"{name}.{info.name}":
                clashes.append(f"{name}.{info.name} is {attr!r}")
    assert not clashes, clashes
