"""The loop as flown (gcs_regulator.verdict.flown) against an independent simulation of fly's loop.

The independent simulation runs fly's own estimators and predictor (VelocityBiasEstimator,
DisturbanceObserver, LoopPredictor, disturbance.control) sample by sample on the design's
linear plant, propagated by matrix exponentials over a fine grid — none of flown.py's matrices.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla

from gcs_regulator.verdict import flown
from gcs_regulator.verdict.check import _disturbance_model, run_check
from gcs_regulator.theory.design import flight_design
from gcs_regulator.theory.disturbance import (
    DisturbanceObserver,
    VelocityBiasEstimator,
    box_vertices,
    control,
    disturbance_input,
    model_acceleration,
)
from gcs_regulator.theory.dwell import Modes
from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.verdict.predictor import LoopPredictor

RATE_HZ, DELAY_S, SUBSTEPS = 50.0, 0.03, 10


@pytest.fixture(scope="module")
def hop():
    m = load_mission("missions/short_hop.toml")
    v = m.vehicle.replace(loop_delay_s=DELAY_S)
    m = m.__class__(**{**m.__dict__, "vehicle": v})
    d = flight_design(v)
    dm = _disturbance_model(d, m.design.estimator_bandwidth_rad_s)
    return m, d, dm


def fly_linear(
    m, d, dm, x0, t_end_s, dbar=np.zeros(3), gust=None, rate_hz=RATE_HZ, delay_s=DELAY_S, noise=None
):
    """fly's loop on the linear plant: the measured error C x^m − Q w(t) at every sample.
    ``gust(k, s)`` (3,) the gust over part s of period k; ``noise(k)`` (6,) the estimate's noise
    at sample k (position x y z, velocity x y z), added to what the loop measures."""
    A, B, C, Q = d.plant.A, d.plant.B, d.plant.C, d.Q
    n, mm = B.shape
    E = disturbance_input(n)
    h = 1.0 / rate_hz
    ds = h / SUBSTEPS
    big = np.zeros((n + mm + 3, n + mm + 3))
    big[:n, :n], big[:n, n : n + mm], big[:n, n + mm :] = A, B, E
    Fd = sla.expm(big * ds)
    phi, gam, gam_e = Fd[:n, :n], Fd[:n, n : n + mm], Fd[:n, n + mm :]
    exo = m.exosystem()
    pred = LoopPredictor.for_design(d, delay_s) if delay_s > 0 else None
    obs = DisturbanceObserver(dm, model_acceleration(d), held_input=pred.mean_input if pred else None)
    vb = VelocityBiasEstimator(m.design.velocity_bias_bandwidth_rad_s)
    x = np.array(x0, float)
    sent = []  # (acts from, u − u0)
    errors = []
    for k in range(int(round(t_end_s * rate_hz)) + 1):
        t = k * h
        xm = x.copy()
        if noise is not None:
            nu = noise(k)
            xm[[0, 2, 4]] += nu[:3]
            xm[[1, 3, 5]] += nu[3:]
        xc = vb.correct(t, xm)
        dh = obs.update(t, xc)
        if pred is not None:
            xp, wp = pred.predict(t, xc, dh), exo(np.array([t + delay_s]))[0]
        else:
            xp, wp = xc, exo(np.array([t]))[0]
        u = control(d, dm, xp, wp, dh)
        obs.applied(t, xc, u)
        if pred is not None:
            pred.applied(t, u)
        sent.append((t + delay_s, u - d.plant.u_trim))
        errors.append(C @ xm - Q @ exo(np.array([t]))[0])
        for s in range(SUBSTEPS):
            ts = t + s * ds + 1e-9
            v = next((uv for ta, uv in reversed(sent) if ta <= ts), np.zeros(mm))
            g = np.zeros(3) if gust is None else gust(k, s)
            x = phi @ x + gam @ v + gam_e @ (dbar + g)
    return np.arange(len(errors)) * h, np.array(errors)


def test_sampled_robust_dwell_time_is_the_simulated_loops_last_crossing(hop):
    """Every vertex of the box flown: the last crossing of ε_s is at most the check's sampled
    robust dwell time and within one period of it."""
    m, d, dm = hop
    rep = run_check(m, d, rate_hz=RATE_HZ)
    seg = rep.segments[0]
    assert rep.flown.loop_delay_s == pytest.approx(DELAY_S)
    eps = m.permissible_error_m
    last = 0.0
    for v in box_vertices(m.design.disturbance_m_s2):
        t, e = fly_linear(m, d, dm, rep.start_state, seg.t_end_s, dbar=v)
        nrm = np.linalg.norm(e, axis=1)
        above = np.nonzero(nrm >= eps)[0]
        if len(above):
            k = above[-1]
            # the crossing between sample k (above) and k + 1 (below), linearly interpolated
            a, b = nrm[k], nrm[k + 1]
            last = max(last, t[k] + (a - eps) / (a - b) * (t[k + 1] - t[k]))
    assert last > 1.0  # the box matters here
    assert last <= seg.dwell_time_robust_sampled_s + 1e-9
    assert seg.dwell_time_robust_sampled_s - last <= 1.0 / RATE_HZ + 1e-9
    # and the sampled, delayed loop is measurably slower than the continuous one
    assert seg.dwell_time_robust_sampled_s > seg.dwell_time_exact_s


def test_every_segments_robust_dwell_time_is_the_simulated_loops_last_crossing_through_the_jumps(hop):
    """The whole mission flown at every vertex of the box, through every jump: each segment's
    last crossing of ε_s on its own samples is at most the check's sampled robust dwell time of
    that segment and within one period of it (its start the flight's own state at the jump)."""
    m, d, dm = hop
    rep = run_check(m, d, rate_hz=RATE_HZ)
    eps, h = m.permissible_error_m, 1.0 / RATE_HZ
    last = np.zeros(len(rep.segments))
    ends = rep.segments[-1].t_end_s
    for v in box_vertices(m.design.disturbance_m_s2):
        t, e = fly_linear(m, d, dm, rep.start_state, ends, dbar=v)
        nrm = np.linalg.norm(e, axis=1)
        for j, seg in enumerate(rep.segments):
            own = np.nonzero((t >= seg.t_start_s - 1e-9) & (t < seg.t_end_s - 1e-9))[0]
            above = own[nrm[own] >= eps]
            if len(above):
                last[j] = max(last[j], t[above[-1]] + h - seg.t_start_s)
    judged = 0
    for j, seg in enumerate(rep.segments):
        robust = seg.dwell_time_robust_sampled_s
        if not robust < seg.t_end_s - seg.t_start_s:
            continue  # settles only on its continuation past the waypoint, which is never flown
        judged += 1
        assert last[j] <= robust + 1e-9, (j, last[j], robust)
        assert robust - last[j] <= h + 1e-9, (j, last[j], robust)
    assert judged >= 2  # later segments, after their jumps, not only the first


def test_continuous_limit_of_the_sampled_loop(hop):
    """At 1 kHz without delay the loop as flown is the continuous loop: the same robust time."""
    m, d, dm = hop
    m0 = m.__class__(**{**m.__dict__, "vehicle": m.vehicle.replace(loop_delay_s=0.0)})
    rep = run_check(m0, flight_design(m0.vehicle), rate_hz=1000.0)
    for s in rep.segments:
        assert s.dwell_time_robust_sampled_s == pytest.approx(s.dwell_time_robust_s, abs=2e-3)


def test_delay_term_in_the_continuous_error_system(hop):
    """docs/theory.md §7c: with the predictor the robust error system carries
    −B (L_d − K Φ_E(τ)) e^{Λτ} d̃; the sampled loop (exact, independent of that derivation)
    lands within a period of it."""
    m, d, dm = hop
    rep = run_check(m, d, rate_hz=RATE_HZ)
    s = rep.segments[0]
    m0 = m.__class__(**{**m.__dict__, "vehicle": m.vehicle.replace(loop_delay_s=0.0)})
    s0 = run_check(m0, d, rate_hz=None).segments[0]
    assert s.dwell_time_robust_s > s0.dwell_time_robust_s + 0.05  # the delay costs time
    assert abs(s.dwell_time_robust_sampled_s - s.dwell_time_robust_s) <= 1.5 / RATE_HZ


def test_gust_bound_is_reached_by_the_bang_bang_gust(hop):
    """The bang-bang gust built from the kernel's signs, flown in the independent simulation,
    reaches the x-axis worst case within 1 %."""
    m, d, dm = hop
    loop = flown.sampled_loop(d, dm, RATE_HZ, DELAY_S, m.design.velocity_bias_bandwidth_rad_s)
    g = np.array([0.2, 0.15, 0.1])
    kern = flown.kernels(loop, g, np.zeros(6))
    K = 400  # periods of gust history (the kernel has decayed by then)
    k0 = loop.dbar_start
    F, Cz = loop.F_loop, loop.C_z[:, :k0]
    signs = np.zeros((K, SUBSTEPS, 3))
    R = [loop.gust[s][:k0] for s in range(SUBSTEPS)]
    for ell in range(K):  # a gust ell + 1 periods before the last sample
        for s in range(SUBSTEPS):
            signs[K - 1 - ell, s] = np.sign(Cz[0] @ R[s])
            R[s] = F @ R[s]
    x0 = np.array(m.start_or_first_waypoint(), float)
    hold = m.__class__(**{**m.__dict__, "times_s": np.array([0.0, 100.0, 200.0])})  # fly long, straight on
    _, e = fly_linear(hold, d, dm, x0, K / RATE_HZ, gust=lambda k, s: g * signs[k, s] if k < K else 0 * g)
    total = e[K, 0] - fly_linear(hold, d, dm, x0, K / RATE_HZ)[1][K, 0]  # the gust's part only
    assert abs(total) == pytest.approx(kern.gust_m[0], rel=0.01)
    assert abs(total) <= kern.gust_m[0] * (1 + 1e-9)


def test_drift_bound_is_reached_by_the_bang_bang_drift(hop):
    """A disturbance drifting at ±r, its changes r sign(S_m) from the step response's signs,
    flown in the independent simulation: the x error reaches the drift's worst case within 1 %
    (the loop rejects a constant, so only the rate counts); the plain regulator holds no drift."""
    m, d, dm = hop
    loop = flown.sampled_loop(d, dm, RATE_HZ, DELAY_S, m.design.velocity_bias_bandwidth_rad_s)
    r = np.array([0.05, 0.04, 0.03])
    kern = flown.kernels(loop, np.zeros(3), np.zeros(6), r)
    K = 400
    k0 = loop.dbar_start
    F, Cz = loop.F_loop, loop.C_z[:, :k0]
    h_age = np.zeros((K * SUBSTEPS, 3))  # the x row of the gust kernel, by age (newest part first)
    R = [loop.gust[s][:k0] for s in range(SUBSTEPS)]
    for ell in range(K):
        for s in range(SUBSTEPS):
            h_age[ell * SUBSTEPS + SUBSTEPS - 1 - s] = Cz[0] @ R[s]
            R[s] = F @ R[s]
    steps = r * (1.0 / RATE_HZ / SUBSTEPS) * np.sign(np.cumsum(h_age, axis=0))
    delta_age = np.cumsum(steps[::-1], axis=0)[
        ::-1
    ]  # δ at age n: the changes since, from 0 before the flight
    x0 = np.array(m.start_or_first_waypoint(), float)
    hold = m.__class__(**{**m.__dict__, "times_s": np.array([0.0, 100.0, 200.0])})

    def drift(k, s):
        return delta_age[(K - 1 - k) * SUBSTEPS + SUBSTEPS - 1 - s] if k < K else 0 * r

    total = (
        fly_linear(hold, d, dm, x0, K / RATE_HZ, gust=drift)[1][K, 0]
        - fly_linear(hold, d, dm, x0, K / RATE_HZ)[1][K, 0]
    )
    assert abs(total) == pytest.approx(kern.drift_m[0], rel=0.01)
    assert abs(total) <= kern.drift_m[0] * (1 + 1e-9)
    plain = flown.sampled_loop(d, None, RATE_HZ, DELAY_S, None)
    assert np.all(np.isinf(flown.kernels(plain, np.zeros(3), np.zeros(6), r).drift_m[:3]))


def test_stochastic_floor_against_monte_carlo(hop):
    """2000 runs of white estimate noise through the period map: the RMS error norm matches
    the stationary covariance's σ (Lyapunov) within the Monte-Carlo's spread."""
    m, d, dm = hop
    loop = flown.sampled_loop(d, dm, RATE_HZ, DELAY_S, m.design.velocity_bias_bandwidth_rad_s)
    noise = np.array([0.01, 0.01, 0.02, 0.02, 0.02, 0.03])
    kern = flown.kernels(loop, np.zeros(3), noise)
    rng = np.random.default_rng(3)
    runs, k0 = 2000, loop.dbar_start
    z = np.zeros((k0, runs))
    F, G, Cz = loop.F_loop, loop.G_nu[:k0], loop.C_z[:, :k0]
    for _ in range(600):  # ≫ the loop's slowest time constant (0.8 s) at 50 Hz
        nu = rng.normal(size=(6, runs)) * noise[:, None]
        z = F @ z + G @ nu
    nu = rng.normal(size=(6, runs)) * noise[:, None]
    e = Cz @ z + loop.C_nu @ nu
    rms = float(np.sqrt(np.mean(np.sum(e**2, axis=0))))
    assert rms == pytest.approx(kern.noise_std_m, rel=0.05)


def test_noise_floor_refuses_below_the_minimum(hop):
    """A vehicle whose estimate wanders: the check refuses an ε_s below its floor and states the
    minimum; at that minimum (plus a hair) it certifies."""
    m, d, dm = hop
    v = m.vehicle.replace(position_noise_m=(0.004, 0.004, 0.006), velocity_noise_m_s=(0.01, 0.01, 0.01))
    noisy = m.__class__(**{**m.__dict__, "vehicle": v})
    rep = run_check(noisy, flight_design(v), gate="worst-case")
    assert not rep.feasible
    mp = rep.min_permissible_error_m
    assert rep.flown.noise_floor_m > m.permissible_error_m
    assert mp >= rep.flown.noise_floor_m
    ok = noisy.__class__(**{**noisy.__dict__, "permissible_error_m": mp * 1.001})
    assert run_check(ok, flight_design(v), gate="worst-case").feasible


def test_modal_bound_is_basis_free():
    """The paper mission's default LQR has repeated eigenvalues (x and y alike): re-mixing the
    eigenbasis inside each eigenspace leaves the bound unchanged to 1e-12."""
    m = load_mission("missions/paper_example.toml")
    d = flight_design(m.vehicle)
    modes = Modes.of(d.A1, d.plant.C)
    assert modes.groups.shape[1] < len(modes.lam)  # some eigenvalue is repeated
    rng = np.random.default_rng(0)
    V = modes.V.copy()
    for c in range(modes.groups.shape[1]):
        idx = np.nonzero(modes.groups[:, c])[0]
        if len(idx) > 1:
            R = rng.normal(size=(len(idx), len(idx))) + 1j * rng.normal(size=(len(idx), len(idx)))
            V[:, idx] = V[:, idx] @ R
    W = np.linalg.inv(V)
    mixed = Modes(modes.lam, d.plant.C @ V, W, V, modes.groups, modes.group_re)
    eps0 = rng.normal(size=(5, 12))
    t = np.linspace(0.0, 10.0, 51)
    b0, b1 = modes.bound(t, eps0), mixed.bound(t, eps0)
    assert np.max(np.abs(b0 - b1) / np.maximum(b0, 1e-300)) < 1e-12
    # the per-eigenvector sum moves with the basis; the projectors' does not
    per_vec = lambda md: (np.abs(eps0 @ md.W.T) * np.linalg.norm(md.cv, axis=0)).sum(axis=1)  # noqa: E731
    assert np.max(np.abs(per_vec(modes) - per_vec(mixed))) > 1e-3


@pytest.mark.parametrize("stack,file", [("ardupilot", "arducopter_sitl"), ("px4", "px4_sih")])
def test_unidentified_defaults_are_the_shipped_sitl_floors(stack, file):
    """An unidentified stack's vehicle is assumed to have its SITL's floors as flown without a
    vehicle file: never below the shipped vehicle file's, identified on the same SITL."""
    from gcs_regulator.mission.toml_file import load_vehicle_file
    from gcs_regulator.theory.vehicle import UNIDENTIFIED, Vehicle

    shipped = load_vehicle_file(f"missions/vehicles/{file}.toml")
    for key, value in UNIDENTIFIED[stack].items():
        assert all(u >= s for u, s in zip(value, getattr(shipped, key))), key
    m = load_mission("missions/short_hop.toml")
    assumed = m.assuming_unidentified(stack)
    assert assumed.unidentified_autopilot == stack
    assert assumed.vehicle.gust_m_s2 == pytest.approx(UNIDENTIFIED[stack]["gust_m_s2"])
    assert m.assuming_unidentified("builtin") is m
    # a vehicle that states its floors keeps them
    v = Vehicle().replace(gust_m_s2=(0.01, 0.01, 0.01))
    own = m.__class__(**{**m.__dict__, "vehicle": v}).assuming_unidentified(stack)
    assert own.vehicle.gust_m_s2 == (0.01, 0.01, 0.01)


def test_kernel_sums_that_stop_at_their_period_limit_say_so(hop, monkeypatch):
    """Summed to a limit the tail has not died out by, the worst cases are partial: the kernels,
    the check's JSON and its text say so (never a silent partial sum)."""
    from gcs_regulator.report import format_check

    m, d, dm = hop
    v = m.vehicle.replace(gust_m_s2=(0.1, 0.1, 0.1))
    gusty = m.__class__(**{**m.__dict__, "vehicle": v})
    full = run_check(gusty, flight_design(v), gate="worst-case")
    assert not full.flown.kernels_truncated
    monkeypatch.setattr(flown, "KERNEL_MAX_PERIODS", 64)
    flown.kernels.cache_clear()
    try:
        cut = run_check(gusty, flight_design(v), gate="worst-case")
    finally:
        flown.kernels.cache_clear()
    assert cut.flown.kernels_truncated and cut.to_json()["kernels_truncated"] is True
    assert "partial sums" in format_check(cut)
    assert cut.flown.gust_peak_m < full.flown.gust_peak_m
