"""Identify the vehicle that was flown from what a log measured: the autopilot's attitude loop
per axis, the hover thrust and a linear drag per axis (docs/theory.md §7b).  Pure: arrays in,
estimates with 95 % intervals and fit quality out; the log readers are in :mod:`.log.sources`.

The models are the ``attitude`` plant's own (:mod:`gcs_regulator.model`):

* inner loop, per axis (roll/pitch/yaw, small angles): ω̇(t) = k_r·(k_a·(θ_sp(t−τ) − θ(t)) − ω(t)),
  fitted in its exact discretisation (:func:`fit_axis`), the pure delay τ by a grid search on
  the variance accounted for;
* vertical: a_z + g = (g / h)·T_n cos φ cos θ − c_z v_z, T_n the normalised thrust sent, h the
  hover thrust, c_z the drag per unit mass (1/s);
* horizontal: a_x = (g T_n / h)·(R e₃)_x − c_x v_x (and y): the drag per unit mass from the
  thrust direction the attitude says.

Intervals are the least-squares 95 % half-widths (1.96 σ from σ²(XᵀX)⁻¹, through the delta
method where an estimate is a ratio).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, filtfilt, savgol_filter

from .errors import InputError
from .mission import Mission

#: ``fly --identify``: the manoeuvre flown in hover (s of its clock) — per axis a doublet on the
#: attitude setpoint (rad) and a thrust doublet (fraction of the weight), twice; small enough
#: to stay inside the safety box (tilt ≤ 10°, ≤ 1 m from the hover point)
IDENT_DOUBLETS = (  # (start s, half period s, axis 0 thrust / 1 roll / 2 pitch / 3 yaw, amplitude)
    (2.0, 0.6, 1, math.radians(4.0)), (5.0, 0.6, 2, math.radians(4.0)), (8.0, 1.0, 3, math.radians(10.0)), (11.5, 0.8, 0, 0.10),
    (15.0, 0.4, 1, math.radians(5.0)), (17.5, 0.4, 2, math.radians(5.0)), (20.0, 0.6, 3, math.radians(12.0)), (23.0, 0.5, 0, 0.12),
)
#: the doublets end by then (s); a horizontal sweep follows for the drag, which the doublets
#: barely excite (±0.04 m/s: the drag came out 0.30 and 0.56 on two identical flights):
#: ±IDENT_SWEEP_M along x then y, a leg every IDENT_SWEEP_LEG_S, stopping at each point
#: (peak 0.5 m/s, 0.67 m/s² — tilt 4° —, inside the box)
IDENT_DOUBLETS_S = 27.0
IDENT_SWEEP_M = 0.5
IDENT_SWEEP_LEG_S = 3.0
#: the manoeuvre's own tolerance (m): it is judged by its box, not by the mission's ε_s
IDENT_PERMISSIBLE_ERROR_M = 0.05
IDENT_SWEEP = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.0, 0.0))  # in units of IDENT_SWEEP_M
IDENT_S = IDENT_DOUBLETS_S + IDENT_SWEEP_LEG_S * len(IDENT_SWEEP)
IDENT_BOX_M = 1.0


def excitation(t_s: float) -> np.ndarray:
    """What the identification manoeuvre adds to the regulator's [thrust/weight, φ, θ, ψ] at ``t_s``."""
    out = np.zeros(4)
    for t0, half, axis, amp in IDENT_DOUBLETS:
        if t0 <= t_s < t0 + half:
            out[axis] += amp
        elif t0 + half <= t_s < t0 + 2 * half:
            out[axis] -= amp
    return out


def identification_mission(mission: Mission) -> Mission:
    """What ``fly --identify`` flies while :func:`excitation` plays on top of the regulator:
    a hover at the mission's first waypoint for :data:`IDENT_DOUBLETS_S`, then the horizontal
    sweep, every leg a cubic that starts and stops at rest (construction points on its ends)."""
    p = np.asarray(mission.waypoints_m[0], float)
    points = [p, p] + [p + IDENT_SWEEP_M * np.array([dx, dy, 0.0]) for dx, dy in IDENT_SWEEP]
    times = [0.0, IDENT_DOUBLETS_S] + [IDENT_DOUBLETS_S + IDENT_SWEEP_LEG_S * (k + 1) for k in range(len(IDENT_SWEEP))]
    construction = ({"p1_m": p.tolist(), "p2_m": p.tolist()},) + tuple({"p2_m": q.tolist()} for q in points[2:])
    return dataclasses.replace(mission, name=mission.name + "-identify", waypoints_m=np.vstack(points), times_s=np.array(times),
                               closed=False, continuity="c1", construction=construction, start_state=None, start_yaw_rad=None,
                               permissible_error_m=max(mission.permissible_error_m, IDENT_PERMISSIBLE_ERROR_M))

#: the uniform grid the signals are resampled to (Hz) and the derivative filter's window (s);
#: an onboard log's inner loop is fitted on a finer grid (its setpoints are stamped on arrival,
#: off any 50 Hz grid: held on one they would act up to a period late)
GRID_HZ = 50.0
ONBOARD_GRID_HZ = 200.0
DERIVATIVE_WINDOW_S = 0.18
#: delays the one-step fit tries for the inner loop (s; in tenths of a sample between), the
#: output-error fit's range
DELAYS_S = np.arange(0.0, 0.1601, 0.02)
#: an axis needs this much excitation: std of the attitude error (rad) and of the rate (rad/s)
MIN_ERROR_STD_RAD = math.radians(0.4)
MIN_RATE_STD_RAD_S = math.radians(2.0)
#: the vertical fit's window (s): velocity changes over it against the thrust's integral
VERTICAL_WINDOW_S = 0.18
#: the horizontal drag is fitted below this frequency (Hz; 2nd-order Butterworth both ways, on
#: both sides of its equation): the sweep's 3 s legs live below it, the velocity estimate's
#: noise above it, and noise in the regressor biases a least-squares slope toward 0 — PX4 SIH's
#: y drag came out 0.88 for its SIH_KDV of 1.0 unfiltered, 0.975 so (x 1.006 / 1.036;
#: ArduCopter's 0.278 / 0.264 moved by < 0.5 %)
DRAG_BAND_HZ = 1.0
#: the horizontal drag is fitted where the yaw rate is below this (rad/s)
MAX_YAW_RATE_FOR_DRAG_RAD_S = 0.1
#: ... and an estimate whose 95 % half-width exceeds this fraction of itself is refused
MAX_RELATIVE_INTERVAL = 0.3
#: the output-error refinement: free runs this long (s) from the measured state, the rate's
#: residual weighted by this time (s) against the angle's
OE_WINDOW_S = 4.0
OE_RATE_WEIGHT_S = 0.05


@dataclass(frozen=True)
class FlightData:
    """What a log measured, in the model frame (NWU / FLU, SI units), not yet uniform in time."""

    t_s: np.ndarray  # (N,)
    euler_rad: np.ndarray  # (N, 3) φ, θ, ψ
    rates_rad_s: np.ndarray  # (N, 3) body p, q, r
    euler_sp_rad: np.ndarray  # (N, 3) the attitude setpoint
    thrust_norm: np.ndarray  # (N,) the normalised thrust sent (the stack's meaning)
    velocity_m_s: np.ndarray  # (N, 3) world NWU
    source: str = "mcap"  # mcap | dataflash | ulog


@dataclass(frozen=True)
class AxisFit:
    attitude_p_1_s: float
    rate_p_1_s: float
    delay_s: float
    attitude_p_hw: float  # 95 % half-widths
    rate_p_hw: float
    vaf: float  # variance accounted for (0..1) of the rate in the free runs
    delay_hw: float = 0.0


@dataclass(frozen=True)
class Identification:
    axes: dict  # roll / pitch / yaw -> AxisFit
    hover_thrust: float
    hover_thrust_hw: float
    drag_per_kg_1_s: tuple  # x, y, z (N/(m/s) per kg)
    drag_hw: tuple
    vaf_vertical: float
    vaf_horizontal: tuple
    samples: int
    source: str
    notes: tuple = field(default_factory=tuple)
    thrust_slope_ratio: float = 1.0  # the incremental thrust gain at hover over the secant (Vehicle's field)
    thrust_slope_ratio_hw: float = 0.0

    def vehicle_fields(self, mass_kg: float) -> dict:
        """The fitted values under the names of :class:`gcs_regulator.vehicle.Vehicle`'s fields."""
        rp = [self.axes["roll"], self.axes["pitch"]]
        out = {
            "attitude_p_roll_pitch_1_s": float(np.mean([a.attitude_p_1_s for a in rp])),
            "rate_p_roll_pitch_1_s": float(np.mean([a.rate_p_1_s for a in rp])),
        }
        if "yaw" in self.axes:
            out["attitude_p_yaw_1_s"] = self.axes["yaw"].attitude_p_1_s
            out["rate_p_yaw_1_s"] = self.axes["yaw"].rate_p_1_s
        for name, c in zip(("drag_x_n_s_m", "drag_y_n_s_m", "drag_z_n_s_m"), self.drag_per_kg_1_s):
            out[name] = max(float(c) * mass_kg, 0.0)
        out["loop_delay_s"] = loop_delay(self.axes)
        out["thrust_slope_ratio"] = self.thrust_slope_ratio
        return out

    def intervals(self, mass_kg: float) -> dict:
        rp = [self.axes["roll"], self.axes["pitch"]]
        out = {
            "attitude_p_roll_pitch_1_s": float(np.hypot(*[a.attitude_p_hw for a in rp]) / 2),
            "rate_p_roll_pitch_1_s": float(np.hypot(*[a.rate_p_hw for a in rp]) / 2),
        }
        if "yaw" in self.axes:
            out["attitude_p_yaw_1_s"] = self.axes["yaw"].attitude_p_hw
            out["rate_p_yaw_1_s"] = self.axes["yaw"].rate_p_hw
        for name, c in zip(("drag_x_n_s_m", "drag_y_n_s_m", "drag_z_n_s_m"), self.drag_hw):
            out[name] = float(c) * mass_kg
        out["loop_delay_s"] = float(np.hypot(*[a.delay_hw for a in rp]) / 2)
        out["thrust_slope_ratio"] = self.thrust_slope_ratio_hw
        out["hover_thrust"] = self.hover_thrust_hw
        return out


def uniform(data: FlightData, hz: float = GRID_HZ, resample: bool = False) -> tuple[FlightData, float]:
    """The signals on a uniform time grid and its rate (Hz): as they are when they were sampled
    uniformly already (this project's ticks: resampling would smear the setpoint's timing),
    else resampled at ``hz`` — measured signals interpolated, setpoints held (yaw unwrapped)."""
    t = np.asarray(data.t_s, float)
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate([[True], np.diff(t) > 1e-6])
    t = t[keep]
    if t.size < 10 or t[-1] - t[0] < 2.0:
        raise InputError(f"identify: {t.size} samples over {t[-1] - t[0] if t.size else 0:.1f} s: too short a log to identify from")
    dt = np.diff(t)
    h = float(np.median(dt))
    if not resample and np.mean(np.abs(dt - h) < 0.05 * h) > 0.95:  # uniform but for a few lost samples
        hz = 1.0 / h
        grid = t
    else:
        grid = np.arange(t[0], t[-1], 1.0 / hz)

    def res(a, unwrap_cols=(), hold=False):
        a = np.asarray(a, float)[order][keep]
        a = a.reshape(len(t), -1)
        out = np.empty((grid.size, a.shape[1]))
        idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
        for k in range(a.shape[1]):
            col = np.unwrap(a[:, k]) if k in unwrap_cols else a[:, k]
            out[:, k] = col[idx] if hold else np.interp(grid, t, col)
        return out

    # the measured signals interpolated, the setpoints held (a setpoint is held until the next one)
    return FlightData(grid, res(data.euler_rad, (2,)), res(data.rates_rad_s), res(data.euler_sp_rad, (2,), hold=True),
                      res(data.thrust_norm, hold=True)[:, 0], res(data.velocity_m_s), data.source), hz


def axis_grid(data: FlightData) -> tuple[FlightData, float]:
    """The grid the inner loop is fitted on: this project's ticks as they are, an onboard log
    resampled at :data:`ONBOARD_GRID_HZ`."""
    return uniform(data) if data.source == "mcap" else uniform(data, ONBOARD_GRID_HZ, resample=True)


def _derivative(x: np.ndarray, hz: float) -> np.ndarray:
    win = max(5, int(round(DERIVATIVE_WINDOW_S * hz)) | 1)
    return savgol_filter(x, win, 2, deriv=1, delta=1.0 / hz, axis=0)



def _ols(X: np.ndarray, y: np.ndarray):
    """Least squares: coefficients, their covariance, and the variance accounted for."""
    beta, *_ = np.linalg.lstsq(X, y, rcond=None)
    r = y - X @ beta
    dof = max(len(y) - X.shape[1], 1)
    s2 = float(r @ r) / dof
    cov = s2 * np.linalg.pinv(X.T @ X)
    vaf = 1.0 - float(np.var(r)) / max(float(np.var(y)), 1e-300)
    return beta, cov, vaf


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


def free_run(ka: float, kr: float, tau: float, angle_sp, angle0: float, rate0: float, hz: float) -> np.ndarray:
    """The loop driven by the held setpoint delayed by τ from (angle0, rate0), exactly: (N, 2)
    angle, rate."""
    old, new, frac = _held(angle_sp, tau, hz)
    return _run(_zoh(ka, kr, 1.0 / hz, frac), old, new, angle0, rate0)


def fit_axis(angle, rate, angle_sp, hz: float, wrap: bool = False, name: str = "axis", t_s=None) -> AxisFit:
    """The inner loop ω̇ = k_r (k_a (θ_sp(t − τ) − θ) − ω) of one axis.

    First the one-step (equation-error) fit of its exact discretisation at the period h,
    ω_{k+1} = α ω_k + β e_k (α = e^{−k_r h}, β = k_a (1 − α), e_k the attitude error with the
    setpoint as it was τ earlier), by least squares for each τ on a grid of 1/10 sample.  Its
    regressor ω_k is itself measured, so the estimate is biased by the sampling: when 1/k_r is
    about one period (ArduCopter at 50 Hz) the same flight gave k_r 50 from this project's log
    and 42 from the vehicle's own.  So it is only the start of the output-error fit: (k_a, k_r,
    τ) minimising the free runs' angle and rate errors (:func:`free_run`, windows of
    :data:`OE_WINDOW_S` from the measured state, rate weighted by :data:`OE_RATE_WEIGHT_S`) —
    consistent whatever the sampling (the two logs then agree within 6 %).  Steps whose length
    (``t_s``) is not the period (a lost sample) start a new window.  Intervals: 95 % from the
    residuals' variance and the Jacobian; the variance accounted for is of the rate."""
    from scipy.optimize import least_squares

    h = 1.0 / hz
    step_ok = np.ones(len(rate) - 1, bool) if t_s is None else np.abs(np.diff(t_s) - h) < 0.05 * h
    err_std = float(np.std(angle_sp - angle))
    if err_std < MIN_ERROR_STD_RAD or float(np.std(rate)) < MIN_RATE_STD_RAD_S:
        raise InputError(f"identify: not enough excitation on {name} (attitude error std {math.degrees(err_std):.2f} deg, "
                         f"rate std {math.degrees(float(np.std(rate))):.2f} deg/s): fly `fly --identify` for a log with doublets")
    _, tau0, (alpha, beta) = _arx(angle, rate, angle_sp, hz, wrap, step_ok)
    if not (0.0 < alpha < 1.0) or beta <= 0:
        raise InputError(f"identify: the {name} response does not fit the attitude loop model (alpha = {alpha:.3g}, beta = {beta:.3g})")
    angle, rate = np.asarray(angle, float), np.asarray(rate, float)
    sp = np.asarray(angle_sp, float)
    if wrap:  # the setpoint within ±π of the angle: the loop turns the short way
        sp = angle + (sp - angle + np.pi) % (2 * np.pi) - np.pi
    win = max(int(round(OE_WINDOW_S * hz)), 10)
    breaks = np.flatnonzero(~step_ok) + 1
    starts = sorted(set(range(0, len(rate), win)) | set(breaks.tolist()))
    spans = [(a, b) for a, b in zip(starts, starts[1:] + [len(rate)]) if b - a >= 5]

    def runs(p):
        old, new, frac = _held(sp, p[2], hz)
        mats = _zoh(p[0], p[1], h, frac)
        return [_run(mats, old[a:b], new[a:b], angle[a], rate[a]) for a, b in spans]

    def residuals(p):
        return np.concatenate([np.concatenate([r[:, 0] - angle[a:b], OE_RATE_WEIGHT_S * (r[:, 1] - rate[a:b])])
                               for r, (a, b) in zip(runs(p), spans)])

    kr0 = -math.log(alpha) / h
    sol = least_squares(residuals, [beta / (1.0 - alpha), kr0, tau0], x_scale=[1.0, kr0, 0.01],
                        bounds=([0.05, 0.05, 0.0], [200.0, 1000.0, (round(max(DELAYS_S) * hz) + 1) * h]))
    ka, kr, tau = (float(v) for v in sol.x)
    r = sol.fun
    dof = max(len(r) - 3, 1)
    cov = float(r @ r) / dof * np.linalg.pinv(sol.jac.T @ sol.jac)
    hw = 1.96 * np.sqrt(np.maximum(np.diag(cov), 0.0))
    rate_err = np.concatenate([r[:, 1] - rate[a:b] for r, (a, b) in zip(runs(sol.x), spans)])
    measured = np.concatenate([rate[a:b] for a, b in spans])
    vaf = 1.0 - float(np.var(rate_err)) / max(float(np.var(measured)), 1e-300)
    return AxisFit(ka, kr, tau, float(hw[0]), float(hw[1]), vaf, float(hw[2]))


def rotation_e3(euler: np.ndarray) -> np.ndarray:
    """The body z axis in the world (NWU) for FLU Euler angles (Z-Y-X): R e₃."""
    phi, th, psi = euler[:, 0], euler[:, 1], euler[:, 2]
    return np.column_stack([np.cos(psi) * np.sin(th) * np.cos(phi) + np.sin(psi) * np.sin(phi),
                            np.sin(psi) * np.sin(th) * np.cos(phi) - np.cos(psi) * np.sin(phi),
                            np.cos(th) * np.cos(phi)])


def fit_translational(data: FlightData, hz: float, g: float = 9.81):
    """Hover thrust (normalised) and drag per unit mass per axis, from the accelerations."""
    acc = _derivative(data.velocity_m_s, hz)
    e3 = rotation_e3(data.euler_rad)
    tn = data.thrust_norm
    if float(np.std(tn)) < 1e-4 and float(np.std(data.velocity_m_s[:, 2])) < 0.02:
        raise InputError("identify: the thrust never changes and the vehicle never climbs: no excitation for the hover thrust")
    # affine about hover: T/m = k1 T_n + k0 along the body axis (a stack's thrust curve need
    # not be proportional: PX4 SIH's incremental gain is 0.72 of the secant's), so the hover
    # thrust is (g − k0)/k1 and the slope ratio k1 h / g = 1 − k0/g, the vehicle's
    # thrust_slope_ratio.  Fitted in integral form, no derivative: over every window of
    # VERTICAL_WINDOW_S, v_z(t + W) − v_z(t) + g W = k1 ∫T_n e3z + k0 ∫e3z − c_z ∫v_z (the
    # thrust held over each sample, the velocity by trapezoids) — exact for a held input, where
    # a Savitzky–Golay acceleration against the samples biased the slope 5–16 % low (the built-in
    # vehicle, truly 1: 0.90; one ArduCopter flight: 0.84, in integral form 0.995 / 0.982 from its
    # MCAP / .BIN)
    m = max(int(round(VERTICAL_WINDOW_S * hz)), 1)
    h = 1.0 / hz
    rect = lambda x: np.concatenate([[0.0], np.cumsum(x[:-1])]) * h  # noqa: E731
    trap = lambda x: np.concatenate([[0.0], np.cumsum(0.5 * (x[:-1] + x[1:]))]) * h  # noqa: E731
    over = lambda c: c[m:] - c[:-m]  # noqa: E731
    vz = data.velocity_m_s[:, 2]
    X = np.column_stack([over(rect(tn * e3[:, 2])), over(rect(e3[:, 2])), -over(trap(vz))])
    (k1, k0, cz), cov, vaf_z = _ols(X, over(vz) + g * m * h)
    if k1 <= 0 or k0 >= g:
        raise InputError("identify: the vertical acceleration does not follow the thrust (a log without thrust?)")
    hover = (g - k0) / k1
    grad = np.array([-(g - k0) / k1**2, -1.0 / k1, 0.0])
    hover_hw = 1.96 * math.sqrt(max(float(grad @ cov @ grad), 0.0))
    slope, slope_hw = 1.0 - k0 / g, 1.96 * math.sqrt(max(float(cov[1, 1]), 0.0)) / g
    thrust_acc = k1 * tn + k0  # T/m
    drags, hws, vafs = [], [], []
    # while the vehicle yaws fast, a sample of attitude a few ms off the velocity's turns the
    # horizontal thrust enough to swamp the drag: those samples are left out of its fit
    calm = np.abs(data.rates_rad_s[:, 2]) < MAX_YAW_RATE_FOR_DRAG_RAD_S
    band = butter(2, DRAG_BAND_HZ / (0.5 * hz))
    for k in (0, 1):
        y = filtfilt(*band, thrust_acc * e3[:, k] - acc[:, k])[calm]
        X = np.column_stack([filtfilt(*band, data.velocity_m_s[:, k])[calm], np.ones_like(y)])
        (c, _), covh, vaf = _ols(X, y)
        drags.append(float(c))
        hws.append(1.96 * math.sqrt(max(float(covh[0, 0]), 0.0)))
        vafs.append(float(vaf))
    drags.append(float(cz))
    hws.append(1.96 * math.sqrt(max(float(cov[2, 2]), 0.0)))
    return float(hover), float(hover_hw), tuple(drags), tuple(hws), float(vaf_z), tuple(vafs), (float(slope), float(slope_hw))


def loop_delay(axes: dict) -> float:
    """The roll/pitch loop's delay (s): from the measurement a setpoint answered (its stamp) to
    its effect — in this project's log the whole loop the predictor needs (docs/theory.md §7c)."""
    return float(np.mean([axes["roll"].delay_s, axes["pitch"].delay_s]))


def identify(data: FlightData, yaw: bool = True) -> Identification:
    """Every estimate from one log (see the module docstring); InputError when the log does
    not excite what is asked."""
    u, hz = axis_grid(data)
    axes = {}
    for k, name in enumerate(("roll", "pitch", "yaw") if yaw else ("roll", "pitch")):
        axes[name] = fit_axis(u.euler_rad[:, k], u.rates_rad_s[:, k], u.euler_sp_rad[:, k], hz, wrap=(k == 2), name=name, t_s=u.t_s)
    # the thrust that acted is the one sent a loop delay earlier (the roll/pitch fits' τ); the
    # accelerations are a derivative of the velocity: on an exactly uniform grid
    tau = loop_delay(axes)
    order = np.argsort(data.t_s, kind="stable")
    acted = np.interp(np.asarray(data.t_s, float) - tau, np.asarray(data.t_s, float)[order], np.asarray(data.thrust_norm, float)[order])
    hover, hover_hw, drag, drag_hw, vaf_z, vaf_h, slope = fit_translational(*uniform(dataclasses.replace(data, thrust_norm=acted), GRID_HZ, resample=True))
    notes = []
    if data.source != "mcap":
        notes.append("the delay of an onboard log is the stack's alone (its setpoints are stamped on arrival): the link's telemetry and "
                     "uplink latency come on top of it in flight — identify this project's log of a `fly --identify` flight for the loop "
                     "delay `fly` predicts over")
    for name, a in axes.items():
        if a.rate_p_hw > MAX_RELATIVE_INTERVAL * a.rate_p_1_s or a.attitude_p_hw > MAX_RELATIVE_INTERVAL * a.attitude_p_1_s:
            notes.append(f"{name}: wide intervals (attitude P {a.attitude_p_1_s:.2f} ± {a.attitude_p_hw:.2f}, rate P {a.rate_p_1_s:.2f} ± {a.rate_p_hw:.2f})")
    return Identification(axes, hover, hover_hw, drag, drag_hw, vaf_z, vaf_h, int(u.t_s.size), data.source, tuple(notes), *slope)


def simulate_axis(fit: AxisFit, angle_sp, angle0: float, rate0: float, hz: float) -> np.ndarray:
    """The fitted axis driven by the logged setpoint from the logged start: its angle (rad) —
    the free-run response ``identify --plot`` draws against the measured one."""
    return free_run(fit.attitude_p_1_s, fit.rate_p_1_s, fit.delay_s, angle_sp, angle0, rate0, hz)[:, 0]
