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
