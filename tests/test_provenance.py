"""The code a log names (log.provenance.commit): this package's own checkout only."""

from __future__ import annotations

import importlib.util
import shutil
import subprocess

import pytest

from conftest import ROOT

SOURCE = ROOT / "gcs_regulator" / "log" / "provenance.py"


def _load(path):
    spec = importlib.util.spec_from_file_location("provenance_copy", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _git(cwd, *args):
    subprocess.run(["git", "-C", str(cwd), *args], check=True, capture_output=True)


@pytest.mark.skipif(shutil.which("git") is None, reason="needs git")
def test_a_package_inside_another_repository_names_no_commit_and_its_own_checkout_does(tmp_path):
    repo = tmp_path / "repo"
    for root in (repo / "site-packages", repo):  # installed inside another repository; a checkout of its own
        target = root / "gcs_regulator" / "log"
        target.mkdir(parents=True, exist_ok=True)
        shutil.copy(SOURCE, target / "provenance.py")
    _git(repo, "init", "-q")
    _git(repo, "add", ".")
    _git(repo, "-c", "user.name=t", "-c", "user.email=t@t", "commit", "-qm", "x")
    head = subprocess.run(
        ["git", "-C", str(repo), "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True
    )
    assert _load(repo / "site-packages" / "gcs_regulator" / "log" / "provenance.py").commit() == "unknown"
    assert _load(repo / "gcs_regulator" / "log" / "provenance.py").commit() == head.stdout.strip()
