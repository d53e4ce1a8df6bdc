"""Closed-loop hybrid simulation (eq. (26)–(29)) on the linear or the nonlinear model.

u = u0 − K x + L w with the exosystem jumping exactly at the segment times (every segment
is an integer number of RK4 steps, so a jump lands on a step boundary); optional
sample-and-hold control and a pure measurement delay, as a MAVLink link has.  After the
last segment the exosystem holds the final waypoint (hover) for ``hold_s``.  Pure: arrays
in, arrays out.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..theory.design import Design
from ..theory.known_drag import known_drag
from ..theory.model import lift_factor
from ..mission.core import Mission
from ..theory.vehicle import Vehicle


@dataclass(frozen=True)
class SimResult:
    """Arrays of one closed-loop run (row k is time t_s[k]); model frame."""

    t_s: np.ndarray  # (T,)
    x: np.ndarray  # (T, 12)
    w: np.ndarray  # (T, 16)
    segment: np.ndarray  # (T,) 0-based segment index; n_segments while holding the last waypoint
    tau: np.ndarray  # (T,) timer of eq. (26)
    u: np.ndarray  # (T, 4) applied (limited) input: the attitude plant's thrust as the body's (§7e)
    u_unclipped: np.ndarray  # (T, 4) the regulator's (its thrust the vertical force)
    saturated: np.ndarray  # (T,) number of saturated actuators
    error: np.ndarray  # (T, 4) ε = C x − Q w
    jump_times_s: np.ndarray = field(repr=False)
    model: str = "nonlinear"
    diverged: bool = False

    @property
    def error_norm(self) -> np.ndarray:
        """‖ε‖ over x, y, z (and ψ: the regulated outputs), (T,)."""
        return np.linalg.norm(self.error, axis=1)

    @property
    def position_error_norm(self) -> np.ndarray:
        return np.linalg.norm(self.error[:, :3], axis=1)

    def arrival_time(self, eps_s: float, segment: int = 0) -> float:
        """Last time within ``segment`` (0-based) at which ‖ε‖ ≥ ε_s, measured from its jump."""
        t0, t1 = self.jump_times_s[segment], self.jump_times_s[segment + 1]
        sel = (self.t_s >= t0) & (self.t_s < t1)
        e = self.error_norm[sel]
        idx = np.nonzero(e >= eps_s)[0]
        if idx.size == 0:
            return 0.0
        i = idx[-1]
        ts = self.t_s[sel]
        if i + 1 < e.size:  # linear interpolation of the crossing
            a, b = e[i], e[i + 1]
            return float(ts[i] + (a - eps_s) / (a - b) * (ts[i + 1] - ts[i]) - t0)
        return float(ts[i] - t0)

    def waypoint_errors(self) -> np.ndarray:
        """Position error (m) at each waypoint time after the start (left limit at each jump)."""
        out = []
        for tj in self.jump_times_s[1:]:
            k = int(np.searchsorted(self.t_s, tj - 1e-9))
            k = min(k, self.t_s.size - 1)
            out.append(float(self.position_error_norm[k]))
        return np.array(out)

    @property
    def peak_tilt_rad(self) -> float:
        from ..theory.model import tilt_angle

        return float(np.max(tilt_angle(self.x.T)))


def _schedule(t_jumps: np.ndarray, dt: float) -> np.ndarray:
    return np.maximum(np.ceil(np.diff(t_jumps) / dt - 1e-9).astype(np.int64), 1)


#: the observer holds its estimate beyond this tilt, as ``fly`` does (its linear prediction is off there)
FREEZE_TILT_RAD = float(np.radians(15.0))


def simulate(
    mission: Mission,
    design: Design,
    start_state=None,
    *,
    model: str = "nonlinear",
    dt: float = 1e-3,
    hold_s: float = 0.0,
    control_rate_hz: float | None = None,
    delay_s: float = 0.0,
    vehicle: Vehicle | None = None,
    wind_force_n=(0.0, 0.0, 0.0),
    record_every: int = 1,
    method: str = "rk4",
    rtol: float = 1e-10,
    atol: float = 1e-10,
    n_segments: int | None = None,
    disturbance_model=None,
    position_noise_m: float = 0.0,
    noise_seed: int = 0,
) -> SimResult:
    """Run the hybrid closed loop of eq. (26)–(29).

    Parameters
    ----------
    model : "linear" | "nonlinear"
        The plant integrated: ẋ = A x + B (u − u0), or the design plant's nonlinear f with
        its limits (rotor speeds in [0, limit]; thrust in [0, max] and the attitude plant's
        own tilt and rotor clipping).
    dt : float
        RK4 step (s); each segment gets ceil(T_j/dt) equal steps so jumps hit boundaries.
    control_rate_hz, delay_s : optional
        Sample-and-hold rate of the control and a pure delay of the measured state.
    vehicle : Vehicle, optional
        The simulated vehicle if it differs from the design's (parameter perturbations).
    n_segments : int, optional
        Simulate only the first ``n_segments`` segments (no hover hold then).
    disturbance_model : DisturbanceModel, optional
        Fly the regulator with the internal model of constant disturbances and its sampled
        observer, as ``fly`` does (u += L_d d̂; needs ``control_rate_hz``).  With or without it
        the design vehicle's quadratic drag is fed forward (:mod:`gcs_regulator.theory.known_drag`) and
        the attitude plant's thrust sent as the body's (docs/theory.md §7e), as ``fly`` does.
    position_noise_m, noise_seed : optional
        White Gaussian noise (σ, m) on the measured positions at each control sample, seeded.
    method : "rk4" | "solve_ivp"
        ``solve_ivp`` (DOP853, segment by segment: the jumps are its events) cross-checks RK4;
        continuous control only.
    """
    # long: the compiled kernel's inputs prepared and its outputs unpacked: one call
    if model not in ("linear", "nonlinear"):
        raise ValueError(f"model must be 'linear' or 'nonlinear', got {model!r}")
    plant = design.plant
    veh = vehicle or plant.vehicle
    p = veh.as_array()
    exo = mission.exosystem()
    x0 = np.asarray(mission.start_or_first_waypoint() if start_state is None else start_state, float)
    t_j = np.asarray(exo.t_jumps_s, float)
    if n_segments is not None:
        t_j = t_j[: n_segments + 1]
        exo = type(exo)(t_j, exo.w0[:n_segments], exo.w_hold)
        hold_s = 0.0
    seg_t, w0s = t_j, exo.w0
    if hold_s > 0:  # the turn-back's pieces (while the hold lasts), then the hover
        keep = exo.back_starts_s < hold_s
        ends = np.minimum(np.r_[exo.back_starts_s[1:], exo.back_s][keep], hold_s)
        tail_t, tail_w = list(ends), list(exo.w_back[keep])
        if hold_s > exo.back_s:
            tail_t.append(hold_s)
            tail_w.append(exo.w_hold)
        seg_t, w0s = np.r_[t_j, t_j[-1] + np.array(tail_t)], np.vstack([exo.w0, np.array(tail_w)])
    kind = 0 if plant.name == "rotor" else 1
    if kind == 0:
        u_lo, u_hi = np.zeros(4), np.full(4, veh.rotor_limit_rad_s)
    else:
        u_lo = np.array([0.0, -np.inf, -np.inf, -np.inf])
        u_hi = np.array([veh.max_thrust_n, np.inf, np.inf, np.inf])
    if model == "linear":
        u_lo, u_hi = np.full(4, -np.inf), np.full(4, np.inf)
    wind = np.asarray(wind_force_n, float)
    if method == "solve_ivp":
        t, x, u = _solve_ivp(
            plant, p, model, design, seg_t, w0s, x0, u_lo, u_hi, wind, dt * record_every, rtol, atol
        )
        uraw, sat, j = (
            u,
            np.zeros(len(t), np.int64),
            np.clip(np.searchsorted(seg_t, t, side="right") - 1, 0, len(w0s) - 1),
        )
        n = len(t)
        blew_up = bool(n and t[-1] < seg_t[-1] - 1e-6)  # solve_ivp stopped early
    else:
        steps = _schedule(seg_t, dt)
        hold_every = 0
        if control_rate_hz:
            hold_every = max(int(round(1.0 / (control_rate_hz * dt))), 1)
        delay_steps = int(round(delay_s / dt))
        total = int(steps.sum()) + 1
        n_rec = total // record_every + 2
        t = np.empty(n_rec)
        x = np.empty((n_rec, 12))
        u = np.empty((n_rec, 4))
        uraw = np.empty((n_rec, 4))
        sat = np.empty(n_rec, np.int64)
        j = np.empty(n_rec, np.int64)
        from ..theory.kernels import compiled

        dm = disturbance_model
        if dm is not None and not hold_every:
            raise ValueError("the disturbance model's observer is sampled: give control_rate_hz")
        vel = [1, 3, 5]
        Ld = np.ascontiguousarray(dm.L_d if dm is not None else np.zeros((4, 3)))
        Av = np.ascontiguousarray(plant.A[vel])
        Bv = np.ascontiguousarray(plant.B[vel])
        # the known quadratic drag fed forward (none to cancel on the linear plant)
        drag = known_drag(design) if model != "linear" else None
        Lq = np.ascontiguousarray(drag.stacked if drag is not None else np.zeros((plant.B.shape[1], 9)))
        p_design = (
            plant.vehicle.as_array()
            if drag is not None
            else plant.vehicle.replace(drag_quadratic_n_s2_m2=0.0).as_array()
        )
        lam = np.ascontiguousarray(
            np.asarray(dm.bandwidth_rad_s if dm is not None else np.ones(3), float) * np.ones(3)
        )
        n, blew_up = compiled()["closed_loop"](
            x0,
            p,
            kind,
            model == "linear",
            *(np.ascontiguousarray(a) for a in (plant.A, plant.B, design.K, design.L, plant.u_trim)),
            u_lo,
            u_hi,
            seg_t,
            w0s,
            steps,
            hold_every,
            delay_steps,
            wind,
            record_every,
            t,
            x,
            u,
            uraw,
            sat,
            j,
            dm is not None,
            Ld,
            Av,
            Bv,
            lam,
            FREEZE_TILT_RAD,
            float(position_noise_m),
            int(noise_seed),
            p_design,
            Lq,
        )
    t, x, u, uraw, sat, j = t[:n], x[:n], u[:n], uraw[:n], sat[:n], j[:n]
    # w and τ from the closed form, with the left limit at jumps of the last recorded point
    w = w0s[j].copy()
    dtau = t - seg_t[j]
    from ..theory.exosystem import flow

    w = flow(w, dtau)
    dur = np.diff(seg_t)[np.minimum(j, len(seg_t) - 2)]
    tau = np.clip(dtau / dur, 0.0, 1.0)
    seg_idx = j.copy()
    err = x @ plant.C.T - w @ design.Q.T
    diverged = bool(blew_up) or not np.all(np.isfinite(x))
    return SimResult(t, x, w, seg_idx, tau, u, uraw, sat, err, t_j, model, diverged)


def _solve_ivp(plant, p, model, design, seg_t, w0s, x0, u_lo, u_hi, wind, dt_out, rtol, atol):
    from scipy.integrate import solve_ivp

    from ..theory.exosystem import flow

    m = p[3]
    drag = known_drag(design) if model != "linear" else None
    lifted = model != "linear" and plant.name != "rotor"
    design_p = plant.vehicle.as_array()
    ts, xs, us = [], [], []
    x = x0.copy()
    for j in range(len(seg_t) - 1):
        t0, t1 = seg_t[j], seg_t[j + 1]
        w0 = w0s[j]

        def control(t, xx):
            w = flow(w0, t - t0)
            u = plant.u_trim - design.K @ xx + design.L @ w
            u = np.clip(u if drag is None else u + drag.input(xx, w), u_lo, u_hi)
            if lifted:  # the attitude plant's thrust, divided by cos tilt (docs/theory.md §7e)
                u[0] = min(max(u[0] * lift_factor(xx, design_p), u_lo[0]), u_hi[0])
            return u

        def rhs(t, xx):
            u = control(t, xx)
            if model == "linear":
                d = plant.A @ xx + plant.B @ (u - plant.u_trim)
            else:
                d = np.empty(12)
                plant.rhs(xx, u, p, d)
            d[[1, 3, 5]] += wind / m
            return d

        n = max(int(round((t1 - t0) / dt_out)), 1)
        te = np.linspace(t0, t1, n + 1)
        sol = solve_ivp(rhs, (t0, t1), x, method="DOP853", t_eval=te, rtol=rtol, atol=atol)
        last = j == len(seg_t) - 2
        sl = slice(None) if last else slice(None, -1)
        ts.append(sol.t[sl])
        xs.append(sol.y.T[sl])
        us.append(np.array([control(tt, xx) for tt, xx in zip(sol.t[sl], sol.y.T[sl])]))
        x = sol.y[:, -1]
    return np.concatenate(ts), np.vstack(xs), np.vstack(us)


@dataclass(frozen=True)
class MonteCarloResult:
    """Per-run summaries of :func:`monte_carlo` (arrays over runs)."""

    start_states: np.ndarray
    arrival_s: np.ndarray  # segment 1: last time ‖ε‖ ≥ ε_s (nan if never below)
    final_error_m: np.ndarray  # ‖ε‖ at the end
    peak_tilt_rad: np.ndarray
    saturated: np.ndarray  # any actuator saturation
    diverged: np.ndarray

    @property
    def tracked(self) -> np.ndarray:
        return ~self.diverged & np.isfinite(self.arrival_s)


def monte_carlo(
    mission: Mission,
    design: Design,
    start_states,
    *,
    n_segments: int | None = 1,
    dt: float = 1e-3,
    mass_scale=None,
    inertia_scale=None,
    wind_force_n=None,
    workers: int = 2,
    progress=None,
    record_every: int = 10,
) -> MonteCarloResult:
    """Many nonlinear runs (start states, optional mass/inertia scales and constant wind).

    Runs go to a thread pool: the compiled kernel releases the GIL, so two workers use both
    cores.  ``progress(done, total)``, when given, is called after every run (the CLI draws
    its progress line from it).
    """
    from concurrent.futures import ThreadPoolExecutor

    starts = np.atleast_2d(np.asarray(start_states, float))
    n = len(starts)
    ms = np.ones(n) if mass_scale is None else np.broadcast_to(np.asarray(mass_scale, float), (n,))
    js = np.ones(n) if inertia_scale is None else np.broadcast_to(np.asarray(inertia_scale, float), (n,))
    wf = (
        np.zeros((n, 3)) if wind_force_n is None else np.broadcast_to(np.asarray(wind_force_n, float), (n, 3))
    )
    base = design.plant.vehicle
    eps_s = mission.permissible_error_m
    simulate(mission, design, starts[0], dt=max(dt, 0.05), n_segments=1)  # compile once, outside the pool

    def one(i: int):
        veh = base
        if ms[i] != 1.0 or js[i] != 1.0:
            veh = base.replace(
                mass_kg=base.mass_kg * ms[i],
                inertia_xx_kg_m2=base.inertia_xx_kg_m2 * js[i],
                inertia_yy_kg_m2=base.inertia_yy_kg_m2 * js[i],
                inertia_zz_kg_m2=base.inertia_zz_kg_m2 * js[i],
            )
        r = simulate(
            mission,
            design,
            starts[i],
            dt=dt,
            vehicle=veh,
            wind_force_n=wf[i],
            n_segments=n_segments,
            record_every=record_every,
        )
        e = r.error_norm
        below = e[-1] < eps_s
        return (
            r.arrival_time(eps_s) if below and not r.diverged else np.nan,
            float(e[-1]),
            r.peak_tilt_rad,
            bool(np.any(r.saturated > 0)),
            r.diverged or not np.all(np.isfinite(e)),
        )

    with ThreadPoolExecutor(max_workers=max(1, workers)) as pool:
        rows = []
        for row in pool.map(one, range(n)):
            rows.append(row)
            if progress:
                progress(len(rows), n)
    a = np.array(rows, dtype=object)
    return MonteCarloResult(
        starts,
        a[:, 0].astype(float),
        a[:, 1].astype(float),
        a[:, 2].astype(float),
        a[:, 3].astype(bool),
        a[:, 4].astype(bool),
    )
