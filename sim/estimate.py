"""What the built-in vehicle's estimator reports: the truth with the errors a real one has.

White noise on the positions and the attitude (``--noise``) and on the velocities
(``--velocity-noise``), and a bias of the velocity
against the position's rate (``--velocity-bias``, ``--velocity-wander``): a real ArduCopter
SITL's LOCAL_POSITION_NED velocity differs from its position's rate by −15 / −12 / 0 mm/s
(north / east / down), and that difference wanders by about ±3 mm/s below 0.5 Hz while the
position itself stays on the truth.  The wander is a first-order Gauss–Markov process
(stationary std σ, correlation time :data:`WANDER_CORRELATION_S`), sampled exactly on a fixed
grid of vehicle time from its own generator: one seed gives one wander as a function of vehicle
time, however many reports a flight asks for before its mission.  Pure: no I/O.
"""

from __future__ import annotations

import math

import numpy as np

#: correlation time (s) of the velocity bias's wander: its power lies below ≈ 0.5 Hz
WANDER_CORRELATION_S = 2.0
#: the wander's grid (ms of vehicle time): a report carries the value of the last grid time
WANDER_STEP_MS = 10
_POS, _VEL, _ANG = [0, 2, 4], [1, 3, 5], [6, 8, 10]


class EstimateErrors:
    """The errors added to the true state before it is reported (model frame)."""

    def __init__(self, config, rng: np.random.Generator) -> None:
        self.config = config
        self.rng = rng
        self.bias_mean = np.asarray(config.velocity_bias_m_s, float)
        self.wander_std = float(config.velocity_wander_m_s)
        #: the wander's own generator (the noise and the link's faults draw per message)
        self.wander_rng = np.random.default_rng([int(config.seed), 0x57A])
        self.wander = (
            self.wander_rng.normal(scale=self.wander_std, size=3) if self.wander_std > 0 else np.zeros(3)
        )
        self._grid_ms = 0  # the wander's value is the one at this vehicle time
        a = math.exp(-WANDER_STEP_MS / 1000.0 / WANDER_CORRELATION_S)
        self._decay, self._innovation = a, self.wander_std * math.sqrt(1.0 - a * a)

    def velocity_bias(self, time_boot_ms: int) -> np.ndarray:
        """The velocity bias (m/s) at ``time_boot_ms``: the wander at the last grid time."""
        if self.wander_std > 0:
            while self._grid_ms + WANDER_STEP_MS <= time_boot_ms:
                self.wander = self._decay * self.wander + self._innovation * self.wander_rng.normal(size=3)
                self._grid_ms += WANDER_STEP_MS
        return self.bias_mean + self.wander

    def reported(self, x: np.ndarray, time_boot_ms: int) -> np.ndarray:
        """The state ``x`` (12,) as the estimator reports it at ``time_boot_ms``."""
        x = np.array(x, float)
        if self.config.position_noise_m > 0:
            x[_POS] += self.rng.normal(scale=self.config.position_noise_m, size=3)
        if self.config.attitude_noise_rad > 0:
            x[_ANG] += self.rng.normal(scale=self.config.attitude_noise_rad, size=3)
        if self.config.velocity_noise_m_s > 0:
            x[_VEL] += self.rng.normal(scale=self.config.velocity_noise_m_s, size=3)
        if self.wander_std > 0 or np.any(self.bias_mean):
            x[_VEL] += self.velocity_bias(time_boot_ms)
        return x
