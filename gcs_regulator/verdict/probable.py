"""The probable answer (docs/theory.md §7h): how likely the loop as flown is to meet ε_s at every
waypoint, with the disturbance's variation and the estimate's noise as stochastic processes
rather than adversaries.

The inputs, per axis: the gusts g(t) and the slow course c(t) of the disturbance, each a
first-order Gauss–Markov process (σ, correlation time τ: E g(t) g(t + s) = σ² e^{−|s|/τ}),
held constant over each of the period map's parts (:mod:`gcs_regulator.verdict.period_map`);
the estimate's noise white at the loop rate (σ = the vehicle's ``position_noise_m``,
``velocity_noise_m_s``); the constant disturbance d̄ uniform over its box (a stated
assumption: a box says nothing of a distribution within it), entering through whatever the
start leaves of it (nothing, after a settled hover).

The loop is linear, so the measured error at sample k is e_k = m_k + E_k d̄ + ξ_k: m_k the
nominal response, E_k d̄ the constant's, and ξ_k zero-mean Gaussian.  ξ's state is the loop's
own state augmented with the two processes'; its covariance obeys the period map's Lyapunov
recursion P_{k+1} = F̄ P_k F̄ᵀ + Q̄, and since the processes and the loop have flown long
before the mission starts, P_k is its stationary solution at every sample.  Segment j meets ε_s
when the error at its last sample before the waypoint is within ε_s — that is the sample the
dwell test ends on (a segment that settles in its time is below ε_s there) and the waypoint's.
The joint probability over the segments, and the minimum ε_s at a confidence P, come from the
exact joint distribution of those samples (their cross-covariances C F̄^{Δk} P Cᵀ) by a Monte
Carlo of :data:`DRAWS` draws with a fixed seed (common random numbers: the answer is the same
for every ε_s asked and every run).  Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .memo import by_identity
from .question import DEFAULT_CONFIDENCE
from .period_map import SampledLoop

#: the Monte Carlo's draws of the joint distribution of the segments' last samples
DRAWS = 20_000
#: draws per sample for the probable dwell time (its per-sample quantile)
SAMPLE_DRAWS = 2_000
#: the Monte Carlo's seed (common random numbers)
SEED = 20261224


@dataclass(frozen=True)
class StochasticInputs:
    """The probable answer's random inputs: two Gauss–Markov processes per axis (x, y, z) and
    the estimate's white noise (n_x, n_y, n_z, n_vx, n_vy, n_vz: σ per sample)."""

    gust_sigma_m_s2: tuple[float, float, float]
    gust_correlation_s: tuple[float, float, float]
    course_sigma_m_s2: tuple[float, float, float]
    course_correlation_s: tuple[float, float, float]
    noise_sigma: tuple[float, ...]

    @classmethod
    def of_vehicle(cls, vehicle) -> "StochasticInputs":
        return cls(
            tuple(vehicle.gust_sigma_m_s2),
            tuple(vehicle.gust_correlation_s),
            tuple(vehicle.course_sigma_m_s2),
            tuple(vehicle.course_correlation_s),
            tuple(vehicle.position_noise_m) + tuple(vehicle.velocity_noise_m_s),
        )


@dataclass(frozen=True)
class Augmented:
    """The period map of the loop's own state (d̄ left out) augmented with the two processes':
    ζ = [y; g; c], ζ_{k+1} = F ζ_k + (white inputs of covariance Q); the measured error's
    fluctuation ξ_k = C ζ_k + C_nu ν_k (ν_k the sample's noise, σ ``noise_sigma``, which also
    enters ζ_{k+1} through G_nu)."""

    F: np.ndarray
    Q: np.ndarray
    C: np.ndarray
    G_nu: np.ndarray
    C_nu: np.ndarray
    noise_cov: np.ndarray
    P: np.ndarray  # the stationary covariance of ζ

    @property
    def error_cov(self) -> np.ndarray:
        """The stationary covariance of ξ_k at one sample."""
        return self.C @ self.P @ self.C.T + self.C_nu @ self.noise_cov @ self.C_nu.T


def _gauss_markov_blocks(loop: SampledLoop, sigma, corr):
    """One process (3 axes) over a period of ``loop.substeps`` parts: (its effect on y_{k+1}
    from its value at the period's start, its own transition over the period, and per part r
    the columns (y; process) of that part's white input)."""
    k, ss = loop.dbar_start, loop.substeps
    ds = loop.period_s / ss
    sigma, corr = np.asarray(sigma, float), np.asarray(corr, float)
    a = np.where(corr > 0, np.exp(-ds / np.where(corr > 0, corr, 1.0)), 0.0)
    b = sigma * np.sqrt(1.0 - a * a)
    G = [loop.gust[s][:k] for s in range(ss)]  # part s's gust → y_{k+1}
    drive = sum(G[s] * a**s for s in range(ss))
    own = np.diag(a**ss)
    inputs = []
    for r in range(ss):
        on_y = sum((G[s] * a ** (s - 1 - r) for s in range(r + 1, ss)), np.zeros((k, 3))) * b
        on_p = np.diag(a ** (ss - 1 - r) * b)
        inputs.append(np.vstack([on_y, on_p]))
    return drive, own, inputs


@by_identity
def augmented(loop: SampledLoop, inputs: StochasticInputs) -> Augmented:
    """The augmented period map and its stationary covariance (the Lyapunov equation's solution:
    the loop and the processes have run long before the mission's first sample)."""
    k = loop.dbar_start
    na = k + 6
    F = np.zeros((na, na))
    F[:k, :k] = loop.F_loop
    Q = np.zeros((na, na))
    for i, (sigma, corr) in enumerate(
        (
            (inputs.gust_sigma_m_s2, inputs.gust_correlation_s),
            (inputs.course_sigma_m_s2, inputs.course_correlation_s),
        )
    ):
        drive, own, cols = _gauss_markov_blocks(loop, sigma, corr)
        sl = slice(k + 3 * i, k + 3 * i + 3)
        F[:k, sl] = drive
        F[sl, sl] = own
        for c in cols:
            M = np.zeros((na, 3))
            M[:k] = c[:k]
            M[sl] = c[k:]
            Q += M @ M.T
    G_nu = np.zeros((na, 6))
    G_nu[:k] = loop.G_nu[:k]
    noise_cov = np.diag(np.asarray(inputs.noise_sigma, float) ** 2)
    Q += G_nu @ noise_cov @ G_nu.T
    C = np.zeros((loop.C_z.shape[0], na))
    C[:, :k] = loop.C_z[:, :k]
    P = sla.solve_discrete_lyapunov(F, Q)
    P = 0.5 * (P + P.T)
    return Augmented(F, Q, C, G_nu, loop.C_nu, noise_cov, P)


def _sqrt_psd(S: np.ndarray) -> np.ndarray:
    """The symmetric square root R = V √W Vᵀ (R Rᵀ = S) of a covariance that may be singular:
    unique, so the draws ``R η`` are the same numbers whatever signs or basis of a repeated
    eigenvalue the LAPACK build returns (V √W alone is not: the same check gave another Monte
    Carlo, a minimum 1 % off, on another BLAS kernel)."""
    w, V = np.linalg.eigh(0.5 * (S + S.T))
    return (V * np.sqrt(np.clip(w, 0.0, None))) @ V.T


@dataclass(frozen=True)
class ProbableAnswer:
    """The probable answer at ``confidence``: per segment the probability its last sample before
    the waypoint is within ε_s, its dwell time (one period after the last sample of the segment
    whose error's ``confidence``-quantile is at or above ε_s; ∞ when the segment's last is), and
    the smallest ε_s it meets at that confidence; the same for all segments jointly."""

    confidence: float
    p_meet: np.ndarray  # (segments,)
    dwell_s: np.ndarray
    min_permissible_error_m: np.ndarray
    p_meet_all: float
    min_permissible_error_all_m: float
    error_std_m: float  # sqrt(trace) of the error's stationary covariance
    floor_m: float  # the confidence-quantile of the fluctuation alone: no timing holds a smaller ε_s
    method: str


@by_identity
def _standard_draws(draws: int, dims: int, seed: int):
    """The joint Monte Carlo's standard normals (draws, dims) and uniforms on [−1, 1] (draws, 3):
    the same numbers for every check with that many segments (the generator's stream)."""
    rng = np.random.default_rng(seed)
    normal = rng.standard_normal((draws, dims))
    return normal, rng.uniform(-1.0, 1.0, (draws, 3))


def joint_samples(aug: Augmented, key_samples, means, E_dbar, box_m_s2, draws: int = DRAWS, seed: int = SEED):
    """Draws of the measured errors at ``key_samples`` (sorted sample indices), (draws, n, p):
    means (n, p) + E_dbar (n, p, 3) d̄ + ξ, ξ from their exact joint Gaussian, d̄ uniform in the box."""
    ks = [int(k) for k in key_samples]
    n = len(ks)
    p = aug.C.shape[0]
    cov = np.zeros((n * p, n * p))
    S0 = aug.error_cov
    F_pows = {}
    for a in range(n):
        cov[a * p : (a + 1) * p, a * p : (a + 1) * p] = S0
        for b in range(a + 1, n):
            lag = ks[b] - ks[a]
            if lag <= 0:
                c = S0
            else:
                if lag not in F_pows:
                    F_pows[lag] = (np.linalg.matrix_power(aug.F, lag), np.linalg.matrix_power(aug.F, lag - 1))
                Fl, Fl1 = F_pows[lag]
                c = aug.C @ Fl @ aug.P @ aug.C.T + aug.C @ Fl1 @ aug.G_nu @ aug.noise_cov @ aug.C_nu.T
            cov[b * p : (b + 1) * p, a * p : (a + 1) * p] = c
            cov[a * p : (a + 1) * p, b * p : (b + 1) * p] = c.T
    normal, uniform = _standard_draws(draws, n * p, seed)
    xi = normal @ _sqrt_psd(cov).T
    dbar = uniform * np.asarray(box_m_s2, float)
    e = np.asarray(means, float)[None] + xi.reshape(draws, n, p)
    e = e + np.einsum("npi,di->dnp", np.asarray(E_dbar, float), dbar)
    return e


@by_identity
def _sample_draws(aug: Augmented, box_m_s2, draws: int = SAMPLE_DRAWS, seed: int = SEED):
    """Common draws of one sample's fluctuation ξ (draws, p) and of d̄ (draws, 3), once per
    augmented loop and box (every segment and every try of a lead-in draws the same)."""
    rng = np.random.default_rng(seed + 1)
    xi = rng.standard_normal((draws, aug.C.shape[0])) @ _sqrt_psd(aug.error_cov).T
    return xi, rng.uniform(-1.0, 1.0, (draws, 3)) * np.asarray(box_m_s2, float)


def _sample_errors(aug: Augmented, means, E_dbar, box_m_s2, chunk: int = 128):
    """Per chunk of samples (K, p): the draws of their errors, (chunk, draws, p), from the
    common draws of :func:`_sample_draws` (each sample's marginal)."""
    xi, dbar = _sample_draws(aug, tuple(float(v) for v in box_m_s2))
    means = np.asarray(means, float)
    E = np.asarray(E_dbar, float)
    K, p = means.shape
    for i in range(0, K, chunk):
        m, Ek = means[i : i + chunk], E[i : i + chunk]
        e = m[:, None, :] + xi[None]
        if np.any(dbar):
            e = e + (Ek.reshape(-1, 3) @ dbar.T).reshape(len(m), p, -1).transpose(0, 2, 1)
        yield i, e


def sample_quantiles(aug: Augmented, means, E_dbar, box_m_s2, confidence: float) -> np.ndarray:
    """The ``confidence``-quantile of ‖e_k‖ at each of the samples (K, p) given their means and
    constants' responses (each sample's marginal: ξ_k from the stationary covariance)."""
    out = np.empty(len(means))
    for i, e in _sample_errors(aug, means, E_dbar, box_m_s2):
        out[i : i + len(e)] = np.quantile(np.linalg.norm(e, axis=2), confidence, axis=1)
    return out


def _squared_norms(aug: Augmented, means, E_dbar, box_m_s2) -> np.ndarray:
    """‖m_k + ξ_d + E_k d̄_d‖² for every sample k and common draw d, (K, draws), expanded into
    products of small matrices — ‖m‖² + ‖ξ‖² + 2 m·ξ + 2 (E_kᵀ m)·d̄ + d̄ᵀ E_kᵀE_k d̄ + 2 ξ·E_k d̄ —
    so that the (K, draws, p) array of the errors is never formed."""
    xi, dbar = _sample_draws(aug, tuple(float(v) for v in box_m_s2))
    m = np.asarray(means, float)
    E = np.asarray(E_dbar, float)
    K, p = m.shape
    sq = np.einsum("kp,kp->k", m, m)[:, None] + np.einsum("dp,dp->d", xi, xi)[None] + 2.0 * (m @ xi.T)
    if np.any(dbar):
        dd = (dbar[:, :, None] * dbar[:, None, :]).reshape(len(dbar), 9)
        xd = (xi[:, :, None] * dbar[:, None, :]).reshape(len(dbar), p * 3)
        sq += 2.0 * (np.einsum("kpi,kp->ki", E, m) @ dbar.T)
        sq += np.einsum("kpi,kpj->kij", E, E).reshape(K, 9) @ dd.T
        sq += 2.0 * (E.reshape(K, p * 3) @ xd.T)
    return sq


def _quantile_at_or_above(aug: Augmented, means, E_dbar, box_m_s2, eps_s: float, confidence: float):
    """:func:`sample_quantiles` ≥ ε_s without the quantiles: of N draws sorted, the quantile
    (linear interpolation, numpy's default) lies between the ⌊(N−1)P⌋-th and the next, so the
    count of draws below ε_s decides it — the quantile computed only where ε_s falls between
    those two."""
    sq = _squared_norms(aug, means, E_dbar, box_m_s2)
    n = sq.shape[1]
    k = int(np.floor((n - 1) * confidence))
    below = np.count_nonzero(sq < eps_s * eps_s, axis=1)
    out = below <= k  # its k-th smallest is at or above ε_s
    tie = np.nonzero(below == k + 1)[0]  # ε_s between the k-th and the next: the interpolation decides
    if len(tie):
        out[tie] = (
            sample_quantiles(aug, np.asarray(means)[tie], np.asarray(E_dbar)[tie], box_m_s2, confidence)
            >= eps_s
        )
    return out


def above_at_confidence(
    aug: Augmented, means, E_dbar, box_m_s2, eps_s: float, confidence: float
) -> np.ndarray:
    """Whether the ``confidence``-quantile of ‖e_k‖ is at or above ε_s, per sample — the same
    answer as :func:`sample_quantiles` ≥ ε_s with its draws, computed only where the triangle
    inequality leaves it open: ‖m_k‖ + q(‖ξ‖) + r_k < ε_s is surely below, ‖m_k‖ − max ‖ξ‖ − r_k
    ≥ ε_s surely above (r_k = ‖E_k‖_F ‖box‖ bounds the constant's part)."""
    xi, _ = _sample_draws(aug, tuple(float(v) for v in box_m_s2))
    nx = np.linalg.norm(xi, axis=1)
    means = np.asarray(means, float)
    E = np.asarray(E_dbar, float)
    m = np.linalg.norm(means, axis=1)
    r = np.linalg.norm(E, axis=(1, 2)) * float(np.linalg.norm(box_m_s2))
    below = m + np.quantile(nx, confidence) + r < eps_s
    above = m - nx.max() - r >= eps_s
    out = above.copy()
    open_ = ~(below | above)
    if open_.any():
        out[open_] = _quantile_at_or_above(aug, means[open_], E[open_], box_m_s2, eps_s, confidence)
    return out


def probable_answer(
    aug: Augmented,
    segments: list,
    eps_s: float,
    box_m_s2,
    confidence: float = DEFAULT_CONFIDENCE,
) -> ProbableAnswer:
    """The probable answer from each segment's flown samples: ``segments`` a list of
    (times from the segment's start (K,), nominal errors (K, p), the constant's responses
    (K, p, 3), the segment's sample index of its first sample, period s)."""
    p = aug.C.shape[0]
    key, means, E = [], [], []
    dwell = np.zeros(len(segments))
    for j, (ts, e_nom, E_d, k0, h) in enumerate(segments):
        key.append(k0 + len(ts) - 1)
        means.append(e_nom[-1])
        E.append(E_d[-1])
        above = np.nonzero(above_at_confidence(aug, e_nom, E_d, box_m_s2, eps_s, confidence))[0]
        if len(above) and above[-1] == len(ts) - 1:
            dwell[j] = np.inf  # its last sample before the waypoint is not below ε_s at this confidence
        else:
            dwell[j] = 0.0 if len(above) == 0 else float(ts[above[-1]] + h)
    e = joint_samples(aug, key, np.array(means), np.array(E), box_m_s2)
    nrm = np.linalg.norm(e, axis=2)  # (draws, segments)
    inside = nrm < eps_s
    worst = nrm.max(axis=1)
    return ProbableAnswer(
        float(confidence),
        inside.mean(axis=0),
        dwell,
        np.quantile(nrm, confidence, axis=0),
        float(np.all(inside, axis=1).mean()),
        float(np.quantile(worst, confidence)),
        float(np.sqrt(max(np.trace(aug.error_cov), 0.0))),
        float(sample_quantiles(aug, np.zeros((1, p)), np.zeros((1, p, 3)), (0.0, 0.0, 0.0), confidence)[0]),
        f"Monte Carlo of the linear sampled loop's exact joint distribution ({DRAWS} draws)",
    )
