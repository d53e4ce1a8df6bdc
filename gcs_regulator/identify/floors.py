"""What limits the verdict from below, measured from a flight: the state estimate's noise and the
gusts (docs/theory.md §7f).  Pure: arrays in, per-axis bounds out; ``identify`` writes them to
the vehicle file as ``position_noise_m``, ``velocity_noise_m_s``, ``gust_m_s2`` and ``drift_m_s3``.

* **The noise the verdict counts**: the estimate's wander about its own smooth course — the
  residual of a Savitzky–Golay fit over :data:`SMOOTH_S` — the part no vehicle follows.  The
  check bounds the error ``fly`` logs and ``replay`` judges, the estimate's; its slow drift the
  vehicle follows, and that error cannot see it.  (On the real ArduCopter SITL, calm: 0.2–0.6 mm
  and 1.2–7.4 mm/s; as white noise of the truth's 8 mm the floor alone was 4 cm, while the
  logged waypoint errors were 1–5 mm.)
* **Against truth** (a SITL's own: ArduPilot's SIM records, PX4's
  ``vehicle_local_position_groundtruth``), reported beside: σ of the estimate less the truth,
  its mean removed — how far the flown path is from the logged one, which no verdict on the
  logged error covers.
* **Gusts and drift** from the disturbance estimate d̂ of this project's log, over the mission
  (the verdict's own manoeuvres): d̂ is d low-passed by the observer (d̂′ = Λ (d − d̂)), so
  d ≈ d̂ + d̂′/Λ, taken over :data:`SMOOTH_S` — the band the noise leaves (faster, d is the
  velocity's wander, which the noise floor counts already).  d is split in three
  (docs/theory.md §7f): its constant part (the median), its slow course (a fit over
  :data:`SLOW_S`), bounded in *rate* — the drift, ``drift_m_s3``, the sup-bound of |course′|
  (its largest value × (1 + :data:`SUP_MARGIN`)) — and the rest about the course, bounded in
  *amplitude* — the gust, ``gust_m_s2``, the sup-bound of |d − course|.  The loop rejects a constant, so a slow
  course costs the error only through its rate; counted as a gust, the ArduCopter SITL's calm
  estimate drifting by 0.03 m/s² over a square made a 2 cm mission look infeasible.  An onboard
  log (.BIN, .ulg) has no d̂: there d is the acceleration the identified model does not explain
  (:func:`gcs_regulator.identify.fit.acceleration_residual`), split the same way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

#: the window of the smooth course the wander is measured about (s)
SMOOTH_S = 1.0
#: the window of the disturbance's slow course (s): what changes slower is drift, bounded in rate
SLOW_S = 10.0
#: the gust and drift bounds are sup-bounds: the largest excursion (rate) over the log, this
#: share above it — a log is one draw of the air, and what it did not show the bound must hold
SUP_MARGIN = 0.25
#: fewer samples than this give no estimate
MIN_SAMPLES = 50


@dataclass(frozen=True)
class Floors:
    position_noise_m: tuple[float, float, float]
    velocity_noise_m_s: tuple[float, float, float]
    gust_m_s2: tuple[float, float, float] | None  # None: the log has no disturbance estimate
    method: str  # how the gusts were found
    samples: int
    #: σ of the estimate less the simulator's truth (None: the log has no truth)
    truth_position_std_m: tuple[float, float, float] | None = None
    truth_velocity_std_m_s: tuple[float, float, float] | None = None
    #: the disturbance's constant part (its slow course's median, m/s²): the box of constant
    #: disturbances ([design] disturbance_m_s2) must hold it with the course (course_peak_m_s2)
    constant_m_s2: tuple[float, float, float] | None = None
    #: the slow course's rate bound (m/s³; None with the gusts)
    drift_m_s3: tuple[float, float, float] | None = None
    #: the largest |slow course| (m/s²): what the box of constant disturbances must hold
    course_peak_m_s2: tuple[float, float, float] | None = None
    #: the same split as stochastic processes (the probable answer's): a first-order
    #: Gauss–Markov process per axis fitted to the gusts and to the course about its constant
    #: (:func:`fit_gauss_markov`), with how far the fitted autocovariance is from the measured one
    gust_process: "Processes | None" = None
    course_process: "Processes | None" = None

    def vehicle_fields(self) -> dict:
        """The vehicle file's keys these floors set (:class:`gcs_regulator.theory.vehicle.Vehicle`'s fields)."""
        out = {
            "position_noise_m": list(self.position_noise_m),
            "velocity_noise_m_s": list(self.velocity_noise_m_s),
        }
        if self.gust_m_s2 is not None:
            out["gust_m_s2"] = list(self.gust_m_s2)
        if self.drift_m_s3 is not None:
            out["drift_m_s3"] = list(self.drift_m_s3)
        for name, proc in (("gust", self.gust_process), ("course", self.course_process)):
            if proc is not None:
                out[f"{name}_sigma_m_s2"] = list(proc.sigma_m_s2)
                out[f"{name}_correlation_s"] = list(proc.correlation_s)
        return out


@dataclass(frozen=True)
class Processes:
    """A first-order Gauss–Markov process per axis (x, y, z): σ, correlation time, and the fit's
    misfit — the RMS of (measured − fitted) autocovariance over the lags fitted, relative to the
    measured variance (0: the model is the identified spectrum)."""

    sigma_m_s2: tuple[float, float, float]
    correlation_s: tuple[float, float, float]
    misfit: tuple[float, float, float]


#: correlation times the two processes' fit may find (s): the gusts' and the slow course's
FAST_TAU_S = np.geomspace(0.05, 5.0, 28)
SLOW_TAU_S = np.geomspace(1.0, 120.0, 28)


def _impulse(hz: float, window_s: float) -> np.ndarray:
    """The impulse response of the Savitzky–Golay smoothing (order 2) over ``window_s``: what
    the observer's inversion (or the residual's smoothing) leaves of d."""
    w = _window(10**9, hz, window_s)
    imp = np.zeros(2 * w + 1)
    imp[w] = 1.0
    h = savgol_filter(imp, w, 2, mode="constant")
    keep = np.nonzero(np.abs(h) > 1e-12 * np.abs(h).max())[0]
    return h[keep[0] : keep[-1] + 1]


def process_acov(sigma: float, tau_s: float, hz: float, lags: int, impulse: np.ndarray) -> np.ndarray:
    """The autocovariance at lags 0..``lags`` (samples at ``hz``) of a first-order Gauss–Markov
    process (E d(t) d(t+s) = σ² e^{−|s|/τ}) seen through ``impulse``."""
    if sigma <= 0 or tau_s <= 0:
        return np.zeros(lags + 1)
    return sigma**2 * _unit_acov(_lag_grid(impulse, lags), hz, tau_s)


def _lag_grid(impulse: np.ndarray, lags: int) -> tuple[np.ndarray, np.ndarray]:
    """(|lag + j| per lag 0..``lags`` and filter lag j, the filter's autocorrelation g_j): what
    every correlation time's autocovariance through ``impulse`` shares."""
    g = np.correlate(impulse, impulse, mode="full")  # the filter's autocorrelation, lags −M..M
    M = (len(g) - 1) // 2
    return np.abs(np.arange(lags + 1)[:, None] + np.arange(-M, M + 1)[None, :]), g


def _unit_acov(grid, hz: float, tau_s: float) -> np.ndarray:
    k, g = grid
    return (np.exp(-k / (hz * tau_s)) * g[None, :]).sum(axis=1)


def fit_processes(x: np.ndarray, hz: float, impulse: np.ndarray, max_lag_s: float):
    """Two first-order Gauss–Markov processes (E d(t) d(t+s) = σ² e^{−|s|/τ}), a fast one (the
    gusts) and a slow one (the course), whose sum seen through ``impulse`` has the
    autocovariance of ``x`` (its mean removed) over lags up to ``max_lag_s``: least squares with
    σ² ≥ 0 in closed form for every pair of correlation times (τ_slow > 2 τ_fast) of
    :data:`FAST_TAU_S` × :data:`SLOW_TAU_S`.  Returns ((σ, τ) fast, (σ, τ) slow, misfit: the
    RMS of the autocovariance's residual over its lag-0 value)."""
    x = np.asarray(x, float) - float(np.mean(x))
    n = len(x)
    L = max(min(int(max_lag_s * hz), n // 3), 2)
    f = np.fft.rfft(x, 2 * n)
    acov = np.fft.irfft(f * np.conj(f))[: L + 1] / n  # the biased estimate
    if acov[0] <= 0:
        return (0.0, float(FAST_TAU_S[0])), (0.0, float(SLOW_TAU_S[0])), 0.0
    grid = _lag_grid(impulse, L)  # once for all the correlation times tried
    fast = [_unit_acov(grid, hz, t) for t in FAST_TAU_S]
    slow = [_unit_acov(grid, hz, t) for t in SLOW_TAU_S]
    best = None
    for i, tf in enumerate(FAST_TAU_S):
        for j, ts in enumerate(SLOW_TAU_S):
            if ts <= 2 * tf:
                continue
            A = np.stack([fast[i], slow[j]], axis=1)
            c, *_ = np.linalg.lstsq(A, acov, rcond=None)
            if np.any(c < 0):  # one process alone: the better of the two with σ² ≥ 0
                one = [(k, max(float(acov @ A[:, k] / (A[:, k] @ A[:, k])), 0.0)) for k in (0, 1)]
                c = np.zeros(2)
                k, v = min(one, key=lambda kv: float(np.sum((acov - kv[1] * A[:, kv[0]]) ** 2)))
                c[k] = v
            res = float(np.sqrt(np.mean((acov - A @ c) ** 2)) / acov[0])
            if best is None or res < best[2]:
                best = ((float(np.sqrt(c[0])), float(tf)), (float(np.sqrt(c[1])), float(ts)), res)
    return best


def _window(n_samples: int, hz: float, seconds: float) -> int:
    w = max(5, int(round(seconds * hz)) | 1)
    return min(w, n_samples - 1 if n_samples % 2 == 0 else n_samples)


def _rate(t_s: np.ndarray) -> float:
    return 1.0 / float(np.median(np.diff(t_s)))


def wander(x: np.ndarray, hz: float, quiet: np.ndarray | None = None) -> np.ndarray:
    """Per column: σ of ``x`` about its own smooth course (a cubic Savitzky–Golay fit over
    :data:`SMOOTH_S`) — the noise the verdict counts; with ``quiet``, over its runs of True
    samples (each run fitted on its own; runs shorter than :data:`MIN_SAMPLES` left out)."""
    if quiet is None:
        w = _window(len(x), hz, SMOOTH_S)
        return (x - savgol_filter(x, w, 3, axis=0)).std(axis=0)
    parts = [x[lo:hi] for lo, hi in _runs(quiet) if hi - lo >= MIN_SAMPLES]
    if not parts:
        return wander(x, hz)
    return np.concatenate(
        [p - savgol_filter(p, _window(len(p), hz, SMOOTH_S), 3, axis=0) for p in parts]
    ).std(axis=0)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """The [start, end) index ranges of ``mask``'s runs of True."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], np.asarray(mask, int), [0]])))
    return list(zip(edges[::2], edges[1::2]))


def estimate_floors(
    t_s,
    position_m,
    velocity_m_s,
    truth_position_m=None,
    truth_velocity_m_s=None,
    d_hat_m_s2=None,
    bandwidth_rad_s=(2.0, 2.0, 2.0),
    residual=None,
    quiet=None,
) -> Floors | None:
    """The floors of one flight's airborne samples (model frame, rows per sample); None when
    there are too few.  ``quiet`` (a mask): the samples the noise and the gusts are measured
    on — an identification flight's outside its doublets (d̂ elsewhere is left out as where the
    observer did not run)."""
    t = np.asarray(t_s, float)
    if t.size < MIN_SAMPLES:
        return None
    p, v = np.asarray(position_m, float), np.asarray(velocity_m_s, float)
    hz = _rate(t)
    w = _window(t.size, hz, SMOOTH_S)
    pos, vel = wander(p, hz, quiet), wander(v, hz, quiet)
    tp = tv = None
    if truth_position_m is not None:
        tp = tuple(float(x) for x in (p - np.asarray(truth_position_m, float)).std(axis=0))
        if truth_velocity_m_s is not None:
            vt = np.asarray(truth_velocity_m_s, float)
        else:  # the truth's velocity as its position's rate
            vt = savgol_filter(np.asarray(truth_position_m, float), w, 3, deriv=1, delta=1.0 / hz, axis=0)
        tv = tuple(float(x) for x in (v - vt).std(axis=0))
    method = "none"
    split = None
    dh = None if d_hat_m_s2 is None else np.asarray(d_hat_m_s2, float)
    if dh is not None and quiet is not None:
        dh = np.where(np.asarray(quiet, bool)[:, None], dh, np.nan)
    if dh is not None:  # the longest run of samples where the observer ran (NaN elsewhere)
        runs = _runs(np.all(np.isfinite(dh), axis=1))
        lo, hi = max(runs, key=lambda r: r[1] - r[0]) if runs else (0, 0)
        dh = dh[lo:hi] if hi - lo >= MIN_SAMPLES else None
    if dh is not None:
        w = _window(len(dh), hz, SMOOTH_S)
        rate = savgol_filter(dh, w, 2, deriv=1, delta=1.0 / hz, axis=0)
        split = _split(savgol_filter(dh, w, 2, axis=0) + rate / np.asarray(bandwidth_rad_s, float), hz)
        method = "the disturbance estimate's excursions"
    elif residual is not None and len(residual[0]) >= MIN_SAMPLES:
        tr, res = residual
        rh = _rate(np.asarray(tr, float))
        split = _split(savgol_filter(np.asarray(res, float), _window(len(tr), rh, SMOOTH_S), 2, axis=0), rh)
        method = "the unexplained acceleration's excursions"
    gust, drift, const, peak, procs = split if split is not None else (None,) * 5
    return Floors(
        tuple(float(x) for x in pos),
        tuple(float(x) for x in vel),
        gust,
        method,
        int(t.size),
        tp,
        tv,
        const,
        drift,
        peak,
        *(procs if procs is not None else (None, None)),
    )


def sup_bound(x: np.ndarray, edge: int = 0) -> tuple[float, float, float]:
    """Per column: the largest |x| over the samples × (1 + :data:`SUP_MARGIN`), ``edge``
    samples at each end left out where enough remain (a smoothing's edges extrapolate)."""
    x = np.abs(np.asarray(x, float))
    if edge > 0 and len(x) > 4 * edge:
        x = x[edge:-edge]
    return tuple(float(v) for v in (1.0 + SUP_MARGIN) * x.max(axis=0))


def _split(d: np.ndarray, hz: float):
    """(gust, drift, constant, course peak) of d (rows per sample at ``hz``): the slow course a
    quadratic fit over :data:`SLOW_S` (Savitzky–Golay), the gust the sup-bound of |d − course|
    (:func:`sup_bound`), the drift that of |course′|, the constant the course's median."""
    w = _window(len(d), hz, SLOW_S)
    course = savgol_filter(d, w, 2, axis=0)
    slope = savgol_filter(d, w, 2, deriv=1, delta=1.0 / hz, axis=0)

    def pct(x):  # the slow course's half-window at each end is its fit's extrapolation
        return sup_bound(x, w // 2)

    const = np.median(course, axis=0)
    imp = _impulse(hz, SMOOTH_S)
    fits = [fit_processes(d[:, i], hz, imp, 3 * SLOW_S) for i in range(3)]
    procs = tuple(
        Processes(
            tuple(f[which][0] for f in fits), tuple(f[which][1] for f in fits), tuple(f[2] for f in fits)
        )
        for which in (0, 1)
    )
    return (
        pct(d - course),
        pct(slope),
        tuple(float(v) for v in const),
        tuple(float(v) for v in np.abs(course).max(axis=0)),
        procs,
    )


def largest_floors(floors: list[Floors]) -> Floors:
    """The floors of several flights as one vehicle's: per axis the largest of each bound, noise
    and σ (a process's correlation time the one of the flight whose σ it is), the samples summed —
    the air the vehicle file then states is the worst any of those flights saw."""
    if len(floors) == 1:
        return floors[0]

    def top(name):
        vals = [getattr(f, name) for f in floors if getattr(f, name) is not None]
        return tuple(float(v) for v in np.max(np.abs(np.array(vals, float)), axis=0)) if vals else None

    def process(name):
        procs = [getattr(f, name) for f in floors if getattr(f, name) is not None]
        if not procs:
            return None
        pick = [max(procs, key=lambda p: p.sigma_m_s2[i]) for i in range(3)]
        return Processes(
            *(
                tuple(getattr(pick[i], k)[i] for i in range(3))
                for k in ("sigma_m_s2", "correlation_s", "misfit")
            )
        )

    return Floors(
        top("position_noise_m"),
        top("velocity_noise_m_s"),
        top("gust_m_s2"),
        "; ".join(dict.fromkeys(f.method for f in floors)) + f" (the largest of {len(floors)} flights)",
        int(sum(f.samples for f in floors)),
        top("truth_position_std_m"),
        top("truth_velocity_std_m_s"),
        top("constant_m_s2"),
        top("drift_m_s3"),
        top("course_peak_m_s2"),
        process("gust_process"),
        process("course_process"),
    )
