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

#: after a lost position (a GPS loss, a failed estimator) the reported horizontal velocity decays
#: to rest with this time constant (s) and the position follows it: an EKF without an absolute
#: position fuses a fake one (PX4 EKF2's fake-position fusion, ArduPilot EKF3's constant
#: position mode), so it soon reports the vehicle at rest while it coasts on
FAKE_FUSION_TAU_S = 0.5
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
        #: the horizontal estimate after a lost position: (vehicle ms of the loss, last report's
        #: ms, its north-west position (m)); None while the position is good
        self._lost: list | None = None

    def lose_position(self, time_boot_ms: int, x: np.ndarray) -> None:
        """From ``time_boot_ms`` on the horizontal estimate dead-reckons (:data:`FAKE_FUSION_TAU_S`)."""
        if self._lost is None:
            self._lost = [int(time_boot_ms), int(time_boot_ms), np.array([x[0], x[2]], float)]

    def _dead_reckoned(self, x: np.ndarray, time_boot_ms: int) -> None:
        t_lost, t_last, p = self._lost
        decay = math.exp(-max(time_boot_ms - t_lost, 0) / 1000.0 / FAKE_FUSION_TAU_S)
        v = np.array([x[1], x[3]]) * decay
        p = p + v * max(time_boot_ms - t_last, 0) / 1000.0
        self._lost[1], self._lost[2] = max(time_boot_ms, t_last), p
        x[0], x[2], x[1], x[3] = p[0], p[1], v[0], v[1]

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
        if self._lost is not None:
            self._dead_reckoned(x, time_boot_ms)
        if self.config.position_noise_m > 0:
            x[_POS] += self.rng.normal(scale=self.config.position_noise_m, size=3)
        if self.config.attitude_noise_rad > 0:
            x[_ANG] += self.rng.normal(scale=self.config.attitude_noise_rad, size=3)
        if self.config.velocity_noise_m_s > 0:
            x[_VEL] += self.rng.normal(scale=self.config.velocity_noise_m_s, size=3)
        if self.wander_std > 0 or np.any(self.bias_mean):
            x[_VEL] += self.velocity_bias(time_boot_ms)
        return x
