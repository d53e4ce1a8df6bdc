"""The import layers (pyproject.toml, [tool.importlinter]) hold, and a planted upward import breaks them."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _lint(cwd: Path) -> subprocess.CompletedProcess:
    code = "import sys; from importlinter.cli import lint_imports_command; sys.exit(lint_imports_command())"
    env = {"PYTHONPATH": str(cwd), "PATH": "/usr/bin:/bin"}
    return subprocess.run(
        [sys.executable, "-c", code], cwd=cwd, env=env, capture_output=True, text=True, timeout=120
    )


def test_layers_contract_is_kept():
    r = _lint(ROOT)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "7 kept, 0 broken" in r.stdout


def test_planted_upward_import_breaks_the_contract(tmp_path):
    for name in ("gcs_regulator", "sim"):
        shutil.copytree(ROOT / name, tmp_path / name, ignore=shutil.ignore_patterns("__pycache__"))
    shutil.copy(ROOT / "pyproject.toml", tmp_path / "pyproject.toml")
    dwell = tmp_path / "gcs_regulator" / "theory" / "dwell.py"
    dwell.write_text(
        dwell.read_text() + "\nfrom ..report import format_check  # planted: math importing a rendering\n"
    )
    r = _lint(tmp_path)
    assert r.returncode != 0
    assert "gcs_regulator.theory.dwell -> gcs_regulator.report" in r.stdout
