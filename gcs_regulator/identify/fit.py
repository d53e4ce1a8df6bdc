"""Identify the vehicle that was flown from what a log measured: the autopilot's attitude loop
per axis, the hover thrust and a linear drag per axis (docs/theory.md §7b).  Pure: arrays in,
estimates with 95 % intervals and fit quality out; the log readers are in :mod:`.replay.sources`.

The models are the ``attitude`` plant's own (:mod:`gcs_regulator.theory.model`):

* inner loop, per axis (roll/pitch/yaw, small angles): ω̇(t) = k_r·(k_a·(θ_sp(t−τ) − θ(t)) − ω(t)),
  fitted by output error (:mod:`.inner_loop`);
* vertical: a_z + g = (k₁ T_n + k₀) cos φ cos θ − c_z v_z, T_n the normalised thrust sent, so the
  hover thrust h = (g − k₀)/k₁ and the thrust slope ratio 1 − k₀/g, c_z the drag per unit mass
  (1/s), in integral form;
* horizontal: a_x = (k₁ T_n + k₀)·(R e₃)_x − c_x v_x (and y): the drag per unit mass from the
  thrust direction the attitude says, below 1 Hz.

Intervals are the least-squares 95 % half-widths (1.96 σ from σ²(XᵀX)⁻¹, through the delta
method where an estimate is a ratio).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np
from scipy.signal import butter, filtfilt, savgol_filter

from ..errors import InputError
from .inner_loop import AxisFit, fit_axis, free_run, simulate_axis  # noqa: F401 (identify's own API, re-exported)

#: the uniform grid the signals are resampled to (Hz) and the derivative filter's window (s);
#: an onboard log's inner loop is fitted on a finer grid (its setpoints are stamped on arrival,
#: off any 50 Hz grid: held on one they would act up to a period late)
GRID_HZ = 50.0
ONBOARD_GRID_HZ = 200.0
DERIVATIVE_WINDOW_S = 0.18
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
#: the quadratic drag (one c for x and y, beside their linear ones) is fitted only from a
#: flight this fast (m/s, peak horizontal speed): below it |v| v and v are too alike over the
#: speeds flown (the manoeuvre's sweep peaks at 0.5 m/s) and the linear drag absorbs it
QUADRATIC_DRAG_MIN_SPEED_M_S = 1.5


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
    #: for the estimate's floors (gcs_regulator.identify.floors): the estimated position (N, 3), the
    #: simulator's truth where the log has it, and this project's disturbance estimate d̂
    position_m: np.ndarray | None = None
    truth_position_m: np.ndarray | None = None
    truth_velocity_m_s: np.ndarray | None = None
    d_hat_m_s2: np.ndarray | None = None
    observer_bandwidth_rad_s: tuple = (2.0, 2.0, 2.0)
    #: on a uniform grid (:func:`uniform`): the points that carry a sample, the rest filled in
    measured: np.ndarray | None = None
    #: the samples the floors are measured on (None: all): an identification flight's outside
    #: its doublets (:func:`.manoeuvre.manoeuvre_quiet`)
    quiet: np.ndarray | None = None
    #: the drag the flight's own model had (per kg: linear x, y, z 1/s, and quadratic 1/m): d̂
    #: is the disturbance about it (None: the log says nothing of it)
    flown_drag_per_kg: tuple | None = None
    flown_drag_quadratic_per_kg: float = 0.0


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
    #: the quadratic drag per unit mass (1/m) and its half-width; None: the flight was too slow
    drag_quadratic_per_kg: float | None = None
    drag_quadratic_hw: float = 0.0

    def vehicle_fields(self, mass_kg: float) -> dict:
        """The fitted values under the names of :class:`gcs_regulator.theory.vehicle.Vehicle`'s fields."""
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
        if self.drag_quadratic_per_kg is not None:
            out["drag_quadratic_n_s2_m2"] = max(float(self.drag_quadratic_per_kg) * mass_kg, 0.0)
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
        if self.drag_quadratic_per_kg is not None:
            out["drag_quadratic_n_s2_m2"] = self.drag_quadratic_hw * mass_kg
        out["loop_delay_s"] = float(np.hypot(*[a.delay_hw for a in rp]) / 2)
        out["thrust_slope_ratio"] = self.thrust_slope_ratio_hw
        out["hover_thrust"] = self.hover_thrust_hw
        return out


def uniform(data: FlightData, hz: float = GRID_HZ, resample: bool = False) -> tuple[FlightData, float]:
    """The signals on a uniform time grid and its rate (Hz).  This project's ticks stay on the
    vehicle's own sample grid (resampling would smear the setpoint's timing): a sample the link
    lost or the loop skipped is a grid point filled in — measured signals interpolated, the
    setpoint held, as the vehicle held it — and ``measured`` says which points carry a sample.
    Anything else (an onboard log, or ticks off any grid) is resampled at ``hz``: measured
    signals interpolated, setpoints held (yaw unwrapped)."""
    t = np.asarray(data.t_s, float)
    order = np.argsort(t, kind="stable")
    t = t[order]
    keep = np.concatenate([[True], np.diff(t) > 1e-6])
    t = t[keep]
    if t.size < 10 or t[-1] - t[0] < 2.0:
        raise InputError(
            f"identify: {t.size} samples over {t[-1] - t[0] if t.size else 0:.1f} s: too short a log to identify from"
        )
    h = float(np.median(np.diff(t)))
    slot = np.round((t - t[0]) / h).astype(int)
    on_grid = np.abs(t - t[0] - slot * h) < 0.05 * h
    measured = None
    if not resample and np.mean(on_grid) > 0.95 and np.all(np.diff(slot) > 0):
        # the vehicle's grid: every sample in its slot, the lost ones filled in
        hz = 1.0 / h
        grid = t[0] + np.arange(slot[-1] + 1) * h
        measured = np.zeros(grid.size, bool)
        measured[slot] = True
        t = grid[slot]  # a sample's jitter (< 5 % of a period) is not the loop's
    else:
        grid = np.arange(t[0], t[-1], 1.0 / hz)

    def res(a, unwrap_cols=(), hold=False):
        a = np.asarray(a, float)[order][keep]
        a = a.reshape(len(t), -1)
        out = np.empty((grid.size, a.shape[1]))
        idx = np.clip(np.searchsorted(t, grid + 1e-9 * h, side="right") - 1, 0, len(t) - 1)
        for k in range(a.shape[1]):
            col = np.unwrap(a[:, k]) if k in unwrap_cols else a[:, k]
            out[:, k] = col[idx] if hold else np.interp(grid, t, col)
        return out

    # the measured signals interpolated, the setpoints held (a setpoint is held until the next one)
    return FlightData(
        grid,
        res(data.euler_rad, (2,)),
        res(data.rates_rad_s),
        res(data.euler_sp_rad, (2,), hold=True),
        res(data.thrust_norm, hold=True)[:, 0],
        res(data.velocity_m_s),
        data.source,
        measured=measured,
    ), hz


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


def rotation_e3(euler: np.ndarray) -> np.ndarray:
    """The body z axis in the world (NWU) for FLU Euler angles (Z-Y-X): R e₃."""
    phi, th, psi = euler[:, 0], euler[:, 1], euler[:, 2]
    return np.column_stack(
        [
            np.cos(psi) * np.sin(th) * np.cos(phi) + np.sin(psi) * np.sin(phi),
            np.sin(psi) * np.sin(th) * np.cos(phi) - np.cos(psi) * np.sin(phi),
            np.cos(th) * np.cos(phi),
        ]
    )


def fit_translational(data: FlightData, hz: float, g: float = 9.81):
    """Hover thrust (normalised) and drag per unit mass per axis, from the accelerations."""
    acc = _derivative(data.velocity_m_s, hz)
    e3 = rotation_e3(data.euler_rad)
    tn = data.thrust_norm
    if float(np.std(tn)) < 1e-4 and float(np.std(data.velocity_m_s[:, 2])) < 0.02:
        raise InputError(
            "identify: the thrust never changes and the vehicle never climbs: no excitation for the hover thrust"
        )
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
        raise InputError(
            "identify: the vertical acceleration does not follow the thrust (a log without thrust?)"
        )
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
    ys, vs, qs = [], [], []
    for k in (0, 1):
        v = data.velocity_m_s[:, k]
        ys.append(filtfilt(*band, thrust_acc * e3[:, k] - acc[:, k])[calm])
        vs.append(filtfilt(*band, v)[calm])
        qs.append(filtfilt(*band, np.abs(v) * v)[calm])
        (c, _), covh, vaf = _ols(np.column_stack([vs[k], np.ones_like(ys[k])]), ys[k])
        drags.append(float(c))
        hws.append(1.96 * math.sqrt(max(float(covh[0, 0]), 0.0)))
        vafs.append(float(vaf))
    quadratic = None
    if (
        float(np.max(np.hypot(data.velocity_m_s[:, 0], data.velocity_m_s[:, 1])))
        >= QUADRATIC_DRAG_MIN_SPEED_M_S
    ):
        # x and y at once: their own linear drags and offsets, one quadratic c (docs/theory.md §7d)
        nx, ny = len(ys[0]), len(ys[1])
        X = np.zeros((nx + ny, 5))
        X[:nx, 0], X[:nx, 1], X[nx:, 2], X[nx:, 3] = vs[0], 1.0, vs[1], 1.0
        X[:, 4] = np.concatenate(qs)
        beta, covq, _ = _ols(X, np.concatenate(ys))
        drags[0], drags[1] = float(beta[0]), float(beta[2])
        hws[0], hws[1] = (1.96 * math.sqrt(max(float(covq[i, i]), 0.0)) for i in (0, 2))
        quadratic = (float(beta[4]), 1.96 * math.sqrt(max(float(covq[4, 4]), 0.0)))
    drags.append(float(cz))
    hws.append(1.96 * math.sqrt(max(float(cov[2, 2]), 0.0)))
    return (
        float(hover),
        float(hover_hw),
        tuple(drags),
        tuple(hws),
        float(vaf_z),
        tuple(vafs),
        (float(slope), float(slope_hw)),
        quadratic,
    )


def acceleration_residual(
    data: FlightData, r: Identification, g: float = 9.81
) -> tuple[np.ndarray, np.ndarray]:
    """(t_s, a_res (N, 3) m/s² NWU) on a uniform grid: the acceleration the identified model does
    not explain, a − [(k₁ T_n + k₀) R e₃ − c ⊙ v − g e₃] — the disturbance the regulator sees,
    its constant part and its gusts (:mod:`gcs_regulator.identify.floors`)."""
    u, hz = uniform(data, GRID_HZ, resample=True)
    acc = _derivative(u.velocity_m_s, hz)
    k0 = g * (1.0 - r.thrust_slope_ratio)
    k1 = (g - k0) / r.hover_thrust
    model = (k1 * u.thrust_norm + k0)[:, None] * rotation_e3(u.euler_rad)
    model = model - np.asarray(r.drag_per_kg_1_s, float) * u.velocity_m_s - np.array([0.0, 0.0, g])
    return u.t_s, acc - model


def flight_floors(data: FlightData, r: Identification | None):
    """The estimate's floors and the gust bound of ``data`` (:mod:`gcs_regulator.identify.floors`), the
    identified model ``r`` giving the unexplained acceleration where the log has no d̂; None
    when the log has no positions."""
    from .floors import estimate_floors

    if data.position_m is None:
        return None
    return estimate_floors(
        data.t_s,
        data.position_m,
        data.velocity_m_s,
        data.truth_position_m,
        data.truth_velocity_m_s,
        about_identified_drag(data, r),
        data.observer_bandwidth_rad_s,
        quiet=data.quiet,
        residual=acceleration_residual(data, r) if data.d_hat_m_s2 is None and r is not None else None,
    )


def about_identified_drag(data: FlightData, r: Identification | None):
    """The log's d̂ about the identified model rather than the one flown: d̂ + Δc v + Δq |v| v
    per axis, Δ the identified drag less the flown model's (a drag the flight's model lacked is
    in its d̂ as a disturbance that follows the velocity — on the identified vehicle it is not
    one).  The log's d̂ as it is without an identification or the flown model's drag."""
    d = data.d_hat_m_s2
    if d is None or r is None or data.flown_drag_per_kg is None:
        return d
    v = np.asarray(data.velocity_m_s, float)
    dc = np.asarray(r.drag_per_kg_1_s, float) - np.asarray(data.flown_drag_per_kg, float)
    dq = float(r.drag_quadratic_per_kg or 0.0) - data.flown_drag_quadratic_per_kg
    return np.asarray(d, float) + dc * v + dq * np.abs(v) * v


def loop_delay(axes: dict) -> float:
    """The roll/pitch loop's delay (s): from the measurement a setpoint answered (its stamp) to
    its effect — in this project's log the whole loop the predictor needs (docs/theory.md §7c)."""
    return float(np.mean([axes["roll"].delay_s, axes["pitch"].delay_s]))


def identify(data: FlightData, yaw: bool = True) -> Identification:
    """Every estimate from one log (see the module docstring); InputError when the log does
    not excite what is asked."""
    u, hz = axis_grid(data)
    axes = {}
    notes = []
    for k, name in enumerate(("roll", "pitch", "yaw") if yaw else ("roll", "pitch")):
        try:
            axes[name] = fit_axis(
                u.euler_rad[:, k],
                u.rates_rad_s[:, k],
                u.euler_sp_rad[:, k],
                hz,
                wrap=(k == 2),
                name=name,
                measured=u.measured,
            )
        except InputError as exc:
            if name != "yaw":
                raise
            # a mission's log seldom turns: roll, pitch and the drag are still in it
            notes.append(
                f"yaw not identified ({str(exc).removeprefix('identify: ')}); the vehicle file keeps the yaw gains it is used with"
            )
    # the thrust that acted is the one sent a loop delay earlier (the roll/pitch fits' τ); the
    # accelerations are a derivative of the velocity: on an exactly uniform grid
    tau = loop_delay(axes)
    order = np.argsort(data.t_s, kind="stable")
    acted = np.interp(
        np.asarray(data.t_s, float) - tau,
        np.asarray(data.t_s, float)[order],
        np.asarray(data.thrust_norm, float)[order],
    )
    hover, hover_hw, drag, drag_hw, vaf_z, vaf_h, slope, quadratic = fit_translational(
        *uniform(dataclasses.replace(data, thrust_norm=acted), GRID_HZ, resample=True)
    )
    if data.source != "mcap":
        notes.append(
            "the delay of an onboard log is the stack's alone (its setpoints are stamped on arrival): the link's telemetry and "
            "uplink latency come on top of it in flight — identify this project's log of a `fly --identify` flight for the loop "
            "delay `fly` predicts over"
        )
    for name, a in axes.items():
        if (
            a.rate_p_hw > MAX_RELATIVE_INTERVAL * a.rate_p_1_s
            or a.attitude_p_hw > MAX_RELATIVE_INTERVAL * a.attitude_p_1_s
        ):
            notes.append(
                f"{name}: wide intervals (attitude P {a.attitude_p_1_s:.2f} ± {a.attitude_p_hw:.2f}, rate P {a.rate_p_1_s:.2f} ± {a.rate_p_hw:.2f})"
            )
    if quadratic is None:
        notes.append(
            f"no quadratic drag: the flight never reached {QUADRATIC_DRAG_MIN_SPEED_M_S:g} m/s, below which the linear drag "
            "absorbs it (identify a faster mission's log for it)"
        )
    return Identification(
        axes,
        hover,
        hover_hw,
        drag,
        drag_hw,
        vaf_z,
        vaf_h,
        int(u.t_s.size),
        data.source,
        tuple(notes),
        *slope,
        *(quadratic or (None, 0.0)),
    )
