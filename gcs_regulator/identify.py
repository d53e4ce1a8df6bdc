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
from scipy.signal import savgol_filter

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

#: the uniform grid the signals are resampled to (Hz) and the derivative filter's window (s)
GRID_HZ = 50.0
DERIVATIVE_WINDOW_S = 0.18
#: delays tried for the inner loop (s), in tenths of a sample
DELAYS_S = np.arange(0.0, 0.1001, 0.02)
#: an axis needs this much excitation: std of the attitude error (rad) and of the rate (rad/s)
MIN_ERROR_STD_RAD = math.radians(0.4)
MIN_RATE_STD_RAD_S = math.radians(2.0)
#: the horizontal drag is fitted where the yaw rate is below this (rad/s)
MAX_YAW_RATE_FOR_DRAG_RAD_S = 0.1
#: ... and an estimate whose 95 % half-width exceeds this fraction of itself is refused
MAX_RELATIVE_INTERVAL = 0.3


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
    vaf: float  # variance accounted for (0..1) of the rate derivative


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


def fit_axis(angle, rate, angle_sp, hz: float, wrap: bool = False, name: str = "axis", t_s=None) -> AxisFit:
    """The inner loop ω̇ = k_r (k_a (θ_sp(t − τ) − θ) − ω) of one axis, fitted in its exact
    discretisation at the sample period h (no differentiated signal): with the attitude error
    e_k over a step (the setpoint as it was τ earlier, held; the angle at mid-step),

        ω_{k+1} = α ω_k + β e_k,   α = e^{−k_r h},   β = k_a (1 − α),

    by least squares in (α, β) for each τ on a grid of 1/10 sample; the τ with the largest
    variance accounted for (of the one-step change ω_{k+1} − ω_k) wins.  Steps whose length
    (``t_s``) is not the period (a lost sample) are left out.  Intervals: 95 % from the
    covariance of (α, β) through the delta method."""
    h = 1.0 / hz
    step_ok = np.ones(len(rate) - 1, bool) if t_s is None else np.abs(np.diff(t_s) - h) < 0.05 * h
    err_std = float(np.std(angle_sp - angle))
    if err_std < MIN_ERROR_STD_RAD or float(np.std(rate)) < MIN_RATE_STD_RAD_S:
        raise InputError(f"identify: not enough excitation on {name} (attitude error std {math.degrees(err_std):.2f} deg, "
                         f"rate std {math.degrees(float(np.std(rate))):.2f} deg/s): fly `fly --identify` for a log with doublets")
    n = len(rate)
    mid = 0.5 * (angle[:-1] + angle[1:])
    dw = rate[1:] - rate[:-1]
    best = None
    for m in range(0, int(round(max(DELAYS_S) * hz)) + 1):
        for frac in np.arange(0.0, 1.0, 0.1):
            k0 = m + 1
            sp_m = np.concatenate([np.full(m, angle_sp[0]), angle_sp[: n - m]])
            sp_m1 = np.concatenate([np.full(m + 1, angle_sp[0]), angle_sp[: n - m - 1]])
            sp = (1.0 - frac) * sp_m + frac * sp_m1
            e = sp[:-1] - mid
            if wrap:
                e = (e + np.pi) % (2 * np.pi) - np.pi
            X = np.column_stack([rate[:-1], e])[k0:][step_ok[k0:]]
            y = rate[1:][k0:][step_ok[k0:]]
            beta, *_ = np.linalg.lstsq(X, y, rcond=None)
            r = y - X @ beta
            vaf = 1.0 - float(np.var(r)) / max(float(np.var(dw[k0:][step_ok[k0:]])), 1e-300)
            if best is None or vaf > best[0]:
                dof = max(len(y) - 2, 1)
                cov = float(r @ r) / dof * np.linalg.pinv(X.T @ X)
                best = (vaf, (m + frac) * h, beta, cov)
    vaf, tau, (alpha, beta), cov = best
    if not (0.0 < alpha < 1.0) or beta <= 0:
        raise InputError(f"identify: the {name} response does not fit the attitude loop model (alpha = {alpha:.3g}, beta = {beta:.3g})")
    kr = -math.log(alpha) / h
    ka = beta / (1.0 - alpha)
    g_kr = np.array([-1.0 / (alpha * h), 0.0])
    g_ka = np.array([beta / (1.0 - alpha) ** 2, 1.0 / (1.0 - alpha)])
    kr_hw = 1.96 * math.sqrt(max(float(g_kr @ cov @ g_kr), 0.0))
    ka_hw = 1.96 * math.sqrt(max(float(g_ka @ cov @ g_ka), 0.0))
    return AxisFit(float(ka), float(kr), float(tau), ka_hw, kr_hw, float(vaf))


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
    X = np.column_stack([tn * e3[:, 2], -data.velocity_m_s[:, 2]])
    (k1, cz), cov, vaf_z = _ols(X, acc[:, 2] + g)
    if k1 <= 0:
        raise InputError("identify: the vertical acceleration does not follow the thrust (a log without thrust?)")
    hover = g / k1
    hover_hw = 1.96 * math.sqrt(max(float(cov[0, 0]), 0.0)) * g / k1**2
    thrust_acc = g * tn / hover  # T/m
    drags, hws, vafs = [], [], []
    # while the vehicle yaws fast, a sample of attitude a few ms off the velocity's turns the
    # horizontal thrust enough to swamp the drag: those samples are left out of its fit
    calm = np.abs(data.rates_rad_s[:, 2]) < MAX_YAW_RATE_FOR_DRAG_RAD_S
    for k in (0, 1):
        y = (thrust_acc * e3[:, k] - acc[:, k])[calm]
        X = np.column_stack([data.velocity_m_s[calm, k], np.ones_like(y)])
        (c, _), covh, vaf = _ols(X, y)
        drags.append(float(c))
        hws.append(1.96 * math.sqrt(max(float(covh[0, 0]), 0.0)))
        vafs.append(float(vaf))
    drags.append(float(cz))
    hws.append(1.96 * math.sqrt(max(float(cov[1, 1]), 0.0)))
    return float(hover), float(hover_hw), tuple(drags), tuple(hws), float(vaf_z), tuple(vafs)


def loop_delay(axes: dict) -> float:
    """The roll/pitch loop's delay (s): from the measurement a setpoint answered (its stamp) to
    its effect — in this project's log the whole loop the predictor needs (docs/theory.md §7c)."""
    return float(np.mean([axes["roll"].delay_s, axes["pitch"].delay_s]))


def identify(data: FlightData, yaw: bool = True) -> Identification:
    """Every estimate from one log (see the module docstring); InputError when the log does
    not excite what is asked."""
    u, hz = uniform(data)
    axes = {}
    for k, name in enumerate(("roll", "pitch", "yaw") if yaw else ("roll", "pitch")):
        axes[name] = fit_axis(u.euler_rad[:, k], u.rates_rad_s[:, k], u.euler_sp_rad[:, k], hz, wrap=(k == 2), name=name, t_s=u.t_s)
    # the thrust that acted is the one sent a loop delay earlier (the roll/pitch fits' τ); the
    # accelerations are a derivative of the velocity: on an exactly uniform grid
    tau = loop_delay(axes)
    order = np.argsort(data.t_s, kind="stable")
    acted = np.interp(np.asarray(data.t_s, float) - tau, np.asarray(data.t_s, float)[order], np.asarray(data.thrust_norm, float)[order])
    hover, hover_hw, drag, drag_hw, vaf_z, vaf_h = fit_translational(*uniform(dataclasses.replace(data, thrust_norm=acted), GRID_HZ, resample=True))
    notes = []
    if data.source != "mcap":
        notes.append("the delay of an onboard log is the stack's alone (its setpoints are stamped on arrival): the link's telemetry and "
                     "uplink latency come on top of it in flight — identify this project's log of a `fly --identify` flight for the loop "
                     "delay `fly` predicts over")
    for name, a in axes.items():
        if a.rate_p_hw > MAX_RELATIVE_INTERVAL * a.rate_p_1_s or a.attitude_p_hw > MAX_RELATIVE_INTERVAL * a.attitude_p_1_s:
            notes.append(f"{name}: wide intervals (attitude P {a.attitude_p_1_s:.2f} ± {a.attitude_p_hw:.2f}, rate P {a.rate_p_1_s:.2f} ± {a.rate_p_hw:.2f})")
    return Identification(axes, hover, hover_hw, drag, drag_hw, vaf_z, vaf_h, int(u.t_s.size), data.source, tuple(notes))


def simulate_axis(fit: AxisFit, angle_sp, angle0: float, rate0: float, hz: float) -> np.ndarray:
    """The fitted axis driven by the logged setpoint from the logged start: its angle (rad) —
    the free-run response ``identify --plot`` draws against the measured one."""
    h = 1.0 / hz
    alpha = math.exp(-fit.rate_p_1_s * h)
    beta = fit.attitude_p_1_s * (1.0 - alpha)
    m = int(round(fit.delay_s * hz))
    sp = np.concatenate([np.full(m, angle_sp[0]), np.asarray(angle_sp)[: len(angle_sp) - m]])
    th = np.empty(len(sp))
    th[0], w = angle0, rate0
    for k in range(len(sp) - 1):
        w_next = alpha * w + beta * (sp[k] - th[k])  # (the angle at mid-step approximated by its start in free run)
        th[k + 1] = th[k] + 0.5 * h * (w + w_next)
        w = w_next
    return th
