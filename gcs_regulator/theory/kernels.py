"""Compiled closed-loop kernels: the model's own source, compiled by numba.

The functions of :mod:`gcs_regulator.theory.model` are recompiled here from their *code objects*
with globals that point at the compiled siblings, so there is exactly one source of the
dynamics (the plain-numpy functions stay importable without numba, for linearisation,
complex steps and batches).  If numba is missing the same code runs interpreted.
"""

from __future__ import annotations

import math
import types

import numpy as np

from . import model

# The kernels below call these by name; _build() rebinds the names to the compiled versions.
from .model import (
    _DQ,
    _G,
    _M,
    _TILT,
    attitude_rhs,
    attitude_rhs_ff,
    attitude_torques,
    attitude_torques_ff,
    lift_factor,
    mix,
    quadratic_drag,
    quadratic_drag_rates,
    rotor_rhs,
    unmix,
)  # noqa: F401

#: a state component beyond this (m, m/s, rad, rad/s) means the closed loop diverged
DIVERGED_ABS = 1e7

_LOCAL = (
    "flow_into",
    "control_into",
    "lift_into",
    "linear_into",
    "rk4_stage",
    "add_wind",
    "rk4_finish",
    "closed_loop",
    "advance",
)
_ORDER = (
    "mix",
    "unmix",
    "quadratic_drag",
    "quadratic_drag_rates",
    "lift_factor",
    "rigid_body",
    "wrap_angle",
    "attitude_torques_ff",
    "attitude_torques",
    "rotor_rhs",
    "attitude_rhs_ff",
    "attitude_rhs",
)


def flow_into(w, w0, dt):
    """w = e^{S dt} w0 for stacked chains of 4 (eq. (21)), written into ``w``."""
    for c in range(w0.shape[0] // 4):
        a0 = w0[4 * c]
        a1 = w0[4 * c + 1]
        a2 = w0[4 * c + 2]
        a3 = w0[4 * c + 3]
        w[4 * c] = a0 + a1 * dt + a2 * dt * dt / 2.0 + a3 * dt * dt * dt / 6.0
        w[4 * c + 1] = a1 + a2 * dt + a3 * dt * dt / 2.0
        w[4 * c + 2] = a2 + a3 * dt
        w[4 * c + 3] = a3


def control_into(uraw, u, u_trim, K, L, x, w, u_lo, u_hi, Lq, p_design):
    """uraw = u_trim − K x + L w + Lq [q(x); d′; d″]; u = uraw limited to [u_lo, u_hi].

    The last term is the design vehicle's quadratic drag fed forward (``Lq`` = [L_d | L₁ | L₂],
    :mod:`gcs_regulator.theory.known_drag`), skipped when ``p_design`` has none."""
    cq = p_design[_DQ] / p_design[_M]
    q = quadratic_drag(x, p_design)
    for i in range(u.shape[0]):
        acc = u_trim[i]
        for k in range(x.shape[0]):
            acc -= K[i, k] * x[k]
        for k in range(w.shape[0]):
            acc += L[i, k] * w[k]
        if cq != 0.0:
            for m in range(3):
                d1, d2 = quadratic_drag_rates(cq, w[4 * m + 1], w[4 * m + 2], w[4 * m + 3])
                acc += Lq[i, m] * q[m] + Lq[i, 3 + m] * d1 + Lq[i, 6 + m] * d2
        uraw[i] = acc
        u[i] = min(max(acc, u_lo[i]), u_hi[i])


def lift_into(up, u, kind, linear, x, p_design, u_lo, u_hi):
    """up = u, but the attitude plant's thrust (the vertical force the design commands) divided
    by cos φ cos θ at x's attitude and limited again (docs/theory.md §7e); the linear plant and
    the rotor plant take u as it is."""
    for i in range(u.shape[0]):
        up[i] = u[i]
    if kind == 1 and not linear:
        up[0] = min(max(u[0] * lift_factor(x, p_design), u_lo[0]), u_hi[0])


def linear_into(out, A, B, x, u, u_trim):
    """out = A x + B (u − u_trim)."""
    for i in range(x.shape[0]):
        acc = 0.0
        for k in range(x.shape[0]):
            acc += A[i, k] * x[k]
        for k in range(u.shape[0]):
            acc += B[i, k] * (u[k] - u_trim[k])
        out[i] = acc


def rk4_stage(stage, xs, x, k1, k2, k3, h):
    """Write the RK4 stage state into ``xs``; return its time offset within the step."""
    n = x.shape[0]
    if stage == 0:
        for i in range(n):
            xs[i] = x[i]
        return 0.0
    if stage == 3:
        for i in range(n):
            xs[i] = x[i] + h * k3[i]
        return h
    kprev = k1 if stage == 1 else k2
    for i in range(n):
        xs[i] = x[i] + 0.5 * h * kprev[i]
    return 0.5 * h


def add_wind(kk, wind, mass):
    """A constant world force (N) on the stage derivative's accelerations."""
    kk[1] += wind[0] / mass
    kk[3] += wind[1] / mass
    kk[5] += wind[2] / mass


def rk4_finish(x, k1, k2, k3, k4, h):
    """x ← x + h/6 (k1 + 2 k2 + 2 k3 + k4)."""
    for i in range(x.shape[0]):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])


def closed_loop(
    x0,
    p,
    kind,
    linear,
    A,
    B,
    K,
    L,
    u_trim,
    u_lo,
    u_hi,
    seg_t,
    w0s,
    steps,
    hold_every,
    delay_steps,
    wind,
    record_every,
    out_t,
    out_x,
    out_u,
    out_uraw,
    out_sat,
    out_j,
    use_dm,
    Ld,
    Av,
    Bv,
    lam,
    freeze_tilt,
    noise_m,
    noise_seed,
    p_design,
    Lq,
):
    """Fixed-step RK4 of the hybrid closed loop (eq. (26)–(29)); jumps land on step boundaries.

    ``kind`` 0 = rotor plant, 1 = attitude plant.  ``linear`` integrates ẋ = A x + B (u − u_trim)
    instead of the nonlinear model.  ``hold_every`` = 0: continuous control evaluated at every
    RK4 stage; k > 0: sample-and-hold, u computed every k steps from the state
    ``delay_steps`` steps old.  Segment j spans ``steps[j]`` steps of (seg_t[j+1]−seg_t[j])/steps[j].
    Writes every ``record_every``-th step into the ``out_*`` arrays; returns the count written
    and whether the run diverged (a state not finite or beyond ``DIVERGED_ABS``: it stops there).

    ``use_dm`` (sample-and-hold only) adds the internal model of constant disturbances as
    ``fly`` runs it (docs/theory.md §7): at each control sample the residual acceleration
    r = Δv/Δt − ½(Av(x_prev + x) + 2 Bv(u_prev − u_trim)) moves d̂ by (1 − e^{−λΔt})(r − d̂),
    held while an input was at its limit or the tilt beyond ``freeze_tilt`` (rad), and
    u = u_trim − K x + L w + Ld d̂ (+ the known drag's feed-forward, always: ``control_into``;
    its q(x) is in the prediction of r too, so d̂ is what is left).  ``p_design`` is the design
    vehicle's parameters (``p`` the simulated one's); with ``linear`` give one without quadratic
    drag (the linear plant has none to cancel).  ``noise_m`` > 0 (sample-and-hold): the measured positions
    carry white Gaussian noise of that σ, from a generator seeded with ``noise_seed`` (numba's
    is per thread: the same seed gives the same run on every engine).
    """
    # long: one compiled (numba) kernel: a call per step costs more than the step
    n = x0.shape[0]
    x = x0.copy()
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xs = np.empty(n)
    u = u_trim.copy()
    uraw = u_trim.copy()
    up = u_trim.copy()  # what the plant is given: u, the attitude plant's thrust divided by cos tilt
    w = np.empty(w0s.shape[1])
    nh = delay_steps + 1
    hist = np.empty((nh, n))
    for i in range(nh):
        hist[i] = x0
    mass = p[_M]
    n_seg = steps.shape[0]
    k = 0
    rec = 0
    dhat = np.zeros(3)
    x_prev = x0.copy()
    u_prev = u_trim.copy()
    t_prev = -1.0
    frozen = True
    xn = x0.copy()
    if noise_m > 0.0:
        np.random.seed(noise_seed)
    for j in range(n_seg):
        t0 = seg_t[j]
        h = (seg_t[j + 1] - t0) / steps[j]
        w0 = w0s[j]
        for s in range(steps[j] + (1 if j == n_seg - 1 else 0)):
            t = t0 + s * h
            dt = s * h
            flow_into(w, w0, dt)
            xm = hist[(k + 1) % nh] if delay_steps > 0 else x
            if noise_m > 0.0 and hold_every > 0 and k % hold_every == 0:
                for m in range(n):
                    xn[m] = xm[m]
                for m in range(3):
                    xn[2 * m] += np.random.normal(0.0, noise_m)
                xm = xn
            if hold_every == 0 or k % hold_every == 0:
                if use_dm:
                    dtc = t - t_prev
                    if t_prev >= 0.0 and dtc > 0.0 and not frozen:
                        q0 = quadratic_drag(x_prev, p_design)
                        q1 = quadratic_drag(xm, p_design)
                        for i in range(3):
                            pred = 0.5 * (q0[i] + q1[i])
                            for m in range(n):
                                pred += 0.5 * Av[i, m] * (x_prev[m] + xm[m])
                            for m in range(u.shape[0]):
                                pred += Bv[i, m] * (u_prev[m] - u_trim[m])
                            r = (xm[2 * i + 1] - x_prev[2 * i + 1]) / dtc - pred
                            dhat[i] += (1.0 - math.exp(-lam[i] * dtc)) * (r - dhat[i])
                control_into(uraw, u, u_trim, K, L, xm, w, u_lo, u_hi, Lq, p_design)
                if use_dm:
                    for i in range(u.shape[0]):
                        for m in range(3):
                            uraw[i] += Ld[i, m] * dhat[m]
                        u[i] = min(max(uraw[i], u_lo[i]), u_hi[i])
                lift_into(up, u, kind, linear, xm, p_design, u_lo, u_hi)
                if use_dm:
                    frozen = False
                    for i in range(u.shape[0]):
                        if u[i] != uraw[i]:
                            frozen = True
                    if up[0] >= u_hi[0] or up[0] <= u_lo[0]:
                        frozen = True
                    if math.acos(min(max(math.cos(xm[6]) * math.cos(xm[8]), -1.0), 1.0)) > freeze_tilt:
                        frozen = True
                    if kind == 1 and math.sqrt(u[1] * u[1] + u[2] * u[2]) > p[_TILT]:
                        frozen = True
                    for m in range(n):
                        x_prev[m] = xm[m]
                    for m in range(u.shape[0]):
                        u_prev[m] = u[m]
                    t_prev = t
            if k % record_every == 0:
                out_t[rec] = t
                out_x[rec] = x
                out_u[rec] = up
                out_uraw[rec] = uraw
                out_j[rec] = j
                if kind == 1:
                    th, tx, ty, tz = attitude_torques(x, up, p)
                    _, sat = unmix(th, tx, ty, tz, p)
                    out_sat[rec] = sat
                else:
                    out_sat[rec] = 0
                    for i in range(u.shape[0]):
                        if u[i] != uraw[i]:
                            out_sat[rec] += 1
                rec += 1
            if s == steps[j]:
                break
            # RK4 stages; continuous control re-evaluates u at each stage
            for stage in range(4):
                ts = rk4_stage(stage, xs, x, k1, k2, k3, h)
                kk = k1 if stage == 0 else (k2 if stage == 1 else (k3 if stage == 2 else k4))
                if hold_every == 0:
                    flow_into(w, w0, dt + ts)
                    control_into(uraw, u, u_trim, K, L, xs, w, u_lo, u_hi, Lq, p_design)
                    lift_into(up, u, kind, linear, xs, p_design, u_lo, u_hi)
                if linear:
                    linear_into(kk, A, B, xs, up, u_trim)
                elif kind == 0:
                    rotor_rhs(xs, up, p, kk)
                else:
                    attitude_rhs(xs, up, p, kk)
                add_wind(kk, wind, mass)
            rk4_finish(x, k1, k2, k3, k4, h)
            k += 1
            if delay_steps > 0:
                hist[k % nh] = x
            for i in range(n):  # the whole state: angles and rates diverge too
                if not np.isfinite(x[i]) or abs(x[i]) > DIVERGED_ABS:
                    return rec, True
    return rec, False


def advance(x, v, ff, attitude_on, armed, p, h, n_steps, ground_z, wind):
    """The built-in vehicle's physics: ``n_steps`` RK4 steps of the attitude plant, in place.

    ``v = [thrust_n, roll_sp, pitch_sp, yaw_sp]`` (FLU) and body-rate feed-forward ``ff``
    held over the steps.  Disarmed, the motors are off (zero rotor speeds: it falls).
    Ground contact at ``z = ground_z``: the vehicle cannot go below it; while the thrust is
    below 0.9 of its weight it rests there (velocity, tilt and rates zero), above that it is
    light on its skids and may tilt and slide off.  ``wind`` is a constant world
    force (N).  Returns the number of saturated rotors at the last step.
    """
    n = x.shape[0]
    k1 = np.empty(n)
    k2 = np.empty(n)
    k3 = np.empty(n)
    k4 = np.empty(n)
    xs = np.empty(n)
    u0 = np.zeros(4)
    mass = p[_M]
    sat = 0
    for _ in range(n_steps):
        for stage in range(4):
            rk4_stage(stage, xs, x, k1, k2, k3, h)
            kk = k1 if stage == 0 else (k2 if stage == 1 else (k3 if stage == 2 else k4))
            if armed:
                attitude_rhs_ff(xs, v, ff[0], ff[1], ff[2], attitude_on, p, kk)
            else:
                rotor_rhs(xs, u0, p, kk)
            add_wind(kk, wind, mass)
        rk4_finish(x, k1, k2, k3, k4, h)
        if x[4] <= ground_z and x[5] <= 0.0:
            thrust_up = 0.0
            if armed:
                th, tx, ty, tz = attitude_torques_ff(x, v, ff[0], ff[1], ff[2], attitude_on, p)
                uu, sat = unmix(th, tx, ty, tz, p)
                thrust_up, _, _, _, _ = mix(uu, p)
            x[4] = ground_z
            x[5] = 0.0
            if thrust_up < 0.9 * p[_M] * p[_G]:
                # resting on the ground: friction stops it and it sits level
                x[1] = 0.0
                x[3] = 0.0
                x[6] = 0.0
                x[7] = 0.0
                x[8] = 0.0
                x[9] = 0.0
                x[11] = 0.0
    if armed:
        th, tx, ty, tz = attitude_torques_ff(x, v, ff[0], ff[1], ff[2], attitude_on, p)
        _, sat = unmix(th, tx, ty, tz, p)
    return sat


def _build():
    g = dict(vars(model))
    g.update(np=np, math=math, DIVERGED_ABS=DIVERGED_ABS)
    funcs = {}
    try:
        import numba
    except ImportError:  # pragma: no cover - numba is a dependency; stay usable without it
        numba = None
    here = globals()
    for name in _ORDER + _LOCAL:
        f = getattr(model, name) if name in _ORDER else here[name]
        nf = types.FunctionType(f.__code__, g, name, f.__defaults__, f.__closure__)
        g[name] = numba.njit(nogil=True, cache=True)(nf) if numba is not None else nf
        funcs[name] = g[name]
    return funcs


_COMPILED: dict | None = None


def compiled() -> dict:
    """The compiled kernels (built on first use; numba compiles on the first call)."""
    global _COMPILED
    if _COMPILED is None:
        _COMPILED = _build()
    return _COMPILED
