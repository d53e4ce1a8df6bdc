"""Constant disturbances: the internal model the paper lacks (docs/theory.md §7).

A constant acceleration d ∈ R³ (m/s²) on the velocity states, ẋ = A x + B (u − u0) + E d,
ḋ = 0, is rejected exactly by the augmented Francis solution

    A Π_d + B Γ_d + E = 0,   C Π_d = 0,   L_d = Γ_d + K Π_d,   u = u0 − K x + L w + L_d d̂,

with d̂ from a reduced-order disturbance observer of bandwidth Λ (d̂′ = Λ (d − d̂)).  In error
coordinates x̃ = x − Π w − Π_d d, d̃ = d − d̂ the closed loop is linear and autonomous:

    x̃′ = A1 x̃ − B L_d d̃,   d̃′ = −Λ d̃,

which the robust dwell time analyses over the 8 vertices of a disturbance box.  Pure: no I/O.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .design import Design, check_non_resonance
from ..errors import DesignError
from .model import quadratic_drag

#: the velocity states ẋ, ẏ, ż (x2, x4, x6) where a constant acceleration enters
VELOCITY_STATES = (1, 3, 5)
_VEL = np.array(VELOCITY_STATES)
_POS = np.array([0, 2, 4])
#: default estimator bandwidth (rad/s, per axis): faster than the regulators' slowest modes
#: (α 1.27–1.8), slow enough to keep 2 cm/s of velocity noise below 0.2 m/s² of estimate noise
DEFAULT_BANDWIDTH_RAD_S = (2.0, 2.0, 2.0)
#: default box of constant disturbance accelerations (m/s²): ~6 % hover-thrust error, a few m/s of wind
DEFAULT_BOX_M_S2 = (0.5, 0.5, 0.6)


def disturbance_input(n: int) -> np.ndarray:
    """E (n × 3): the columns of the velocity states."""
    E = np.zeros((n, 3))
    E[_VEL, [0, 1, 2]] = 1.0
    return E


@dataclass(frozen=True)
class DisturbanceModel:
    """The internal model of constant disturbances for one design."""

    E: np.ndarray = field(repr=False)  # (n, 3)
    Pi_d: np.ndarray = field(repr=False)  # (n, 3)
    Gamma_d: np.ndarray = field(repr=False)  # (m, 3)
    L_d: np.ndarray = field(repr=False)  # (m, 3) = Γ_d + K Π_d
    bandwidth_rad_s: np.ndarray  # Λ, (3,)
    residual: float  # ‖A Π_d + B Γ_d + E‖ + ‖C Π_d‖

    @property
    def estimator_poles(self) -> np.ndarray:
        """The observer's poles −Λ (1/s)."""
        return -self.bandwidth_rad_s


def disturbance_model(design: Design, bandwidth_rad_s=DEFAULT_BANDWIDTH_RAD_S) -> DisturbanceModel:
    """Solve A Π_d + B Γ_d = −E, C Π_d = 0 for ``design`` (non-resonance at λ = 0 checked)."""
    A, B, C = design.plant.A, design.plant.B, design.plant.C
    n = B.shape[0]
    lam = np.asarray(bandwidth_rad_s, float).reshape(-1)
    if lam.shape != (3,) or not np.all(np.isfinite(lam)) or np.any(lam <= 0):
        raise DesignError(f"estimator bandwidth: need 3 positive numbers (rad/s), got {bandwidth_rad_s!r}")
    check_non_resonance(A, B, C, np.zeros((1, 1)))
    E = disturbance_input(n)
    Pi_d, Gamma_d = solve_at_zero(design, -E)
    res = float(np.linalg.norm(A @ Pi_d + B @ Gamma_d + E) + np.linalg.norm(C @ Pi_d))
    return DisturbanceModel(E, Pi_d, Gamma_d, Gamma_d + design.K @ Pi_d, lam, res)


def solve_at_zero(design: Design, rhs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Π, Γ with A Π + B Γ = ``rhs`` (n × k), C Π = 0: the Francis equations at λ = 0, whose
    matrix [[A, B], [C, 0]] the non-resonance check guarantees (least squares when B has more
    columns than C rows)."""
    A, B, C = design.plant.A, design.plant.B, design.plant.C
    n, m = B.shape
    p = C.shape[0]
    M = np.block([[A, B], [C, np.zeros((p, m))]])
    full = np.vstack([rhs, np.zeros((p, rhs.shape[1]))])
    sol = np.linalg.solve(M, full) if m == p else np.linalg.lstsq(M, full, rcond=None)[0]
    return sol[:n], sol[n:]


def error_system(
    design: Design, dm: DisturbanceModel | None, delay_s: float = 0.0
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The closed loop's error system ξ′ = A_a ξ, e = C_a ξ + c, and the matrix that maps d to ξ(0).

    With the internal model, ξ = [x̃; d̃] (x̃ = x − Π w − Π_d d, d̃ = d − d̂), A_a = [[A1, −B L_d],
    [0, −Λ]], and ξ(0) = [ε0; 0] + [−Π_d; I] d for d̂(0) = 0.  With a loop delay τ that ``fly``
    predicts over (docs/theory.md §7c) the prediction carries d̂(t) where the plant has d, so
    x̂(t + τ) = x(t + τ) − Φ_E(τ) d̃(t), Φ_E(τ) = ∫₀^τ e^{A s} ds E, and the input acting at t
    holds L_d d̂(t − τ): x̃′ = A1 x̃ − B (L_d − K Φ_E(τ)) e^{Λτ} d̃ (d̃(t − τ) = e^{Λτ} d̃(t)).
    Without the internal model (the paper's regulator) x̃ = x − Π w obeys x̃′ = A1 x̃ + E d:
    that case is returned as (A1, C, E) and handled with a steady offset.
    """
    n = design.A1.shape[0]
    if dm is None:
        return design.A1, design.plant.C, disturbance_input(n)
    B = design.plant.B
    coupling = dm.L_d
    if delay_s > 0:
        A, E = design.plant.A, disturbance_input(n)
        M = np.zeros((n + 3, n + 3))
        M[:n, :n], M[:n, n:] = A, E
        phi_e = sla.expm(M * delay_s)[:n, n:]
        coupling = (dm.L_d - design.K @ phi_e) @ np.diag(np.exp(dm.bandwidth_rad_s * delay_s))
    Aa = np.block([[design.A1, -B @ coupling], [np.zeros((3, n)), -np.diag(dm.bandwidth_rad_s)]])
    Ca = np.hstack([design.plant.C, np.zeros((design.plant.C.shape[0], 3))])
    Ma = np.vstack([-dm.Pi_d, np.eye(3)])
    return Aa, Ca, Ma


def box_vertices(box_m_s2) -> np.ndarray:
    """The 8 vertices (±a_x, ±a_y, ±a_z) of a box of constant accelerations (fewer when an a_i is 0)."""
    a = np.asarray(box_m_s2, float)
    corners = {tuple(s * a) for s in itertools.product((-1.0, 1.0), repeat=3)}
    return np.array(sorted(corners))


def steady_offset(design: Design, d: np.ndarray, dm: DisturbanceModel | None = None) -> np.ndarray:
    """The steady output error under constant d (rows of d), linear closed loop.

    The plain regulator (``dm`` None) settles where A1 x̃ = −E d: c = −C A1⁻¹ E d.  With the
    internal model d̂ → d and it settles where A1 x = −(E + B L_d) d (0 up to rounding)."""
    forcing = disturbance_input(design.A1.shape[0])
    if dm is not None:
        forcing = forcing + design.plant.B @ dm.L_d
    return -(design.plant.C @ np.linalg.solve(design.A1, forcing @ np.atleast_2d(d).T)).T


def control(design: Design, dm: DisturbanceModel | None, x, w, d_hat) -> np.ndarray:
    """u = u0 − K x + L w + L_d d̂ (the plain regulator when ``dm`` is None)."""
    u = design.control(x, w)
    return u if dm is None else u + dm.L_d @ np.asarray(d_hat, float)


def model_acceleration(design: Design):
    """The model's translational acceleration E⁺ (A x + B (u − u0)) + q(x) — the observer's
    prediction; q the design vehicle's quadratic drag (:func:`~gcs_regulator.theory.model.quadratic_drag`,
    known: :mod:`gcs_regulator.theory.known_drag`), which the linear model cannot hold."""
    A, B, u0 = design.plant.A, design.plant.B, design.plant.u_trim
    A_v, B_v = A[_VEL], B[_VEL]  # sliced once, not every tick
    p = design.plant.vehicle.as_array()

    def accel(x, u):
        x = np.asarray(x, float)
        return A_v @ x + B_v @ (np.asarray(u, float) - u0) + np.array(quadratic_drag(x, p))

    return accel


class DisturbanceObserver:
    """The reduced-order disturbance observer of docs/theory.md §7, sampled.

    Between two samples (interval h) the measured velocity change, less what the model
    predicts from the state and the input held over the interval (trapezoid of the two
    ends), is the residual acceleration r; the estimate follows d̂′ = Λ (r − d̂) exactly
    over h: d̂ ← d̂ + (1 − e^{−Λ h}) (r − d̂).  For a constant d on the model, r = d and
    d̂ → d with the time constants 1/Λ, no velocity derivative taken.  :meth:`update` with
    ``frozen=True`` (on the ground, disarmed, saturated) holds d̂: no windup.  With a loop delay
    the input that acted over an interval is not the one sent at its start: ``held_input(t0, t)``
    gives it (:meth:`~gcs_regulator.verdict.predictor.LoopPredictor.mean_input`).
    """

    def __init__(self, dm: DisturbanceModel, accel, held_input=None) -> None:
        self.bandwidth = np.asarray(dm.bandwidth_rad_s, float)
        self.accel = accel  # accel(x, u) → (3,) m/s², the model's translational acceleration
        self.held_input = held_input
        self.d_hat = np.zeros(3)
        self._last: tuple[float, np.ndarray, np.ndarray] | None = None  # (t, x, u applied from t)

    def update(self, t_s: float, x, frozen: bool = False) -> np.ndarray:
        """The estimate at time ``t_s`` (s) from the state ``x`` measured then."""
        x = np.asarray(x, float)
        if self._last is not None and not frozen:
            t0, x0, u0 = self._last
            h = t_s - t0
            if h > 0:
                if self.held_input is not None:
                    u0 = self.held_input(t0, t_s)
                predicted = 0.5 * (self.accel(x0, u0) + self.accel(x, u0))
                r = (x[_VEL] - x0[_VEL]) / h - predicted
                self.d_hat = self.d_hat + (1.0 - np.exp(-self.bandwidth * h)) * (r - self.d_hat)
        return self.d_hat

    def applied(self, t_s: float, x, u) -> None:
        """The input ``u`` sent at ``t_s`` (held until the next sample) with the state it answered."""
        self._last = (t_s, np.array(x, float), np.array(u, float))


#: default bandwidth (rad/s) of the velocity-bias estimate: the velocity fed back is the
#: estimate's above it and the position's rate below it.  An estimator's bias is not constant:
#: a real ArduCopter SITL's LOCAL_POSITION_NED velocity differs from its position's rate by
#: −15 ± 3 mm/s, the ±3 mm/s wandering below 0.5 Hz; at 0.5 rad/s the estimate left ±2 mm/s of
#: it, which held the vehicle off its path by 5–10 mm (ε_s of the paper mission is 10 mm); at
#: 5 rad/s ±0.6 mm/s (docs/theory.md §7)
DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S = 5.0


class VelocityBiasEstimator:
    """A constant bias of the measured velocity (an estimator's, not the vehicle's): the
    measured velocity less the position's rate over each sample interval (trapezoid),
    low-passed with bandwidth λ_b.  Fed back raw, a bias b_v holds the vehicle off its path by
    about K_v b_v / K_p (measured on a real ArduCopter SITL: 2 cm/s → 4 cm); the regulator
    gets x with v − b̂_v instead (docs/theory.md §7)."""

    def __init__(self, bandwidth_rad_s: float = DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S) -> None:
        self.bandwidth = float(bandwidth_rad_s)
        self.bias = np.zeros(3)
        self._last: tuple[float, np.ndarray] | None = None

    def correct(self, t_s: float, x) -> np.ndarray:
        """``x`` with its velocities corrected by the bias estimated up to time ``t_s`` (s)."""
        x = np.array(x, float)
        vel, pos = _VEL, _POS
        if self._last is not None:
            t0, x0 = self._last
            h = t_s - t0
            if h > 0:
                r = 0.5 * (x[vel] + x0[vel]) - (x[pos] - x0[pos]) / h
                self.bias = self.bias + (1.0 - np.exp(-self.bandwidth * h)) * (r - self.bias)
        self._last = (t_s, x.copy())
        x[vel] = x[vel] - self.bias
        return x
