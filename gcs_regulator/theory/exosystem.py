"""The exosystem of the output regulator: chains of integrators (eq. (18)–(24)) and the
hybrid exosystem that plays a mission's Bézier segments (eq. (25)–(29)).

Per axis the exosystem state is ``[B, B′, B″, B‴]`` of the cubic; four axes (x, y, z, ψ)
give the 16-dimensional w of the paper, ordered as in Q.  The flow ``e^{S t}`` is the
nilpotent closed form of eq. (21), never numerical integration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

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
    w_back, back_starts_s : (K, 16), (K,) arrays
        Between the two, the turn-back (:func:`turn_back`): K constant-jerk pieces from the
        state the last segment ends in back to ``w_hold``, starting that long after its end;
        none (K = 0) when the mission ends at rest.
    """

    t_jumps_s: np.ndarray
    w0: np.ndarray
    w_hold: np.ndarray
    order: int = 4
    w_back: np.ndarray = field(default_factory=lambda: np.zeros((0, 16)))
    back_starts_s: np.ndarray = field(default_factory=lambda: np.zeros(0))
    back_s: float = 0.0  # the turn-back's duration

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
        hold = self.w_hold
        if len(self.w_back):
            after = t - self.t_jumps_s[-1]
            k = np.clip(np.searchsorted(self.back_starts_s, after, side="right") - 1, 0, len(self.w_back) - 1)
            back = flow(self.w_back[k], np.maximum(after - self.back_starts_s[k], 0.0), self.order)
            hold = np.where((after < self.back_s)[..., None], back, self.w_hold)
        return np.where((j >= self.n_segments)[..., None], hold, w)

    def w_after_jump(self, j: int) -> np.ndarray:
        """w just after jump j (0-based): w0_j, or after the last segment the turn-back's start
        (the hover hold when there is none)."""
        if j < self.n_segments:
            return self.w0[j]
        return self.w_back[0] if len(self.w_back) else self.w_hold


#: the turn-back after a mission's last segment: its pieces, their shortest duration (s), and
#: the largest acceleration it may ask for (m/s²)
TURN_BACK_PIECES = 3
TURN_BACK_MIN_PIECE_S = 0.5
TURN_BACK_ACCEL_M_S2 = 1.0


def turn_back(end: np.ndarray, hold: np.ndarray, order: int = 4) -> tuple[np.ndarray, float]:
    """From ``end`` — the state w the last segment arrives with, at the final waypoint, moving —
    back to ``hold`` (that waypoint at rest, zero acceleration) with the reference's position,
    velocity and acceleration continuous (C2): three pieces of constant jerk, each T long,
    whose jerks solve, per axis, s(3T) = Φ³ s(0) + Φ²Γ j₁ + ΦΓ j₂ + Γ j₃ = (p_hold, 0, 0) for
    s = (p, v, a), Φ = e^{S T} on one chain, Γ the jerk's input over T.  T is the shortest
    (from :data:`TURN_BACK_MIN_PIECE_S`, growing by a quarter) whose acceleration stays within
    :data:`TURN_BACK_ACCEL_M_S2` (it is piecewise linear: largest at the knots).  Without it
    the hover's reference jumps from the arrival's velocity to rest: on a real ArduCopter a
    0.23–0.27 m overshoot after the square's and the paper mission's final waypoints
    (0.5–0.6 m/s).  Returns the pieces' initial w (3, 16) and T."""
    n = end.size // order
    s0 = end.reshape(n, order)[:, :3]  # per axis p, v, a (the jerk is free)
    goal = hold.reshape(n, order)[:, :3]
    T = TURN_BACK_MIN_PIECE_S
    while True:
        e = chain_flow(np.float64(T), order)
        phi, gam = e[:3, :3], e[:3, 3]
        M = np.column_stack([phi @ phi @ gam, phi @ gam, gam])
        jerks = np.linalg.solve(
            M, (goal - s0 @ np.linalg.matrix_power(phi, TURN_BACK_PIECES).T).T
        ).T  # (n, 3)
        knots = [s0]  # the state at each piece's start, and the end
        for k in range(TURN_BACK_PIECES):
            knots.append(knots[-1] @ phi.T + np.outer(jerks[:, k], gam))
        peak = max(
            float(np.abs(kn[:3, 2]).max()) for kn in knots[1:]
        )  # x, y, z; the first knot is the arrival's own
        if peak <= max(TURN_BACK_ACCEL_M_S2, float(np.abs(s0[:3, 2]).max())) or T > 60.0:
            break
        T *= 1.25
    return np.array([np.column_stack([knots[k], jerks[:, k]]).ravel() for k in range(TURN_BACK_PIECES)]), T
