"""The autopilot's attitude loop of one axis, fitted from a log (docs/theory.md §7b): the
``attitude`` plant's inner loop ω̇ = k_r (k_a (θ_sp(t − τ) − θ) − ω), its exact discretisation,
free runs of it, and the fit — one-step least squares as the start, output error as the
estimate.  Pure: arrays in, an :class:`AxisFit` out.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

#: delays the one-step fit tries for the inner loop (s; in tenths of a sample between), the
#: output-error fit's range
DELAYS_S = np.arange(0.0, 0.1601, 0.02)
#: an axis needs this much excitation: std of the attitude error (rad) and of the rate (rad/s)
MIN_ERROR_STD_RAD = math.radians(0.4)
MIN_RATE_STD_RAD_S = math.radians(2.0)
#: the output-error refinement: free runs this long (s) from the measured state, the rate's
#: residual weighted by this time (s) against the angle's
OE_WINDOW_S = 4.0
OE_RATE_WEIGHT_S = 0.05


@dataclass(frozen=True)
class AxisFit:
    attitude_p_1_s: float
    rate_p_1_s: float
    delay_s: float
    attitude_p_hw: float  # 95 % half-widths
    rate_p_hw: float
    vaf: float  # variance accounted for (0..1) of the rate in the free runs
    delay_hw: float = 0.0


def _arx(angle, rate, angle_sp, hz: float, wrap: bool, step_ok):
    """The one-step fit ω_{k+1} = α ω_k + β e_k for every delay on the grid: the best
    (variance accounted for, τ, (α, β))."""
    h = 1.0 / hz
    n = len(rate)
    mid = 0.5 * (angle[:-1] + angle[1:])
    dw = rate[1:] - rate[:-1]
    best = None
    for m in range(0, int(round(max(DELAYS_S) * hz)) + 1):
        for frac in np.arange(0.0, 1.0, 0.1):
            k0 = m + 1
            sp_m = np.concatenate([np.full(m, angle_sp[0]), angle_sp[: n - m]])
            sp_m1 = np.concatenate([np.full(m + 1, angle_sp[0]), angle_sp[: n - m - 1]])
            e = ((1.0 - frac) * sp_m + frac * sp_m1)[:-1] - mid
            if wrap:
                e = (e + np.pi) % (2 * np.pi) - np.pi
            X = np.column_stack([rate[:-1], e])[k0:][step_ok[k0:]]
            y = rate[1:][k0:][step_ok[k0:]]
            beta, *_ = np.linalg.lstsq(X, y, rcond=None)
            vaf = 1.0 - float(np.var(y - X @ beta)) / max(float(np.var(dw[k0:][step_ok[k0:]])), 1e-300)
            if best is None or vaf > best[0]:
                best = (vaf, (m + frac) * h, beta)
    return best


def _zoh(ka: float, kr: float, h: float, frac: float):
    """The loop θ̈ = k_r (k_a (θ_sp − θ) − θ̇) over one period h, exactly: the state matrix and
    the input vectors of the setpoint held over the step's first ``frac``·h (the previous one,
    a fractional delay) and over the rest (the current one)."""
    from scipy.linalg import expm

    a = np.array([[0.0, 1.0, 0.0], [-kr * ka, -kr, kr * ka], [0.0, 0.0, 0.0]])
    whole, first, rest = expm(a * h), expm(a * (frac * h)), expm(a * ((1.0 - frac) * h))
    return whole[:2, :2], rest[:2, :2] @ first[:2, 2], rest[:2, 2]


def _held(angle_sp, tau: float, hz: float):
    """The setpoint delayed by τ, held: per step the one acting over its first fraction (old),
    the one over the rest (new), and that fraction."""
    m = int(math.floor(tau * hz + 1e-9))
    sp = np.asarray(angle_sp, float)
    new = np.concatenate([np.full(m, sp[0]), sp[: len(sp) - m]])
    return np.concatenate([new[:1], new[:-1]]), new, tau * hz - m


def _run(mats, old, new, angle0: float, rate0: float) -> np.ndarray:
    ad, b_old, b_new = mats
    a00, a01, a10, a11 = (float(v) for v in ad.ravel())
    o0, o1, n0, n1 = float(b_old[0]), float(b_old[1]), float(b_new[0]), float(b_new[1])
    out = np.empty((len(new), 2))
    th, w = float(angle0), float(rate0)
    for k in range(len(new)):
        out[k, 0], out[k, 1] = th, w
        th, w = a00 * th + a01 * w + o0 * old[k] + n0 * new[k], a10 * th + a11 * w + o1 * old[k] + n1 * new[k]
    return out


def free_run(
    ka: float, kr: float, tau: float, angle_sp, angle0: float, rate0: float, hz: float
) -> np.ndarray:
    """The loop driven by the held setpoint delayed by τ from (angle0, rate0), exactly: (N, 2)
    angle, rate."""
    old, new, frac = _held(angle_sp, tau, hz)
    return _run(_zoh(ka, kr, 1.0 / hz, frac), old, new, angle0, rate0)


def _steps(n: int, measured):
    """Which steps join two measured samples, and which samples were measured."""
    seen = np.ones(n, bool) if measured is None else np.asarray(measured, bool)
    return seen[:-1] & seen[1:], seen


def _spans(seen, hz: float) -> list[tuple[int, int]]:
    """The output-error fit's windows of :data:`OE_WINDOW_S`, each starting from a measured state."""
    win = max(int(round(OE_WINDOW_S * hz)), 10)
    n = len(seen)
    pts = np.flatnonzero(seen)
    starts = sorted({int(pts[np.searchsorted(pts, a)]) for a in range(0, int(pts[-1]) + 1, win)})
    return [(a, b) for a, b in zip(starts, starts[1:] + [n]) if int(seen[a:b].sum()) >= 5]


def fit_axis(
    angle, rate, angle_sp, hz: float, wrap: bool = False, name: str = "axis", measured=None
) -> AxisFit:
    """The inner loop ω̇ = k_r (k_a (θ_sp(t − τ) − θ) − ω) of one axis.

    First the one-step (equation-error) fit of its exact discretisation at the period h,
    ω_{k+1} = α ω_k + β e_k (α = e^{−k_r h}, β = k_a (1 − α), e_k the attitude error with the
    setpoint as it was τ earlier), by least squares for each τ on a grid of 1/10 sample.  Its
    regressor ω_k is itself measured, so the estimate is biased by the sampling: when 1/k_r is
    about one period (ArduCopter at 50 Hz) the same flight gave k_r 50 from this project's log
    and 42 from the vehicle's own.  So it is only the start of the output-error fit: (k_a, k_r,
    τ) minimising the free runs' angle and rate errors (:func:`free_run`, windows of
    :data:`OE_WINDOW_S` from the measured state, rate weighted by :data:`OE_RATE_WEIGHT_S`) —
    consistent whatever the sampling (the two logs then agree within 6 %).  Lost samples: a grid
    with the ones the log lacks filled in and ``measured`` marking the rest (None: all measured) —
    the free runs go on through a gap with the setpoint held, as the vehicle held it, and only
    measured points count.  Intervals: 95 % from the residuals' variance and the Jacobian; the
    variance accounted for is of the rate."""
    from scipy.optimize import least_squares

    h = 1.0 / hz
    step_ok, seen = _steps(len(rate), measured)
    err_std = float(np.std((np.asarray(angle_sp, float) - angle)[seen]))
    if err_std < MIN_ERROR_STD_RAD or float(np.std(np.asarray(rate, float)[seen])) < MIN_RATE_STD_RAD_S:
        raise InputError(
            f"identify: not enough excitation on {name} (attitude error std {math.degrees(err_std):.2f} deg, "
            f"rate std {math.degrees(float(np.std(rate))):.2f} deg/s): fly `fly --identify` for a log with doublets"
        )
    _, tau0, (alpha, beta) = _arx(angle, rate, angle_sp, hz, wrap, step_ok)
    if not (0.0 < alpha < 1.0) or beta <= 0:
        raise InputError(
            f"identify: the {name} response does not fit the attitude loop model (alpha = {alpha:.3g}, beta = {beta:.3g})"
        )
    angle, rate = np.asarray(angle, float), np.asarray(rate, float)
    sp = np.asarray(angle_sp, float)
    if wrap:  # the setpoint within ±π of the angle: the loop turns the short way
        sp = angle + (sp - angle + np.pi) % (2 * np.pi) - np.pi
    spans = _spans(seen, hz)

    def runs(p):
        old, new, frac = _held(sp, p[2], hz)
        mats = _zoh(p[0], p[1], h, frac)
        return [_run(mats, old[a:b], new[a:b], angle[a], rate[a]) for a, b in spans]

    def residuals(p):
        return np.concatenate(
            [
                np.concatenate(
                    [(r[:, 0] - angle[a:b])[seen[a:b]], OE_RATE_WEIGHT_S * (r[:, 1] - rate[a:b])[seen[a:b]]]
                )
                for r, (a, b) in zip(runs(p), spans)
            ]
        )

    kr0 = -math.log(alpha) / h
    sol = least_squares(
        residuals,
        [beta / (1.0 - alpha), kr0, tau0],
        x_scale=[1.0, kr0, 0.01],
        bounds=([0.05, 0.05, 0.0], [200.0, 1000.0, (round(max(DELAYS_S) * hz) + 1) * h]),
    )
    ka, kr, tau = (float(v) for v in sol.x)
    r = sol.fun
    dof = max(len(r) - 3, 1)
    cov = float(r @ r) / dof * np.linalg.pinv(sol.jac.T @ sol.jac)
    hw = 1.96 * np.sqrt(np.maximum(np.diag(cov), 0.0))
    rate_err = np.concatenate([(r[:, 1] - rate[a:b])[seen[a:b]] for r, (a, b) in zip(runs(sol.x), spans)])
    rates = np.concatenate([rate[a:b][seen[a:b]] for a, b in spans])
    vaf = 1.0 - float(np.var(rate_err)) / max(float(np.var(rates)), 1e-300)
    return AxisFit(ka, kr, tau, float(hw[0]), float(hw[1]), vaf, float(hw[2]))


def simulate_axis(fit: AxisFit, angle_sp, angle0: float, rate0: float, hz: float) -> np.ndarray:
    """The fitted axis driven by the logged setpoint from the logged start: its angle (rad) —
    the free-run response ``identify --plot`` draws against the measured one."""
    return free_run(fit.attitude_p_1_s, fit.rate_p_1_s, fit.delay_s, angle_sp, angle0, rate0, hz)[:, 0]
