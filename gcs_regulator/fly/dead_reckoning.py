"""Dead reckoning of the horizontal position and velocity once the estimate has lost its
absolute position (a lost GPS fix; docs/theory.md §7g, docs/safety.md).  Pure: no I/O.

A stack that loses its GPS keeps a good attitude (the IMU and the magnetometer) and a usable
height (the barometer), but its horizontal velocity is no longer measured: PX4's EKF2 fuses a
fake zero-velocity observation, so within a second its estimate says "at rest" while the
vehicle coasts on — on PX4 SIH v1.16 a blind landing from 0.5 m/s drifted 6.76 m in its truth.
The regulator's model knows better: from the last state the estimate could be trusted at, the
horizontal dynamics of eq. (4) (:func:`gcs_regulator.theory.model.rigid_body`, its linear and
quadratic drag) are integrated with the attitude the vehicle reports, the thrust the loop sent
and the disturbance estimate held at its last value,

    ṗ_h = v_h,   v̇_h = R(φ, θ, ψ) e₃ · T/m (horizontal rows) − (k/m) v_h − (c/m)|v_h| v_h + d̂_h,

which is what the brake (:mod:`gcs_regulator.fly.brake`) stops the vehicle on before the stack
lands it blind.  The error grows with the model's mismatch over the time reckoned (a second or
two): what identifying the vehicle (``identify``) keeps small.
"""

from __future__ import annotations

import numpy as np

from ..theory.model import rigid_body

#: the integration step (s): RK4 steps no longer than this within a tick
STEP_S = 0.005
#: the horizontal states of the 12-state x: x, ẋ, y, ẏ
HORIZONTAL = (0, 1, 2, 3)


class DeadReckoner:
    """The horizontal p, v carried from a trusted state by eq. (4) with the measured attitude."""

    def __init__(self, params, x_trusted, t_s: float, d_hat_m_s2) -> None:
        self.params = np.asarray(params, float)
        self.x = np.asarray(x_trusted, float).copy()
        self.t_s = float(t_s)
        self.d = np.asarray(d_hat_m_s2, float)
        self._out = np.zeros(12)
        #: the horizontal acceleration (m/s², x and y) at the last state reckoned
        self.acceleration_m_s2 = np.zeros(2)

    def _rate(self, x: np.ndarray, thrust_n: float) -> np.ndarray:
        f = rigid_body(x, thrust_n, 0.0, 0.0, 0.0, 0.0, self.params, self._out)
        return np.array([f[0], f[1] + self.d[0], f[2], f[3] + self.d[1]])

    def advance(self, t_s: float, x_measured, thrust_n: float) -> np.ndarray:
        """Carry p, v to ``t_s`` (s) with the attitude of ``x_measured`` and the body thrust
        ``thrust_n`` (N) held over the interval; the state x with its horizontal part reckoned."""
        x = np.asarray(x_measured, float).copy()
        dt = float(t_s) - self.t_s
        if dt > 0:
            n = max(1, int(np.ceil(dt / STEP_S)))
            h = dt / n
            idx = list(HORIZONTAL)
            y = self.x[idx]
            for _ in range(n):  # RK4, the attitude and the thrust held
                x[idx] = y
                k1 = self._rate(x, thrust_n)
                x[idx] = y + 0.5 * h * k1
                k2 = self._rate(x, thrust_n)
                x[idx] = y + 0.5 * h * k2
                k3 = self._rate(x, thrust_n)
                x[idx] = y + h * k3
                k4 = self._rate(x, thrust_n)
                y = y + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            x[idx] = y
            self.t_s = float(t_s)
            self.acceleration_m_s2 = self._rate(x, thrust_n)[[1, 3]]
        else:
            x[list(HORIZONTAL)] = self.x[list(HORIZONTAL)]
        self.x = x
        return x.copy()

    @property
    def horizontal_speed_m_s(self) -> float:
        return float(np.hypot(self.x[1], self.x[3]))
