"""Turbulence for the built-in vehicle (``sim --turbulence FX,FY,FZ``): a bounded random wind force.

Per axis a first-order Gauss–Markov process (stationary std F_i / 3, correlation time
:data:`CORRELATION_S`) clipped to ±F_i — a gust that never exceeds the bound the check's
``gust_m_s2`` is for (F_i / mass).  Sampled exactly on a fixed grid of vehicle time from its own
generator: one seed gives one gust history as a function of vehicle time.  Pure: no I/O.
"""

from __future__ import annotations

import math

import numpy as np

#: correlation time (s) of the turbulence: its power lies below ≈ 0.3 Hz, where it moves the vehicle
CORRELATION_S = 0.5
#: its grid (ms of vehicle time): the force holds between grid times
STEP_MS = 10


class Turbulence:
    """The extra wind force (N, model frame) at a vehicle time."""

    def __init__(self, bound_n, seed: int) -> None:
        self.bound = np.asarray(bound_n, float)
        self.rng = np.random.default_rng([int(seed), 0x7B])
        a = math.exp(-STEP_MS / 1000.0 / CORRELATION_S)
        self._decay, self._innovation = a, math.sqrt(1.0 - a * a)
        self._state = self.rng.normal(size=3) / 3.0  # in units of the bound
        self._grid_ms = 0

    def force(self, t_s: float) -> np.ndarray:
        """The force at vehicle time ``t_s`` (the value of the last grid time before it)."""
        t_ms = int(t_s * 1000.0)
        while self._grid_ms + STEP_MS <= t_ms:
            self._state = self._decay * self._state + self._innovation * self.rng.normal(size=3) / 3.0
            self._grid_ms += STEP_MS
        return self.bound * np.clip(self._state, -1.0, 1.0)
