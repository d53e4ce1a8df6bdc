"""What the built-in vehicle's estimator reports: the truth with the errors a real one has.

White noise on the positions and the attitude (``--noise``), and a bias of the velocity
against the position's rate (``--velocity-bias``, ``--velocity-wander``): a real ArduCopter
SITL's LOCAL_POSITION_NED velocity differs from its position's rate by −15 / −12 / 0 mm/s
(north / east / down), and that difference wanders by about ±3 mm/s below 0.5 Hz while the
position itself stays on the truth.  The wander is a first-order Gauss–Markov process
(stationary std σ, correlation time :data:`WANDER_CORRELATION_S`), advanced exactly over each
report's interval.  Pure: no I/O.
"""

from __future__ import annotations

import math

import numpy as np

#: correlation time (s) of the velocity bias's wander: its power lies below ≈ 0.5 Hz
WANDER_CORRELATION_S = 2.0
_POS, _VEL, _ANG = [0, 2, 4], [1, 3, 5], [6, 8, 10]


class EstimateErrors:
    """The errors added to the true state before it is reported (model frame)."""

    def __init__(self, config, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self.bias_mean = np.asarray(config.velocity_bias_m_s, float)
        self.wander_std = float(config.velocity_wander_m_s)
        self.wander = self.rng.normal(scale=self.wander_std, size=3) if self.wander_std > 0 else np.zeros(3)
        self._last_ms: int | None = None

    def velocity_bias(self, time_boot_ms: int) -> np.ndarray:
        """The velocity bias (m/s) at ``time_boot_ms``; the wander advances once per new time."""
        if self._last_ms is None or time_boot_ms > self._last_ms:
            if self._last_ms is not None and self.wander_std > 0:
                a = math.exp(-(time_boot_ms - self._last_ms) / 1000.0 / WANDER_CORRELATION_S)
                self.wander = a * self.wander + self.wander_std * math.sqrt(1.0 - a * a) * self.rng.normal(size=3)
            self._last_ms = time_boot_ms
        return self.bias_mean + self.wander

    def reported(self, x: np.ndarray, time_boot_ms: int) -> np.ndarray:
        """The state ``x`` (12,) as the estimator reports it at ``time_boot_ms``."""
        x = np.array(x, float)
        if self.config.position_noise_m > 0:
            x[_POS] += self.rng.normal(scale=self.config.position_noise_m, size=3)
        if self.config.attitude_noise_rad > 0:
            x[_ANG] += self.rng.normal(scale=self.config.attitude_noise_rad, size=3)
        if self.wander_std > 0 or np.any(self.bias_mean):
            x[_VEL] += self.velocity_bias(time_boot_ms)
        return x
