"""The exosystem of the output regulator: chains of integrators (eq. (18)–(24)) and the
hybrid exosystem that plays a mission's Bézier segments (eq. (25)–(29)).

Per axis the exosystem state is ``[B, B′, B″, B‴]`` of the cubic; four axes (x, y, z, ψ)
give the 16-dimensional w of the paper, ordered as in Q.  The flow ``e^{S t}`` is the
nilpotent closed form of eq. (21), never numerical integration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


def chain_exosystem(n_axes: int = 4, order: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """S (blockdiag of ``order``×``order`` upper shifts) and Q (picks each chain's first entry).

    For the paper: S is 16×16, Q is 4×16 with Q(1,1)=Q(2,5)=Q(3,9)=Q(4,13)=1.
    """
    s0 = np.eye(order, k=1)
    s = np.kron(np.eye(n_axes), s0)
    q = np.zeros((n_axes, n_axes * order))
    q[np.arange(n_axes), np.arange(n_axes) * order] = 1.0
    return s, q


def chain_flow(dt, order: int = 4) -> np.ndarray:
    """e^{S0 dt} for one chain (eq. (21)): upper-triangular Taylor matrix, shape (..., order, order)."""
    dt = np.asarray(dt, dtype=float)
    e = np.zeros(dt.shape + (order, order))
    for i in range(order):
        for k in range(i, order):
            e[..., i, k] = dt ** (k - i) / math.factorial(k - i)
    return e


def flow(w0: np.ndarray, dt, order: int = 4) -> np.ndarray:
    """w(t0 + dt) = e^{S dt} w0 for stacked chains; ``w0`` (..., n_axes*order), ``dt`` broadcast."""
    w0 = np.asarray(w0, dtype=float)
    dt = np.asarray(dt, dtype=float)
    n = w0.shape[-1] // order
    chains = w0.reshape(w0.shape[:-1] + (n, order))
    e = chain_flow(dt, order)  # (..., order, order)
    out = np.einsum("...ik,...ak->...ai", e, chains)
    return out.reshape(out.shape[:-2] + (n * order,))


@dataclass(frozen=True)
class HybridExosystem:
    """The hybrid exosystem of eq. (25)–(29) for a chain of segments.

    Attributes
    ----------
    t_jumps_s : (N+1,) array
        Segment boundaries t_1 < … < t_{N+1}; jump j happens at ``t_jumps_s[j]``.
    w0 : (N, 16) array
        Exosystem initial condition of each segment (eq. (22)).
    w_hold : (16,) array
        What it holds after the last segment: the final waypoint at rest (hover).
    """

    t_jumps_s: np.ndarray
    w0: np.ndarray
    w_hold: np.ndarray
    order: int = 4

    @property
    def n_segments(self) -> int:
        return self.w0.shape[0]

    def segment_index(self, t) -> np.ndarray:
        """0-based segment active at ``t``; ``n_segments`` after the end (hover), 0 before the start."""
        t = np.asarray(t, dtype=float)
        j = np.searchsorted(self.t_jumps_s, t, side="right") - 1
        return np.clip(j, 0, self.n_segments)

    def timer(self, t) -> np.ndarray:
        """τ of eq. (26): 0 at each jump, rising to 1 at the next (1 after the end)."""
        t = np.asarray(t, dtype=float)
        j = self.segment_index(t)
        jj = np.minimum(j, self.n_segments - 1)
        t0 = self.t_jumps_s[jj]
        dur = self.t_jumps_s[jj + 1] - t0
        tau = np.clip((t - t0) / dur, 0.0, 1.0)
        return np.where(j >= self.n_segments, 1.0, tau)

    def __call__(self, t) -> np.ndarray:
        """w(t) for scalar or array ``t`` (closed form), shape ``t.shape + (16,)``."""
        t = np.asarray(t, dtype=float)
        j = self.segment_index(t)
        jj = np.minimum(j, self.n_segments - 1)
        dt = np.maximum(t - self.t_jumps_s[jj], 0.0)
        w = flow(self.w0[jj], dt, self.order)
        return np.where((j >= self.n_segments)[..., None], self.w_hold, w)

    def w_after_jump(self, j: int) -> np.ndarray:
        """w just after jump j (0-based): w0_j, or the hover hold after the last segment."""
        return self.w0[j] if j < self.n_segments else self.w_hold
