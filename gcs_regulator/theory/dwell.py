"""Dwell time of a jump (section 3.2.1): how long until ‖C e^{A1 t} ε0‖ stays ≤ ε_s.

Three answers, never confused:

* ``paper`` — eq. (37) in the form that reproduces Table 1, τ = ln(‖C ε0‖/ε_s)/α + 1.  It
  rests on ‖e^{A1 t}‖ ≤ e^{−αt}, false for non-normal A1: a heuristic, not a guarantee.
* ``bound`` — the modal triangle-inequality bound, basis-free.  With A1 = V Λ V⁻¹ (A1
  diagonalisable) and P_λ = Σ_{λ_i = λ} v_i w_iᵀ the spectral projector of each *distinct*
  eigenvalue λ (unique, whatever eigenbasis LAPACK picks for a repeated eigenvalue),
  ``C e^{A1 t} ε0 = Σ_λ C P_λ ε0 e^{λ t}``, so
  ``‖ε(t)‖ ≤ b(t) = Σ_λ ‖C P_λ ε0‖ e^{Re λ t}``.  b is strictly decreasing (every
  Re λ < 0), so its ε_s-crossing is unique and after it the true error can never return
  above ε_s: a rigorous upper bound on the dwell time.  (Summing per eigenvector instead,
  Σ_i ‖C v_i‖ |w_iᵀ ε0| e^{Re λ_i t}, depends on the basis chosen inside an eigenspace: the
  paper's segment 1 bound moved by 0.2 s over re-mixed bases.)
* ``exact`` — the last t at which ‖ε(t)‖ ≥ ε_s, found on a dense grid over [0, bound]
  (the answer cannot lie later) and refined with safeguarded Newton steps on that bracket.

All functions are vectorised over many initial errors (rows of ``eps0``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ..errors import DesignError


@dataclass(frozen=True)
class Modes:
    """Modal form of the closed loop: ε(t) = Σ_i cv[:, i] (W ε0)_i e^{λ_i t}."""

    lam: np.ndarray  # (n,) eigenvalues of A1
    cv: np.ndarray  # (p, n) C v_i
    W: np.ndarray  # (n, n) left eigenvectors (rows), V⁻¹
    V: np.ndarray  # (n, n) right eigenvectors (columns)
    #: (n, c) one-hot: which distinct eigenvalue (cluster) each mode belongs to
    groups: np.ndarray
    group_re: np.ndarray  # (c,) the real part of each distinct eigenvalue (the largest in its cluster)

    @classmethod
    def of(cls, A1: np.ndarray, C: np.ndarray, rel_tol: float = 1e-7) -> "Modes":
        lam, V = np.linalg.eig(A1)
        if np.linalg.cond(V) > 1e12:
            raise DesignError(
                "A - B K is not diagonalisable (defective eigenvalues); the modal bound needs distinct modes"
            )
        W = np.linalg.inv(V)
        cv = C @ V
        groups = distinct_eigenvalues(lam, rel_tol)
        group_re = np.array([np.max(lam.real[groups[:, c] > 0]) for c in range(groups.shape[1])])
        return cls(lam, cv, W, V, groups, group_re)

    def amplitudes(self, eps0) -> np.ndarray:
        """‖C P_λ ε0‖ per distinct eigenvalue λ, shape (..., c): basis-free."""
        c = np.asarray(eps0) @ self.W.T  # (..., n)
        y = np.einsum("pn,...n,nc->...cp", self.cv, c, self.groups)
        return np.linalg.norm(y, axis=-1)

    @property
    def alpha(self) -> float:
        return float(-np.max(self.lam.real))

    def error(self, t, eps0) -> np.ndarray:
        """‖C e^{A1 t} ε0‖ for times ``t`` (T,) and errors ``eps0`` (..., n) → (..., T)."""
        c = np.asarray(eps0) @ self.W.T  # (..., n)
        e = np.exp(np.multiply.outer(np.asarray(t, float), self.lam))  # (T, n)
        y = np.einsum("pn,...n,tn->...tp", self.cv, c, e)
        return np.linalg.norm(y.real, axis=-1)

    def response(self, t) -> np.ndarray:
        """C e^{A1 t} for times ``t`` (T,) as a real array (T, p, n)."""
        e = np.exp(np.multiply.outer(np.asarray(t, float), self.lam))  # (T, n)
        return np.einsum("pn,tn,nk->tpk", self.cv, e, self.W).real

    def error_at(self, t, eps0) -> np.ndarray:
        """‖C e^{A1 t_i} ε0_i‖ for paired times (N,) and errors (N, n)."""
        c = np.asarray(eps0) @ self.W.T  # (N, n)
        e = np.exp(np.multiply.outer(np.asarray(t, float), self.lam))  # (N, n)
        y = (c * e) @ self.cv.T
        return np.linalg.norm(y.real, axis=-1)

    def error_and_rate(self, t, eps0, offset=None) -> tuple[np.ndarray, np.ndarray]:
        """‖ε‖ and d‖ε‖/dt at paired times (N,) and errors (N, n); ε = C e^{A1 t} ε0 + offset."""
        c = np.asarray(eps0) @ self.W.T
        e = c * np.exp(np.multiply.outer(np.asarray(t, float), self.lam))
        y = (e @ self.cv.T).real
        if offset is not None:
            y = y + offset
        yd = ((e * self.lam) @ self.cv.T).real
        nrm = np.linalg.norm(y, axis=-1)
        return nrm, np.sum(y * yd, axis=-1) / np.maximum(nrm, 1e-300)

    def bound(self, t, eps0) -> np.ndarray:
        """The modal bound b(t) = Σ_λ ‖C P_λ ε0‖ e^{Re λ t} ≥ ‖ε(t)‖, shape (..., T)."""
        a = self.amplitudes(eps0)  # (..., c)
        e = np.exp(np.multiply.outer(np.asarray(t, float), self.group_re))  # (T, c)
        return a @ e.T


def distinct_eigenvalues(lam: np.ndarray, rel_tol: float = 1e-7) -> np.ndarray:
    """(n, c) one-hot clusters of eigenvalues equal to ``rel_tol`` (relative to max(1, |λ|)):
    one per distinct eigenvalue — a repeated one comes out of LAPACK split by rounding."""
    n = len(lam)
    label = -np.ones(n, int)
    c = 0
    for i in range(n):
        if label[i] >= 0:
            continue
        close = np.abs(lam - lam[i]) <= rel_tol * max(1.0, abs(lam[i]))
        label[close & (label < 0)] = c
        c += 1
    out = np.zeros((n, c))
    out[np.arange(n), label] = 1.0
    return out


def paper_dwell_time(error_norm, eps_s: float, alpha: float = 1.0):
    """τ_D = ln(‖C ε0‖/ε_s)/α + 1 (eq. (37) as Table 1 uses it); 0 when already within ε_s."""
    error_norm = np.asarray(error_norm, float)
    with np.errstate(divide="ignore"):
        tau = np.log(error_norm / eps_s) / alpha + 1.0
    return np.where(error_norm <= eps_s, 0.0, tau)


def bound_dwell_time(modes: Modes, eps0, eps_s, iterations: int = 30) -> np.ndarray:
    """Unique crossing of the modal bound with ε_s (a scalar or one per row); 0 where b(0) ≤ ε_s.

    log b(t) is convex (a log-sum-exp of affine functions of t) and decreasing, so Newton's
    method on log b(t) − log ε_s started at t = 0 climbs monotonically to the root.
    """
    eps0 = np.atleast_2d(np.asarray(eps0, float))
    a = modes.amplitudes(eps0)  # (N, c)
    sig = modes.group_re
    t = np.zeros(len(eps0))
    eps_s = np.broadcast_to(np.asarray(eps_s, float), t.shape)
    total = np.sum(a, axis=1)
    active = total > eps_s
    for _ in range(iterations):
        terms = a * np.exp(t[:, None] * sig)
        b = np.sum(terms, axis=1)
        g = np.log(np.maximum(b, 1e-300) / eps_s)
        dg = np.sum(terms * sig, axis=1) / np.maximum(b, 1e-300)
        step = np.where(active, g / np.where(active, dg, -1.0), 0.0)  # (an inactive row may have dg = 0)
        t = t - step
        if np.all(np.abs(step) <= 1e-13 * np.maximum(1.0, t)):
            break
    return np.where(active, t, 0.0)


@dataclass(frozen=True)
class DwellResult:
    """Dwell times (s) of one or many jumps; arrays over the rows of ε0."""

    output_error_norm: np.ndarray  # ‖C ε0‖
    state_error_norm: np.ndarray  # ‖ε0‖
    paper_s: np.ndarray  # eq. (37) with the given α
    bound_s: np.ndarray  # modal bound
    exact_s: np.ndarray  # last time ‖ε‖ ≥ ε_s
    peak_error_m: np.ndarray  # max ‖ε(t)‖ over t ≥ 0


def dwell_times(
    modes: Modes,
    C: np.ndarray,
    eps0,
    eps_s: float,
    alpha_paper: float | None = None,
    grid_step_s: float = 0.05,
    offset=None,
) -> DwellResult:
    """Paper, bound and exact dwell times for each row of ``eps0`` (state errors, n).

    The exact time is bracketed on a grid over [0, bound] (step ≤ 0.5/|λ|max, so a mode
    cannot rise and fall between two points unseen) and refined by safeguarded Newton steps
    (:func:`_refine_crossing`) to about 1e-12 s.

    ``offset`` (rows, p), when given, is a constant added to the output error,
    ε(t) = C e^{A1 t} ε0 + c (the steady error of a regulator without an internal model of
    a constant disturbance).  ‖ε‖ ≤ b(t) + ‖c‖, so the bound is the crossing of b with
    ε_s − ‖c‖; a row with ‖c‖ ≥ ε_s never settles: its bound and exact times are ∞.
    """
    eps0 = np.atleast_2d(np.asarray(eps0, float))
    alpha = modes.alpha if alpha_paper is None else alpha_paper
    out_norm = np.linalg.norm(eps0 @ C.T, axis=1)
    if offset is not None:
        offset = np.broadcast_to(np.asarray(offset, float), (len(eps0), C.shape[0]))
        c_norm = np.linalg.norm(offset, axis=1)
        never = c_norm >= eps_s
        tb = bound_dwell_time(modes, eps0, np.where(never, eps_s, eps_s - c_norm))
        tb = np.where(never, 0.0, tb)
    else:
        never = np.zeros(len(eps0), bool)
        tb = bound_dwell_time(modes, eps0, eps_s)
    t_end = float(np.max(tb)) if len(tb) else 0.0
    step = min(grid_step_s, 0.5 / max(float(np.max(np.abs(modes.lam))), 1e-9))
    grid = np.linspace(0.0, t_end, max(int(np.ceil(t_end / step)) + 1, 2))
    G = modes.response(grid)  # (T, p, n)
    T, p, n = G.shape
    exact = np.zeros(len(eps0))
    peak = np.zeros(len(eps0))
    for lo in range(0, len(eps0), 2048):
        blk = eps0[lo : lo + 2048]
        off = None if offset is None else offset[lo : lo + 2048]
        y = (G.reshape(T * p, n) @ blk.T).reshape(T, p, -1)
        if off is not None:
            y = y + off.T[None, :, :]
        err = np.sqrt(np.einsum("tpb,tpb->bt", y, y))  # (b, T)
        peak[lo : lo + 2048] = np.max(err, axis=1)
        above = err >= eps_s
        has = above.any(axis=1)
        k = np.where(has, T - 1 - np.argmax(above[:, ::-1], axis=1), 0)
        a = grid[k]
        b = grid[np.minimum(k + 1, T - 1)]
        tbb = tb[lo : lo + 2048]
        # start at the linear interpolation of the bracket, then safeguarded Newton steps
        ea, eb = err[np.arange(len(blk)), k], err[np.arange(len(blk)), np.minimum(k + 1, T - 1)]
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t = np.clip(a + (ea - eps_s) / (ea - eb) * (b - a), a, b)
        t = np.where(np.isfinite(t), t, 0.5 * (a + b))
        t = _refine_crossing(modes, blk, eps_s, t, a, b, offset=off)
        res = np.where(k == T - 1, tbb, t)
        exact[lo : lo + 2048] = np.where(has & (tbb > 0), res, 0.0)
    exact = np.where(never, np.inf, exact)
    tb = np.where(never, np.inf, tb)
    return DwellResult(
        out_norm, np.linalg.norm(eps0, axis=1), paper_dwell_time(out_norm, eps_s, alpha), tb, exact, peak
    )


def _refine_crossing(
    modes: Modes,
    eps0: np.ndarray,
    eps_s: float,
    t: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    tol_s: float = 1e-13,
    max_iter: int = 60,
    offset=None,
) -> np.ndarray:
    """The crossing ‖ε(t)‖ = ε_s inside brackets [a, b] with ‖ε(a)‖ ≥ ε_s > ‖ε(b)‖.

    Safeguarded Newton: a Newton step is taken when it stays inside the bracket (the ends
    included: at the root the step is zero and lands on ``a``), a bisection otherwise; the
    bracket shrinks on every evaluation.  Quadratic convergence near the root; it stops when
    every step (or bracket) is below ``tol_s`` (relative to max(1, t)).
    """
    for _ in range(max_iter):
        e, de = modes.error_and_rate(t, eps0, offset)
        up = e >= eps_s
        a = np.where(up, t, a)
        b = np.where(up, b, t)
        with np.errstate(divide="ignore", invalid="ignore"):
            newton = t - (e - eps_s) / de
        scale = np.maximum(1.0, np.abs(t))
        converged = np.abs(newton - t) <= tol_s * scale  # at the root, even a hair outside [a, b]
        inside = np.isfinite(newton) & (((newton >= a) & (newton <= b)) | converged)
        t_new = np.where(inside, newton, 0.5 * (a + b))
        done = converged | (b - a <= tol_s * scale)
        t = t_new
        if np.all(done):
            break
    return t


def max_initial_error(
    modes: Modes, C: np.ndarray, direction, eps_s: float, available_s: float, alpha_paper: float
) -> tuple[float, float]:
    """Largest ‖C ε0‖ along ``direction`` for which the dwell time still fits ``available_s``.

    Paper: τ = ln(s/ε_s)/α + 1 ≤ T  ⇔  s ≤ ε_s e^{α (T − 1)}.
    Exact: ε scales linearly with s, so with d = ε0/‖C ε0‖ the exact dwell ≤ T iff
    ``s · sup_{t ≥ T} ‖C e^{A1 t} d‖ ≤ ε_s``; the sup lies before the bound time of d.
    """
    d = np.asarray(direction, float)
    d = d / np.linalg.norm(C @ d)
    paper = eps_s * float(np.exp(alpha_paper * (available_s - 1.0)))
    # beyond t_far the bound of d is below 1e-12 of its start; sup over [T, t_far] densely
    t_far = (
        available_s
        + float(bound_dwell_time(modes, d, 1e-12 * max(1.0, float(modes.bound(np.array([0.0]), d)[0])))[0])
        + 1.0
    )
    grid = np.linspace(available_s, t_far, 4000)
    sup = _sup_on(lambda t: modes.error(t, d), grid)
    return paper, (eps_s / sup if sup > 0 else float("inf"))


def _sup_on(f, grid: np.ndarray, iterations: int = 80) -> float:
    """sup of a smooth ``f`` over [grid[0], grid[-1]]: its grid's local maxima refined by golden
    section within their neighbouring grid points (all at once), and the ends — a true maximum,
    not the best grid point (which understates it, and so overstates the admissible error)."""
    v = np.asarray(f(grid), float)
    best = float(max(v[0], v[-1]))
    i = np.nonzero((v[1:-1] >= v[:-2]) & (v[1:-1] >= v[2:]))[0] + 1
    if i.size == 0:
        return max(best, float(v.max()))
    lo, hi = grid[i - 1].astype(float), grid[i + 1].astype(float)
    g = (np.sqrt(5.0) - 1.0) / 2.0
    a, b = hi - g * (hi - lo), lo + g * (hi - lo)
    fa, fb = f(a), f(b)
    for _ in range(iterations):
        left = fa >= fb  # the maximum is in [lo, b]
        hi = np.where(left, b, hi)
        lo = np.where(left, lo, a)
        a_new = np.where(left, hi - g * (hi - lo), b)
        b_new = np.where(left, a, lo + g * (hi - lo))
        a, b = a_new, b_new
        fa, fb = f(a), f(b)
    return max(best, float(np.max(np.maximum(fa, fb))), float(v.max()))
