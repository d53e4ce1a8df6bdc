"""The Python API's worked example (docs/api.md) runs: every ``python`` block, in order."""

from __future__ import annotations

import re

from conftest import ROOT


def test_docs_api_example_runs(monkeypatch, capsys):
    monkeypatch.chdir(ROOT)
    text = (ROOT / "docs" / "api.md").read_text()
    blocks = re.findall(r"```python\n(.*?)```", text, re.S)
    assert len(blocks) >= 3
    scope: dict = {}
    for block in blocks:
        exec(compile(block, "docs/api.md", "exec"), scope)
    assert "smallest eps_s" in capsys.readouterr().out


def test_import_is_light_and_exports_the_api():
    import gcs_regulator as gr

    assert set(gr.__all__) <= set(dir(gr))
    assert callable(gr.check_mission) and gr.Vehicle().mass_kg == 1.0
