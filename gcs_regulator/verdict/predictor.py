"""Loop-delay compensation by prediction (docs/theory.md §7c).  Pure: no I/O.

A setpoint computed from the state measured at t acts on the vehicle only at t + τ (the
telemetry's age, the ground station's computation, the uplink and the stack's own handling:
the *loop delay*).  On the design's linear plant ẋ = A x + B (u − u0) + E d the state at
t + τ is known exactly at t: it is the measured x(t) carried over [t, t + τ] by the inputs
already sent, which act during that window,

    x̂(t + τ) = e^{Aτ} x(t) + ∫₀^τ e^{A(τ−s)} (B (u(t + s) − u0) + E d̂) ds.

The regulator then answers x̂(t + τ) with the exosystem's w(t + τ) (the Bézier chain is known
ahead), u(t) = u0 − K x̂(t + τ) + L w(t + τ) + L_d d̂, and what acts at t + τ is exactly the
delay-free regulator's input: the closed loop with the delay is the delay-free one shifted by τ
(finite spectrum assignment; Manitius & Olbrot 1979, Artstein 1982), so the dwell times of the
check hold unchanged.

The integral is taken on a grid of ``n`` steps of h = τ / n (exact zero-order-hold matrices);
the input acting in a step is the one acting at its midpoint.
"""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..theory.disturbance import disturbance_input

#: the prediction's grid step (s): inputs switch at the grid's resolution
DEFAULT_STEP_S = 1e-3
#: inputs kept: enough for a loop delay of a few hundred ms at 200 Hz
HISTORY = 256


class LoopPredictor:
    """x̂(t + τ) from x(t) and the inputs sent (:meth:`applied`), on the linear plant (A, B, E)."""

    def __init__(self, A, B, u_trim, E, delay_s: float, step_s: float = DEFAULT_STEP_S) -> None:
        A, B, E = (np.asarray(a, float) for a in (A, B, E))
        if not (delay_s > 0 and np.isfinite(delay_s)):
            raise ValueError(f"loop delay must be > 0 s, got {delay_s!r}")
        n, m = B.shape
        self.delay_s = float(delay_s)
        self.steps = max(1, int(round(delay_s / step_s)))
        self.h = self.delay_s / self.steps
        M = np.zeros((n + m + 3, n + m + 3))
        M[:n, :n], M[:n, n : n + m], M[:n, n + m :] = A, B, E
        F = sla.expm(M * self.h)
        phi, gam, gam_e = F[:n, :n], F[:n, n : n + m], F[:n, n + m :]
        powers = [np.eye(n)]
        for _ in range(self.steps):
            powers.append(phi @ powers[-1])
        self.phi_tau = powers[-1]
        # step k (0 = the window's first) is carried over the n − 1 − k steps after it
        self.input_weights = np.stack([powers[self.steps - 1 - k] @ gam for k in range(self.steps)])
        self.disturbance_weight = sum(powers[j] @ gam_e for j in range(self.steps))
        self.u_trim = np.asarray(u_trim, float)
        self._act_s = np.full(
            HISTORY, -np.inf
        )  # when each input starts acting (ring, ascending by insertion)
        self._v = np.zeros((HISTORY, m))  # its deviation from the trim
        self._count = 0

    @classmethod
    def for_design(cls, design, delay_s: float, step_s: float = DEFAULT_STEP_S) -> "LoopPredictor":
        """The predictor on ``design``'s plant, disturbances entering the velocity states."""
        p = design.plant
        return cls(p.A, p.B, p.u_trim, disturbance_input(p.A.shape[0]), delay_s, step_s)

    def applied(self, t_s: float, u) -> None:
        """The input ``u`` computed from the state measured at ``t_s``: it acts from ``t_s + τ``."""
        i = self._count % HISTORY
        self._act_s[i] = t_s + self.delay_s
        self._v[i] = np.asarray(u, float) - self.u_trim
        self._count += 1

    def _deviations(self, times_s: np.ndarray) -> np.ndarray:
        """The input deviations acting at ``times_s`` (ascending): the latest input that started
        acting at or before each (the trim before any)."""
        k = min(self._count, HISTORY)
        if k == 0:
            return np.zeros((times_s.size, self._v.shape[1]))
        order = (np.arange(self._count - k, self._count)) % HISTORY
        starts, v = self._act_s[order], self._v[order]
        idx = np.searchsorted(starts, times_s, side="right") - 1
        out = v[np.clip(idx, 0, k - 1)]
        out[idx < 0] = 0.0 if k < HISTORY else v[0]
        return out

    def predict(self, t_s: float, x, d_hat=None) -> np.ndarray:
        """x̂(t_s + τ) from the state ``x`` measured at ``t_s`` (and the disturbance estimate)."""
        mids = t_s + (np.arange(self.steps) + 0.5) * self.h
        v = self._deviations(mids)
        out = self.phi_tau @ np.asarray(x, float) + np.einsum("knm,km->n", self.input_weights, v)
        if d_hat is not None:
            out = out + self.disturbance_weight @ np.asarray(d_hat, float)
        return out

    def mean_input(self, t0_s: float, t1_s: float) -> np.ndarray:
        """The input acting over [t0, t1], averaged on the prediction's grid (what the vehicle
        received over a sample interval — the disturbance observer's held input)."""
        n = max(1, int(round((t1_s - t0_s) / self.h)))
        mids = t0_s + (np.arange(n) + 0.5) * (t1_s - t0_s) / n
        return self.u_trim + self._deviations(mids).mean(axis=0)
