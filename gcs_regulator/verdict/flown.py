"""The loop as flown's verdict (docs/theory.md §7f): the dwell times of ``fly``'s sampled, delayed
loop over the box of constant disturbances, and the worst cases the gusts, the drift and the
estimate's noise add to its error — from the exact period map of :mod:`gcs_regulator.verdict.period_map`.
The error bounded is the one ``fly`` logs and ``replay`` judges, e_k = C x^m_k − Q w(t_k).
Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..theory.design import Design
from ..theory.disturbance import box_vertices
from ..errors import InputError
from ..theory.exosystem import flow
from .memo import by_identity
from .hybrid import hybrid_flight, segment_samples
from .period_map import SampledLoop, propagate, sampled_loop, with_reference

#: the kernels' tails are summed until they fall below this fraction of their sum
KERNEL_TOL = 1e-9
#: the longest a kernel is summed (periods) — a loop this slow to forget is not one to fly
KERNEL_MAX_PERIODS = 200_000


@dataclass(frozen=True)
class Kernels:
    """The worst-case peaks of the measured error per output axis (x, y, z, ψ) in the loop's
    steady state: ``gust_m`` from gusts |δ_i(t)| ≤ g_i, ``noise_bounded_m`` from per-sample
    estimate noise |ν_i| ≤ n_i, ``noise_std_m`` the stationary standard deviation of the
    error norm for white noise of σ_i = n_i (the square root of its covariance's trace), and
    ``drift_m`` from a disturbance drifting at |δ_i′(t)| ≤ r_i (∞ where the loop does not
    reject a constant)."""

    gust_m: np.ndarray  # (p,)
    noise_bounded_m: np.ndarray  # (p,)
    noise_std_m: float
    drift_m: np.ndarray | None = None  # (p,); None: zeros
    #: the sums reached :data:`KERNEL_MAX_PERIODS` before their tails fell below :data:`KERNEL_TOL`:
    #: partial sums (the loop forgets too slowly), which the check says
    truncated: bool = False

    @property
    def drift_norm_m(self) -> float:
        """The norm of the drift's per-axis peaks (a bound on its Euclidean peak)."""
        return 0.0 if self.drift_m is None else float(np.linalg.norm(self.drift_m))

    @property
    def gust_norm_m(self) -> float:
        """The norm of the per-axis peaks: a bound on the Euclidean peak (exact per axis)."""
        return float(np.linalg.norm(self.gust_m))


@by_identity
def kernels(loop: SampledLoop, gust_m_s2, noise, drift_m_s3=(0.0, 0.0, 0.0)) -> Kernels:
    """The gust, drift and noise kernels' L1 sums and the noise's stationary covariance.

    The gust's effect on e_k is Σ_{ℓ ≥ 0} Σ_s C_z F^ℓ G_s δ_{k−1−ℓ, s}; its sup over
    |δ_i| ≤ g_i along output axis a is Σ_i g_i Σ_{ℓ,s} |(C_z F^ℓ G_s)_{a i}|, reached by the
    bang-bang gust δ = g sign(…): exact per axis at the samples, for gusts constant over each of
    the period's ``substeps`` parts (the limit of a continuous gust as they shrink); the norm of
    the per-axis peaks bounds the Euclidean peak (within √p of it).  The noise the same way,
    ``noise`` = (n_x, n_y, n_z, n_vx, n_vy, n_vz), plus its direct term C ν_k.  The stochastic
    form solves P = F P Fᵀ + G_ν Σ G_νᵀ (Σ = diag n²) and gives sqrt(tr(C_z P C_zᵀ + C Σ Cᵀ)).

    The drift: with the gust kernel h_n in order of age n (n = ℓ·substeps + substeps − 1 − s)
    and δ_n = δ_far + Σ_{m ≥ n} Δ_m (Δ_m the change over one part, |Δ_m,i| ≤ r_i h/substeps),
    e = δ_far Σ_n h_n + Σ_m Δ_m S_m with S_m = Σ_{n ≤ m} h_n; a loop that rejects constants has
    Σ_n h_n = 0, so the sup along axis a is (h/substeps) Σ_i r_i Σ_m |S_m,ai|, reached by the
    drift whose changes are r sign(S_m) — exact per axis like the gust's; a loop that does not
    reject them (no internal model) holds no drift (∞).
    """
    g = np.asarray(gust_m_s2, float)
    nv = np.asarray(noise, float)
    k = loop.dbar_start  # the kernels act on the loop's own states (d̄ is not excited)
    F = loop.F_loop
    C_z = loop.C_z[:, :k]
    Gg = np.concatenate(list(loop.gust), axis=1)[:k]  # (nz, 3 substeps), column s*3 + i
    wg = np.tile(g, loop.substeps)
    Gn = loop.G_nu[:k]
    G = np.hstack([Gg, Gn])
    wts = np.concatenate([wg, nv])
    ng = Gg.shape[1]
    p = C_z.shape[0]
    # C F^ℓ for a block of CHUNK ℓ at a time: rows [C; C F; …; C F^{CHUNK−1}], then × F^CHUNK
    chunk = 64
    rows = [C_z]
    for _ in range(chunk - 1):
        rows.append(rows[-1] @ F)
    Y = np.vstack(rows)  # (chunk p, nz)
    F_chunk = np.linalg.matrix_power(F, chunk)
    acc_g, acc_n = np.zeros(p), np.abs(loop.C_nu) @ nv
    r = np.asarray(drift_m_s3, float)
    acc_d, carry, s_max, acc_u = np.zeros(p), np.zeros((p, 3)), 0.0, 0.0
    truncated = False
    ss, part = loop.substeps, loop.period_s / loop.substeps
    for _ in range(KERNEL_MAX_PERIODS // chunk):
        YG = Y @ G
        a = np.abs(YG) * wts  # (chunk p, ng + 6)
        dg = a[:, :ng].sum(axis=1).reshape(chunk, p).sum(axis=0)
        dn = a[:, ng:].sum(axis=1).reshape(chunk, p).sum(axis=0)
        du = float(np.abs(YG[:, :ng]).sum())  # the gust kernel unweighted: has it died out?
        acc_g, acc_n, acc_u = acc_g + dg, acc_n + dn, acc_u + du
        dd = np.zeros(p)
        if np.any(r > 0):  # the step response S_m, in order of age: newest part first
            hn = YG[:, :ng].reshape(chunk, p, ss, 3)[:, :, ::-1, :].transpose(0, 2, 1, 3).reshape(-1, p, 3)
            S = carry + np.cumsum(hn, axis=0)
            carry, s_max = S[-1], max(s_max, float(np.abs(S).max()))
            dd = (np.abs(S) * r).sum(axis=(0, 2)) * part
            acc_d = acc_d + dd
        tol = KERNEL_TOL
        if np.all(dg <= tol * acc_g) and np.all(dn <= tol * acc_n) and du <= tol * acc_u:
            held = (np.abs(carry) > 1e-6 * s_max) & (r > 0)  # a constant the loop does not reject
            if held.any():
                acc_d = np.where(held.any(axis=1), np.inf, acc_d)  # it holds no drift
                break
            if np.all(dd <= tol * acc_d):
                break
        Y = Y @ F_chunk
    else:
        truncated = True
    Sig = np.diag(nv**2)
    Pz = sla.solve_discrete_lyapunov(F, Gn @ Sig @ Gn.T)
    cov_e = C_z @ Pz @ C_z.T + loop.C_nu @ Sig @ loop.C_nu.T
    return Kernels(acc_g, acc_n, float(np.sqrt(max(np.trace(cov_e), 0.0))), acc_d, truncated)


@dataclass(frozen=True)
class SampledDwell:
    """Per segment: the dwell times of the loop as flown (s from the segment's start, ∞ when it
    never settles), and the smallest ε_s it can hold within the segment's time (m): the worst
    case at the segment's last sample, whatever ε_s is asked."""

    nominal_s: np.ndarray
    robust_s: np.ndarray
    min_permissible_error_m: np.ndarray
    gust_peak_m: float  # the gust's worst-case error (norm of the per-axis peaks)
    noise_floor_m: float  # the estimate noise's, as the verdict counts it
    noise_model: str  # "stochastic (k sigma)" or "worst case"
    steady_error_m: np.ndarray  # the nominal error the loop settles to along each segment's cubic
    drift_peak_m: float = 0.0  # the drift's worst-case error (norm of the per-axis peaks)
    kernels_truncated: bool = False  # the worst cases are partial sums (:attr:`Kernels.truncated`)


#: a segment is followed this much longer than the continuous bound says it settles (factor, s)
HORIZON_FACTOR, HORIZON_PAD_S = 1.5, 2.0
#: a segment's continuation that has not settled is followed this many times twice as long
HORIZON_DOUBLINGS = 2


def sampled_dwell_times(
    loop: SampledLoop,
    design: Design,
    exo,
    x_start,
    eps_s: float,
    box_m_s2=(0.0, 0.0, 0.0),
    gust_m_s2=(0.0, 0.0, 0.0),
    noise=(0.0,) * 6,
    noise_sigma: float | None = 3.0,
    guide_s=None,
    drift_m_s3=(0.0, 0.0, 0.0),
    settled_s: float | None = None,
    flight=None,
) -> SampledDwell:
    """The dwell times of the loop as flown, from ``x_start`` through the hybrid exosystem ``exo``.

    The loop flies the hybrid reference (``fly`` looks τ ahead, so it sees a jump τ early) up to
    the sample that first sees the next segment; from there each segment's own cubic is followed
    on (as the continuous check follows e^{A1 t} ε0) for ``guide_s`` (the continuous bound) ×
    1.5 + 2 s, up to twice twice as long while it has not settled (∞ then).  Unlike the
    continuous loop's, the sampled loop's steady error along a cubic is not zero: it grows with
    the cubic's derivatives, which is why the continuation is followed only this far.  The error at sample k over the box is
    max over its vertices of ‖e_nom,k + E_k d̄‖ (affine in d̄: exact), plus the gust's, the
    drift's and the noise's worst cases (a bound: the triangle inequality); the dwell time is the last sample at
    or above ε_s plus one period (the error is below ε_s at every sample after it).
    ``noise_sigma`` k: the floor is k σ of the stochastic form; None: the bounded worst case.
    ``settled_s``: the start is a hover the observer has had this long to converge in
    (:func:`hybrid_flight`); None: d̂ starts at 0 with the whole box unknown.  ``flight``: that
    hybrid flight when it is at hand.
    """
    # long: per segment its continuation and the verdict's numbers: one pass
    h, tau = loop.period_s, loop.delay_s
    jumps = np.asarray(exo.t_jumps_s, float)
    n_seg = len(jumps) - 1
    nz = loop.n_z
    Q = design.Q
    Z, K_main, P = flight if flight is not None else hybrid_flight(loop, design, exo, x_start, settled_s)
    verts = box_vertices(box_m_s2)
    if any(np.concatenate([np.ravel(gust_m_s2), np.ravel(noise), np.ravel(drift_m_s3)]) > 0):
        kern = kernels(loop, gust_m_s2, noise, drift_m_s3)
    else:
        kern = Kernels(np.zeros(design.plant.C.shape[0]), np.zeros(design.plant.C.shape[0]), 0.0)
    floor = (
        float(noise_sigma * kern.noise_std_m) if noise_sigma else float(np.linalg.norm(kern.noise_bounded_m))
    )
    gust, drift = kern.gust_norm_m, kern.drift_norm_m
    varying = gust + drift + floor  # what the time-varying disturbance and the noise add at every sample
    nominal, robust, min_eps, steady = (np.zeros(n_seg) for _ in range(4))
    guide = np.zeros(n_seg) if guide_s is None else np.asarray(guide_s, float)
    for j in range(n_seg):
        tj, tj1 = jumps[j], jumps[j + 1]
        w0 = exo.w0[j]
        k0 = int(np.ceil(tj / h - 1e-9))  # the first sample of the segment
        k1 = min(max(int(np.ceil((tj1 - tau) / h - 1e-9)), k0), K_main)  # the first to see the next jump
        T = tj1 - tj
        g = guide[j] if np.isfinite(guide[j]) else T
        H = max(T, g) * HORIZON_FACTOR + HORIZON_PAD_S
        for attempt in range(HORIZON_DOUBLINGS + 1):
            K_ext = max(int(np.ceil((tj + H) / h)) + 1 - k1, 1)
            w_ahead = flow(w0, k1 * h + tau - tj)
            Z_ext = propagate(P, with_reference(Z[k1], w_ahead), K_ext)[:, :nz]
            Zs = np.concatenate([Z[k0:k1], Z_ext[:-1]])
            ts = np.arange(k0, k0 + len(Zs)) * h
            ws = flow(np.broadcast_to(w0, (len(ts), w0.size)), ts - tj)
            Y = loop.C_z @ Zs  # (K, p, 4)
            e_nom = Y[:, :, 0] - ws @ Q.T
            ev = e_nom[:, :, None] + Y[:, :, 1:] @ verts.T  # (K, p, vertices)
            worst = np.sqrt(np.max(np.sum(ev * ev, axis=1), axis=1)) + varying
            settled = worst[-1] < eps_s
            if settled or varying >= eps_s:
                break
            H = 2 * H
        nrm = np.linalg.norm(e_nom, axis=1)
        inside = ts < tj1 - 1e-12  # the samples the vehicle flies of this segment
        last_in = int(np.count_nonzero(inside)) - 1
        # the settle test and the minimum from the segment's own samples: its continuation past
        # the waypoint, which is never flown, only extends a dwell time that is longer than it
        nominal[j] = _in_segment(nrm, ts, tj, h, eps_s, last_in, bool(nrm[-1] < eps_s))  # ∞: never settles
        robust[j] = _in_segment(worst, ts, tj, h, eps_s, last_in, settled)
        min_eps[j] = float(worst[last_in]) if last_in >= 0 else float(worst[0])
        steady[j] = float(nrm[-1])
    noise_model = f"stochastic ({noise_sigma:g} sigma)" if noise_sigma else "worst case (bounded noise)"
    return SampledDwell(nominal, robust, min_eps, gust, floor, noise_model, steady, drift, kern.truncated)


def _in_segment(err, ts, t0: float, h: float, eps_s: float, last_in: int, settled: bool = True) -> float:
    """The dwell time from the segment's own samples (up to ``last_in``) when it settles within
    them; else from its continuation past the waypoint (longer than the segment: it misses), ∞
    when that never settled either."""
    if last_in >= 0 and err[last_in] < eps_s:
        return _last_above(err[: last_in + 1], ts[: last_in + 1], t0, h, eps_s)
    return _last_above(err, ts, t0, h, eps_s) if settled else np.inf


def _last_above(err: np.ndarray, ts: np.ndarray, t0: float, h: float, eps_s: float) -> float:
    """One period after the last sample at or above ε_s, from ``t0`` (0 when none is)."""
    above = np.nonzero(err >= eps_s)[0]
    return 0.0 if len(above) == 0 else float(ts[above[-1]] + h - t0)


@dataclass(frozen=True)
class LoopAsFlown:
    """What the loop as flown (:mod:`gcs_regulator.verdict.flown`) was computed for, and its floors."""

    loop_rate_hz: float
    loop_delay_s: float
    gust_m_s2: tuple[float, float, float]
    position_noise_m: tuple[float, float, float]
    velocity_noise_m_s: tuple[float, float, float]
    gust_peak_m: float  # the worst-case error the gusts alone cause (L1 of the loop's kernel)
    noise_floor_m: float  # the estimate's noise floor (k sigma, or the bounded worst case)
    noise_model: str
    spectral_radius: float  # of the period map (< 1: the sampled, delayed loop is stable)
    drift_m_s3: tuple[float, float, float] = (0.0, 0.0, 0.0)
    drift_peak_m: float = 0.0  # the worst-case error the drift alone causes
    #: the gust, drift and noise sums stopped at their period limit: partial, not the worst case
    kernels_truncated: bool = False
    #: the start is a hover the observer has converged in for this long (s); None: d̂ starts at 0
    settled_s: float | None = None

    @property
    def disturbance_peak_m(self) -> float:
        """The time-varying disturbance's worst-case error: the gusts' plus the drift's."""
        return self.gust_peak_m + self.drift_peak_m


def gust_of(mission, override=None) -> tuple[float, float, float]:
    """The gust bounds a verdict is for (m/s²): ``override``, else the mission's
    ``[design] gust_m_s2``, else its vehicle's."""
    g = override if override is not None else mission.design.gust_m_s2
    return tuple(float(v) for v in (g if g is not None else mission.vehicle.gust_m_s2))


def drift_of(mission, override=None) -> tuple[float, float, float]:
    """The drift bounds a verdict is for (m/s³): ``override``, else the vehicle's."""
    return tuple(float(v) for v in (override if override is not None else mission.vehicle.drift_m_s3))


def bounds_given(mission, gust_m_s2=None, drift_m_s3=None) -> bool:
    """Whether the gusts or the drift are given as bounds for this check (``--gust``, ``--drift``,
    ``[design] gust_m_s2``) rather than taken from the vehicle: then its processes do not describe them."""
    return gust_m_s2 is not None or drift_m_s3 is not None or mission.design.gust_m_s2 is not None


def as_flown(
    mission,
    design: Design,
    dm,
    exo,
    x_start,
    box,
    gust_m_s2,
    rate_hz,
    noise_sigma,
    guide_s,
    drift_m_s3=None,
    settled_s: float | None = None,
    confidence: float | None = None,
):
    """The loop as flown (:mod:`gcs_regulator.verdict.flown`): its worst-case dwell times, what it
    was computed for, and its probable answer at ``confidence`` (None: not asked, or the vehicle
    states no stochastic model of the variation it bounds) — or (None, None, None) without a rate."""
    from .probable import StochasticInputs, augmented, probable_answer

    eps_s = mission.permissible_error_m
    veh = mission.vehicle
    gust = gust_of(mission, gust_m_s2)
    drift = drift_of(mission, drift_m_s3)
    noise = tuple(veh.position_noise_m) + tuple(veh.velocity_noise_m_s)
    if rate_hz is None:
        return None, None, None
    loop = sampled_loop(
        design,
        dm,
        rate_hz,
        veh.loop_delay_s,
        mission.design.velocity_bias_bandwidth_rad_s if dm else None,
    )
    if loop.spectral_radius >= 1.0:
        raise InputError(
            f"{mission.source}: the loop as flown at {rate_hz:g} Hz with a {veh.loop_delay_s * 1e3:g} ms delay is unstable "
            f"(spectral radius {loop.spectral_radius:.4f}): fly it faster"
        )
    flight = hybrid_flight(loop, design, exo, x_start, settled_s)
    sampled = sampled_dwell_times(
        loop,
        design,
        exo,
        x_start,
        eps_s,
        box,
        gust,
        noise,
        noise_sigma,
        guide_s=guide_s,
        drift_m_s3=drift,
        settled_s=settled_s,
        flight=flight,
    )
    probable = None
    if (
        confidence is not None
        and veh.states_stochastic_model
        and not bounds_given(mission, gust_m_s2, drift_m_s3)
    ):
        aug = augmented(loop, StochasticInputs.of_vehicle(veh))
        samples = segment_samples(loop, design, exo, flight[0], flight[2])
        probable = probable_answer(aug, samples, eps_s, box, confidence)
    flown_info = LoopAsFlown(
        loop_rate_hz=float(rate_hz),
        loop_delay_s=loop.delay_s,
        gust_m_s2=tuple(float(v) for v in gust),
        position_noise_m=tuple(veh.position_noise_m),
        velocity_noise_m_s=tuple(veh.velocity_noise_m_s),
        gust_peak_m=sampled.gust_peak_m,
        noise_floor_m=sampled.noise_floor_m,
        noise_model=sampled.noise_model,
        spectral_radius=loop.spectral_radius,
        drift_m_s3=drift,
        drift_peak_m=sampled.drift_peak_m,
        kernels_truncated=sampled.kernels_truncated,
        settled_s=settled_s,
    )
    return sampled, flown_info, probable
