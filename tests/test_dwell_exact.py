"""The exact dwell time agrees with an independent root to 1e-9 s.

Independent computation: the closed loop's matrix exponential (``scipy.linalg.expm``, not
the modal form the module uses), a fine grid to find the *last* bracket where
‖C e^{A1 t} ε0‖ crosses ε_s, then ``scipy.optimize.brentq`` on that bracket.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from scipy.optimize import brentq

from gcs_regulator.theory.design import design
from gcs_regulator.theory.dwell import Modes, dwell_times
from gcs_regulator.theory.plants import make_plant

EPS_S = 0.01
HORIZON_S = 40.0
GRID_STEP_S = 0.01


def independent_exact(
    A1: np.ndarray, C: np.ndarray, eps0: np.ndarray, grid_expm: np.ndarray, grid: np.ndarray
) -> np.ndarray:
    """Last crossing of ‖C e^{A1 t} ε0‖ = ε_s for each row of eps0, via expm + brentq."""
    CE = C @ grid_expm  # (T, p, n)
    err = np.linalg.norm(np.einsum("tpn,bn->btp", CE, eps0), axis=-1)  # (b, T)
    assert np.all(err[:, -1] < EPS_S), "horizon too short"
    out = np.zeros(len(eps0))
    for i, e0 in enumerate(eps0):
        above = np.nonzero(err[i] >= EPS_S)[0]
        if len(above) == 0:
            continue
        k = above[-1]
        f = lambda t: np.linalg.norm(C @ sla.expm(A1 * t) @ e0) - EPS_S  # noqa: E731
        out[i] = brentq(f, grid[k], grid[k + 1], xtol=1e-14, rtol=4 * np.finfo(float).eps, maxiter=200)
    return out


@pytest.mark.parametrize("plant,gain", [("rotor", "paper"), ("attitude", "lqr"), ("rotor", "lqr")])
def test_exact_dwell_agrees_with_expm_brentq_to_1e_9(plant, gain):
    d = design(make_plant(plant), gain)
    A1 = d.plant.A - d.plant.B @ d.K
    C = d.plant.C
    rng = np.random.default_rng(20261216)
    n = 1000
    # start errors of 0.05 … 20 m at the output, with velocity, attitude and rate components
    eps0 = rng.normal(size=(n, 12)) * np.array([1, 0.5, 1, 0.5, 1, 0.5, 0.1, 0.1, 0.1, 0.1, 0.3, 0.1])
    eps0 *= (10 ** rng.uniform(np.log10(0.05), np.log10(20.0), size=n))[:, None]
    grid = np.arange(0.0, HORIZON_S + GRID_STEP_S / 2, GRID_STEP_S)
    grid_expm = np.array([sla.expm(A1 * t) for t in grid])
    ref = independent_exact(A1, C, eps0, grid_expm, grid)
    got = dwell_times(Modes.of(A1, C), C, eps0, EPS_S).exact_s
    assert np.count_nonzero(ref) > 900  # the sample exercises the refinement, not the zero case
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
