"""The period map of the loop as flown: ``fly``'s sampled, delayed regulator, discretised exactly
(docs/theory.md §7f); :mod:`gcs_regulator.verdict.flown` takes its dwell times and worst cases.

``fly`` does not fly the continuous loop of eq. (33).  At each sample t_k = k h it measures
x_k (the estimate, with its noise ν_k), corrects the velocity bias (b̂), updates the sampled
disturbance observer (d̂), predicts the state at t_k + τ (:class:`~gcs_regulator.verdict.predictor.LoopPredictor`),
and sends u_k = u0 − K x̂ + L w(t_k + τ) + L_d d̂_k, which the vehicle holds from t_k + τ to
t_{k+1} + τ.  On the design's linear plant ẋ = A x + B (u − u0) + E (d̄ + δ(t)) every one of
these steps is linear, so one period is an exact linear map of the loop's state

    z = [x, x^m_{k−1}, b̂_{k−1}, d̂_{k−1}, u_{k−1} … u_{k−M}, d̄]

(the true state, the previous measurement, the two estimators, the inputs still in the
pipeline, the constant disturbance):  z_{k+1} = F z_k + G_ν ν_k + G_ω ω_k + Σ_s G_s δ_{k,s},
ω_k = L w(t_k + τ) the exosystem's feed-forward, δ_{k,s} the gust over the s-th of
``substeps`` equal parts of the period.  The plant's part is the zero-order hold's matrix
exponential over each interval where the input is constant (the fractional delay splits the
period in two), so nothing is approximated but the delay's rounding to h / ``substeps``.

The error ``fly`` logs — and ``replay`` judges — is the measured one, e_k = C x^m_k − Q w(t_k).
Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..theory.design import Design
from ..theory.disturbance import DisturbanceModel, disturbance_input
from .memo import by_identity

_POS = np.array([0, 2, 4])
_VEL = np.array([1, 3, 5])
#: the period is split into this many equal parts: the delay is rounded to one part, a gust
#: is constant over each (2 ms at 50 Hz)
DEFAULT_SUBSTEPS = 10


def zoh(A: np.ndarray, B: np.ndarray, t: float) -> tuple[np.ndarray, np.ndarray]:
    """(e^{A t}, ∫₀ᵗ e^{A s} ds B): the exact zero-order hold over ``t`` (Van Loan's block exponential)."""
    n, m = B.shape
    M = np.zeros((n + m, n + m))
    M[:n, :n], M[:n, n:] = A, B
    F = sla.expm(M * t)
    return F[:n, :n], F[:n, n:]


@dataclass(frozen=True)
class SampledLoop:
    """The period map of the loop as flown (see the module's docstring).

    ``T``/``T_first`` act on ζ = [z; ν; ω] (the first tick updates neither estimator: ``fly``'s
    estimators need a previous sample); ``gust`` (substeps, nz, 3) maps each part's gust to
    z_{k+1}; ``C_z``, ``C_nu`` give the measured output C x^m_k = C_z z_k + C_nu ν_k.
    """

    rate_hz: float
    delay_s: float  # the delay flown: the asked one rounded to h / substeps
    substeps: int
    n_z: int
    T: np.ndarray = field(repr=False)
    T_first: np.ndarray = field(repr=False)
    gust: np.ndarray = field(repr=False)
    C_z: np.ndarray = field(repr=False)
    C_nu: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)  # the feed-forward gain of ω = L w(t + τ)
    n_x: int = 12  # z[:n_x] is the plant's state
    dbar_start: int = 0  # z[dbar_start:dbar_start + 3] is d̄

    @property
    def period_s(self) -> float:
        return 1.0 / self.rate_hz

    @property
    def F(self) -> np.ndarray:
        return self.T[:, : self.n_z]

    @property
    def G_nu(self) -> np.ndarray:
        return self.T[:, self.n_z : self.n_z + 6]

    @property
    def G_omega(self) -> np.ndarray:
        return self.T[:, self.n_z + 6 :]

    @property
    def F_loop(self) -> np.ndarray:
        """F without the constant d̄ (its eigenvalues 1): the loop's own dynamics."""
        k = self.dbar_start
        return self.T[:k, :k]

    @property
    def spectral_radius(self) -> float:
        """The loop's (d̄ left out): below 1 when the sampled loop is stable."""
        return float(np.max(np.abs(np.linalg.eigvals(self.F_loop))))


@by_identity
def sampled_loop(
    design: Design,
    dm: DisturbanceModel | None,
    rate_hz: float,
    delay_s: float = 0.0,
    velocity_bias_bandwidth_rad_s: float | None = None,
    substeps: int = DEFAULT_SUBSTEPS,
) -> SampledLoop:
    """The exact period map of ``fly``'s loop at ``rate_hz`` with loop delay ``delay_s``.

    ``dm`` None: the plain regulator (no observer; d̂ ≡ 0).  ``velocity_bias_bandwidth_rad_s``
    None: no velocity-bias estimate (as ``fly`` without the internal model).
    """
    # long: the period map built in the order fly's tick runs (measure, bias, observer, predictor, control, hold), one readable block per stage
    A, B, C = design.plant.A, design.plant.B, design.plant.C
    n, m = B.shape
    p = C.shape[0]
    E = disturbance_input(n)
    h = 1.0 / rate_hz
    ds = h / substeps
    D = int(round(delay_s / ds))
    q, r = divmod(D, substeps)
    M = q + 2  # inputs kept: u_{k−1} … u_{k−q−2}
    # z layout
    ix = slice(0, n)
    ixm = slice(n, 2 * n)
    ib = slice(2 * n, 2 * n + 3)
    idh = slice(2 * n + 3, 2 * n + 6)
    iu0 = 2 * n + 6
    iU = [slice(iu0 + i * m, iu0 + (i + 1) * m) for i in range(M)]  # iU[i] = u_{k−1−i}
    idb = slice(iu0 + M * m, iu0 + M * m + 3)
    nz = idb.stop
    nzeta = nz + 6 + m
    inu = slice(nz, nz + 6)
    iom = slice(nz + 6, nzeta)

    def sel(s: slice, rows: int) -> np.ndarray:
        out = np.zeros((rows, nzeta))
        out[:, s] = np.eye(rows)
        return out

    P = np.zeros((n, 6))  # the noise enters the measured positions and velocities
    P[_POS, [0, 1, 2]] = 1.0
    P[_VEL, [3, 4, 5]] = 1.0
    Vsel = np.zeros((n, 3))
    Vsel[_VEL, [0, 1, 2]] = 1.0
    x = sel(ix, n)
    xm = x + P @ sel(inu, 6)
    xm_prev = sel(ixm, n)
    b_prev, dh_prev = sel(ib, 3), sel(idh, 3)
    U = [sel(s, m) for s in iU]  # U[i] = u_{k−1−i}
    omega = sel(iom, m)
    dbar = sel(idb, 3)

    tau = D * ds
    # the prediction over [t_k, t_k + τ] with the inputs already sent (predictor.py), in time
    # order: u_{k−q−1} over [0, r ds), then u_{k−q} … u_{k−1} a period each — each carried to t_k + τ
    pred_pieces = [(q, 0.0, r * ds)] + [(q - 1 - i, r * ds + i * h, r * ds + (i + 1) * h) for i in range(q)]
    pred_weights = [
        (i, sla.expm(A * (tau - a1)) @ zoh(A, B, a1 - a0)[1]) for i, a0, a1 in pred_pieces if a1 > a0
    ]
    phi_tau, gam_e_tau = zoh(A, E, tau)
    phi_r, gam_r = zoh(A, B, r * ds)
    phi_rest, gam_rest = zoh(A, B, (substeps - r) * ds)
    _, gam_eh = zoh(A, E, h)

    def tick(first: bool) -> np.ndarray:
        if velocity_bias_bandwidth_rad_s is None:
            b = np.zeros((3, nzeta))
        elif first:
            b = b_prev
        else:
            beta = 1.0 - np.exp(-velocity_bias_bandwidth_rad_s * h)
            resid = 0.5 * (xm[_VEL] + xm_prev[_VEL]) - (xm[_POS] - xm_prev[_POS]) / h
            b = (1.0 - beta) * b_prev + beta * resid
        xc = xm - Vsel @ b
        xc_prev = xm_prev - Vsel @ b_prev
        if dm is None:
            dh = np.zeros((3, nzeta))
        elif first:
            dh = dh_prev
        else:
            held = (r * U[q + 1] + (substeps - r) * U[q]) / substeps  # the input acting over [t_{k−1}, t_k]
            pred = 0.5 * (A[_VEL] @ (xc + xc_prev)) + B[_VEL] @ held
            rho = (xc[_VEL] - xc_prev[_VEL]) / h - pred
            a = (1.0 - np.exp(-np.asarray(dm.bandwidth_rad_s) * h))[:, None]
            dh = (1.0 - a) * dh_prev + a * rho
        if D > 0:
            xh = phi_tau @ xc + gam_e_tau @ dh
            for i, wgt in pred_weights:
                xh = xh + wgt @ U[i]
        else:
            xh = xc
        u = -design.K @ xh + omega + (dm.L_d @ dh if dm is not None else 0.0)
        # the plant over the period: u_{k−q−1} for r parts, then u_{k−q} (u_k itself when q = 0)
        acting_late = u if q == 0 else U[q - 1]
        x_next = phi_rest @ (phi_r @ x + gam_r @ U[q]) + gam_rest @ acting_late + gam_eh @ dbar
        rows = np.zeros((nz, nzeta))
        rows[ix] = x_next
        rows[ixm] = xm
        rows[ib] = b
        rows[idh] = dh
        rows[iU[0]] = u
        for i in range(1, M):
            rows[iU[i]] = U[i - 1]
        rows[idb] = dbar
        return rows

    T, T_first = tick(False), tick(True)
    gust = np.zeros((substeps, nz, 3))
    phi_s, gam_s = zoh(A, E, ds)
    for s in range(substeps):
        gust[s, ix] = np.linalg.matrix_power(phi_s, substeps - 1 - s) @ gam_s
    C_z = np.zeros((p, nz))
    C_z[:, ix] = C
    return SampledLoop(
        float(rate_hz),
        D * ds,
        int(substeps),
        nz,
        T,
        T_first,
        gust,
        C_z,
        C @ P,
        design.L,
        n,
        idb.start,
    )


#: states are propagated this many periods at once (powers of the augmented map)
BLOCK = 50


@by_identity
def exo_powers(loop: SampledLoop, S: np.ndarray, block: int = BLOCK) -> np.ndarray:
    """F̄, F̄², …, F̄^block of the loop augmented with the exosystem it looks ahead at:
    z̄ = [z; w(t_k + τ)], z̄_{k+1} = [[F, G_ω L], [0, e^{S h}]] z̄_k — within a segment the
    reference is the cubic's flow, so the drive is a state and the loop autonomous."""
    nz, r = loop.n_z, S.shape[0]
    Fb = np.zeros((nz + r, nz + r))
    Fb[:nz, :nz] = loop.F
    Fb[:nz, nz:] = loop.G_omega @ loop.L
    Fb[nz:, nz:] = sla.expm(S * loop.period_s)
    out = [Fb]
    for _ in range(block - 1):
        out.append(out[-1] @ Fb)
    return np.stack(out)


def propagate(P: np.ndarray, zbar0: np.ndarray, K: int) -> np.ndarray:
    """z̄_0 … z̄_K from z̄_0 (n̄, c), a block of periods at a time."""
    out = np.empty((K + 1,) + zbar0.shape)
    out[0] = zbar0
    k = 0
    while k < K:
        b = min(len(P), K - k)
        out[k + 1 : k + 1 + b] = P[:b] @ out[k]
        k += b
    return out


def with_reference(z: np.ndarray, w_ahead: np.ndarray) -> np.ndarray:
    """z̄ = [z; w] for the columns of z (nz, c): the reference drives column 0 only (the others
    are the responses to a unit d̄)."""
    wb = np.zeros((w_ahead.size, z.shape[1]))
    wb[:, 0] = w_ahead
    return np.vstack([z, wb])
