import pathlib

import numpy as np
import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
PAPER_MISSION = str(ROOT / "missions" / "paper_example.toml")
X01 = np.array([9, 0, 7, 0, -1, 0, 0, 0, 0, 0, 1, 0], dtype=float)


@pytest.fixture(scope="session")
def paper_mission():
    from gcs_regulator.mission.toml_file import load_mission

    return load_mission(PAPER_MISSION)


@pytest.fixture(scope="session")
def paper_design():
    from gcs_regulator.theory.design import design
    from gcs_regulator.theory.plants import rotor_plant

    return design(rotor_plant(), "paper")


# CI runs the property tests on hypothesis's derandomised examples (the same on every
# machine, so a red CI run is reproducible locally with CI=true); locally they explore.
def _hypothesis_profiles():
    import os

    from hypothesis import settings

    settings.register_profile("ci", derandomize=True, print_blob=True)
    if os.environ.get("CI"):
        settings.load_profile("ci")


_hypothesis_profiles()


def stale_commits(code: tuple, commits: set) -> tuple[str, list[str]]:
    """(the last commit that changed any file of ``code``, those of ``commits`` that do not
    descend from it): rows flown by code older than its last change.  Skips outside a git
    checkout, or where a commit is not in this clone (a shallow one)."""
    import shutil
    import subprocess

    def git(*args):
        return subprocess.run(["git", "-C", str(ROOT), *args], capture_output=True, text=True, timeout=60)

    if shutil.which("git") is None or git("rev-parse", "HEAD").returncode != 0:
        pytest.skip("not a git checkout")
    last = git("log", "-1", "--format=%H", "--", *code).stdout.strip()
    stale = []
    for commit in sorted(commits):
        r = git("merge-base", "--is-ancestor", last, commit)
        if r.returncode == 128:
            pytest.skip(f"commit {commit} is not in this clone (a shallow one)")
        if r.returncode != 0:
            stale.append(commit)
    return last, stale
