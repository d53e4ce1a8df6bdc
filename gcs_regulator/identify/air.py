"""Today's air: the floors measured in the survey hover before a mission, and the vehicle the
verdict judges with — the larger of the vehicle file's and today's (docs/theory.md §7i).

The survey is the hover ``fly`` holds after its climb (``--survey-s``, 5 s at least).  Its
samples give, per axis (x, y, z), with the pipeline ``identify`` measures a whole flight with
(:mod:`.floors`):

* the estimate's noise: the position's and velocity's wander about their own smooth course;
* the disturbance d ≈ d̂ + d̂′/Λ (the observer inverted, over :data:`~.floors.SMOOTH_S`): its
  mean — the constant the internal model rejects, the box's centre — and its spread about that
  mean, σ, with the sup-bound of |d − mean| beside it (:func:`~.floors.sup_bound`);
* what the vehicle file's processes (σ, correlation time of the gusts and of the slow course,
  :func:`expected_spread`) give for that same spread over a survey of the same length.

The air is k = σ ÷ expected times the file's on an axis (``level``).  Where k > 1 the gusts,
the slow course and the drift of the file are taken k times stronger (their correlation times
kept: five seconds measure a level, not a spectrum); an axis where the file states no process
gets a gust process of today's σ with the correlation time of the larger process a two-process
fit of the survey finds.  The noise is the larger of the two; the gust bound the larger of the file's (scaled)
and today's sup-bound.  Pure: arrays in, a vehicle out.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import numpy as np
from scipy.signal import savgol_filter

from ..theory.vehicle import Vehicle
from .floors import SMOOTH_S, _impulse, _rate, _window, fit_processes, process_acov, sup_bound, wander

#: the survey's first second is left out: d̂ still converging from the climb (Λ 2 rad/s: e⁻²)
TRIM_S = 1.0
#: fewer samples than this (after the trim) measure nothing
MIN_SURVEY_SAMPLES = 100
#: in flight, d̂'s spread over a survey's length this many times what the air used gives is
#: reported (once per axis): the air has worsened past the certified one
WORSE_FACTOR = 2.0
#: ... and at least this spread (m/s²): a fiftieth of the default box's half-width; the built-in
#: vehicle's own manoeuvres spread d̂ by 0.3 mm/s² flying short_hop, in air that states nothing
SPREAD_FLOOR_M_S2 = 0.01


@dataclass(frozen=True)
class Air:
    """The air of one survey hover (model frame, per axis x, y, z)."""

    seconds: float
    samples: int
    position_noise_m: tuple[float, float, float]
    velocity_noise_m_s: tuple[float, float, float]
    #: d's mean over the survey (m/s²): the constant the internal model rejects, the box's centre
    constant_m_s2: tuple[float, float, float]
    #: d's standard deviation about its mean over the survey (m/s²)
    sigma_m_s2: tuple[float, float, float]
    #: what the vehicle file's processes give for that spread over a survey this long (m/s²)
    expected_sigma_m_s2: tuple[float, float, float]
    #: the sup-bound of |d − mean| (m/s², floors.sup_bound): today's gust bound
    gust_m_s2: tuple[float, float, float]
    #: one Gauss–Markov process fitted to the survey's d per axis: its correlation time (s)
    correlation_s: tuple[float, float, float]

    @property
    def level(self) -> tuple[float, float, float]:
        """Per axis: how many times the file's air today's is (σ ÷ expected; ∞ where the file
        states none and the survey measured some, 0 where both are none)."""
        out = []
        for s, e in zip(self.sigma_m_s2, self.expected_sigma_m_s2):
            out.append(s / e if e > 0 else (float("inf") if s > 0 else 0.0))
        return tuple(out)

    def to_json(self) -> dict:
        return {
            "seconds": self.seconds,
            "samples": self.samples,
            "position_noise_m": list(self.position_noise_m),
            "velocity_noise_m_s": list(self.velocity_noise_m_s),
            "constant_m_s2": list(self.constant_m_s2),
            "sigma_m_s2": list(self.sigma_m_s2),
            "expected_sigma_m_s2": list(self.expected_sigma_m_s2),
            "level": [v if np.isfinite(v) else None for v in self.level],
            "gust_m_s2": list(self.gust_m_s2),
            "correlation_s": list(self.correlation_s),
        }


def _t3(x) -> tuple[float, float, float]:
    return tuple(float(v) for v in x)


def window_variance(acov: np.ndarray, n: int) -> float:
    """E of the variance about their mean of ``n`` consecutive samples of a stationary process
    with autocovariance ``acov`` (lags 0..n−1): C(0) − (C(0) + 2 Σ_k (1 − k/n) C(k)) / n."""
    k = np.arange(1, n)
    return float(acov[0] - (acov[0] + 2.0 * np.sum((1.0 - k / n) * acov[1:n])) / n)


def expected_spread(vehicle: Vehicle, hz: float, n: int) -> np.ndarray:
    """Per axis: the standard deviation about its mean of ``n`` samples at ``hz`` of the
    disturbance the vehicle's processes state (the gusts plus the slow course), as the survey
    measures it (through the reconstruction's smoothing)."""
    imp = _impulse(hz, SMOOTH_S)
    out = np.zeros(3)
    for i in range(3):
        acov = process_acov(vehicle.gust_sigma_m_s2[i], vehicle.gust_correlation_s[i], hz, n, imp)
        acov = acov + process_acov(vehicle.course_sigma_m_s2[i], vehicle.course_correlation_s[i], hz, n, imp)
        out[i] = np.sqrt(max(window_variance(acov, n), 0.0))
    return out


def _dominant_tau(fit) -> float:
    """Of a two-process fit (:func:`~.floors.fit_processes`), the correlation time of the larger."""
    (sf, tf), (ss, ts), _ = fit
    return float(tf if sf >= ss else ts)


def measure_air(t_s, position_m, velocity_m_s, d_hat_m_s2, bandwidth_rad_s, vehicle: Vehicle) -> Air | None:
    """The air of a survey hover's samples (rows per sample, model frame; the observer running
    in all of them), against ``vehicle``'s stated air; None when too few are left after
    :data:`TRIM_S`."""
    t = np.asarray(t_s, float)
    keep = t >= t[0] + TRIM_S if t.size else np.zeros(0, bool)
    t = t[keep]
    if t.size < MIN_SURVEY_SAMPLES:
        return None
    p = np.asarray(position_m, float)[keep]
    v = np.asarray(velocity_m_s, float)[keep]
    dh = np.asarray(d_hat_m_s2, float)[keep]
    hz = _rate(t)
    w = _window(t.size, hz, SMOOTH_S)
    rate = savgol_filter(dh, w, 2, deriv=1, delta=1.0 / hz, axis=0)
    d = savgol_filter(dh, w, 2, axis=0) + rate / np.asarray(bandwidth_rad_s, float)
    about = d - d.mean(axis=0)
    imp = _impulse(hz, SMOOTH_S)
    return Air(
        seconds=float(t[-1] - t[0]),
        samples=int(t.size),
        position_noise_m=_t3(wander(p, hz)),
        velocity_noise_m_s=_t3(wander(v, hz)),
        constant_m_s2=_t3(dh.mean(axis=0)),
        sigma_m_s2=_t3(about.std(axis=0)),
        expected_sigma_m_s2=_t3(expected_spread(vehicle, hz, t.size)),
        gust_m_s2=sup_bound(about, w // 2),
        correlation_s=tuple(
            _dominant_tau(fit_processes(d[:, i], hz, imp, 0.5 * (t[-1] - t[0]))) for i in range(3)
        ),
    )


def air_used(vehicle: Vehicle, air: Air) -> Vehicle:
    """The vehicle the verdict judges with: the file's floors where they are the larger, today's
    where the air is (the module's rule)."""
    fields: dict = {
        "position_noise_m": _t3(np.maximum(vehicle.position_noise_m, air.position_noise_m)),
        "velocity_noise_m_s": _t3(np.maximum(vehicle.velocity_noise_m_s, air.velocity_noise_m_s)),
    }
    gs, gt = list(vehicle.gust_sigma_m_s2), list(vehicle.gust_correlation_s)
    cs, drift, gust = list(vehicle.course_sigma_m_s2), list(vehicle.drift_m_s3), list(vehicle.gust_m_s2)
    for i, k in enumerate(air.level):
        if not k > 1.0:
            continue
        if np.isfinite(k):
            gs[i], cs[i], drift[i], gust[i] = gs[i] * k, cs[i] * k, drift[i] * k, gust[i] * k
        else:  # the file states no process here: today's, as one gust process
            gs[i], gt[i] = air.sigma_m_s2[i], air.correlation_s[i]
    fields.update(
        gust_sigma_m_s2=_t3(gs),
        gust_correlation_s=_t3(gt),
        course_sigma_m_s2=_t3(cs),
        drift_m_s3=_t3(drift),
        gust_m_s2=_t3(np.maximum(gust, air.gust_m_s2)),
    )
    return dataclasses.replace(vehicle, **fields)


def stationary_estimate_spread(vehicle: Vehicle, bandwidth_rad_s) -> np.ndarray:
    """Per axis: the stationary standard deviation of d̂ (d through the observer's first-order
    lag Λ) for the vehicle's processes, σ² Λτ/(1 + Λτ) each — what an in-flight spread of d̂
    is compared with (:data:`WORSE_FACTOR`)."""
    lam = np.asarray(bandwidth_rad_s, float)
    var = np.zeros(3)
    for sig, tau in ((vehicle.gust_sigma_m_s2, vehicle.gust_correlation_s),
                     (vehicle.course_sigma_m_s2, vehicle.course_correlation_s)):  # fmt: skip
        s, t = np.asarray(sig, float), np.asarray(tau, float)
        var += np.where(t > 0, s**2 * lam * t / (1.0 + lam * t), 0.0)
    return np.sqrt(var)


def spread_limit(vehicle: Vehicle, survey_spread_m_s2, bandwidth_rad_s) -> np.ndarray:
    """Per axis: the in-flight spread of d̂ past which the air has worsened past the certified
    one — :data:`WORSE_FACTOR` × the larger of the survey's own spread of d̂ and the vehicle's
    stationary one (:func:`stationary_estimate_spread`), and :data:`SPREAD_FLOOR_M_S2` at least."""
    stationary = stationary_estimate_spread(vehicle, bandwidth_rad_s)
    return np.maximum(WORSE_FACTOR * np.maximum(stationary, survey_spread_m_s2), SPREAD_FLOOR_M_S2)
