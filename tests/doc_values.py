"""Values the pages quote that the code computes (tests/doc_numbers.toml's ``computed``
allowances call these as ``v.NAME(...)``): each is computed here from the project's own
functions, so a page's figure fails its test when the code no longer gives it."""

from __future__ import annotations

import math

import numpy as np
from pathlib import Path

from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.theory.design import design, flight_design
from gcs_regulator.theory.plants import attitude_plant, rotor_plant
from gcs_regulator.verdict.check import run_check

ROOT = Path(__file__).resolve().parents[1]
X01 = np.array([9, 0, 7, 0, -1, 0, 0, 0, 0, 0, 1, 0], dtype=float)


def alpha(plant: str, gain: str = "lqr") -> float:
    """The design's α (its slowest eigenvalue's distance from the imaginary axis)."""
    return design({"rotor": rotor_plant, "attitude": attitude_plant}[plant](), gain).alpha


def paper_kappa_bound_s(eps_s: float = 0.01) -> float:
    """The time κ(V) e^{−αt} ‖ε0‖ takes to fall to ε_s for the paper's K from x01 (docs/theory.md §6)."""
    d = design(rotor_plant(), "paper")
    mission = load_mission(str(ROOT / "missions" / "paper_example.toml"))
    e0 = run_check(mission, d, X01, rate_hz=None).segments[0].initial_error_norm
    return math.log(np.linalg.cond(np.linalg.eig(d.A1)[1]) * e0 / eps_s) / d.alpha


def short_hop_segment_1(delay_s: float, rate_hz: float | None) -> tuple[float, float]:
    """short_hop's segment 1 robust dwell time (continuous, and sampled at ``rate_hz``) with the
    loop delay ``delay_s``."""
    m = load_mission(str(ROOT / "missions" / "short_hop.toml"))
    v = m.vehicle.replace(loop_delay_s=delay_s)
    m = m.__class__(**{**m.__dict__, "vehicle": v})
    s = run_check(m, flight_design(v), rate_hz=rate_hz).segments[0]
    return s.dwell_time_robust_s, (s.dwell_time_robust_sampled_s if rate_hz else s.dwell_time_robust_s)
