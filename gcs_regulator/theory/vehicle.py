"""Vehicle parameters: the one owner of every physical constant of the quadrotor.

Defaults are the paper's quadrotor (section 2.1) plus the onboard attitude controller that
the ``attitude`` plant models (what an autopilot's inner loop does with a
SET_ATTITUDE_TARGET).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields

import numpy as np

from ..errors import InputError


DRAG_FIELDS = ("drag_x_n_s_m", "drag_y_n_s_m", "drag_z_n_s_m", "drag_quadratic_n_s2_m2")
#: per-axis (x, y, z) bounds the check carries, not physics: no kernel reads them
VECTOR_FIELDS = (
    "position_noise_m",
    "velocity_noise_m_s",
    "gust_m_s2",
    "drift_m_s3",
    "gust_sigma_m_s2",
    "gust_correlation_s",
    "course_sigma_m_s2",
    "course_correlation_s",
)
#: the stochastic model of the disturbance's variation (the probable answer's), in pairs
#: (σ, correlation time) per process
STOCHASTIC_PAIRS = (("gust_sigma_m_s2", "gust_correlation_s"), ("course_sigma_m_s2", "course_correlation_s"))
#: fields for which 0 is a meaningful value (the paper's model)
ZERO_ALLOWED = DRAG_FIELDS + ("loop_delay_s",)


@dataclass(frozen=True)
class Vehicle:
    """Quadrotor parameters, SI units in the names (paper, section 2.1).

    The attitude-controller gains are those of the ``attitude`` plant: angle error →
    body-rate setpoint (``attitude_p_*``), rate error → angular acceleration
    (``rate_p_*``).  With the defaults the roll/pitch inner loop has natural frequency
    ``sqrt(6*16) = 9.8 rad/s`` and damping 0.82.
    """

    thrust_coefficient_n_s2: float = 54.2e-6  # b
    drag_coefficient_n_m_s2: float = 1.1e-6  # d
    arm_length_m: float = 0.24  # l
    mass_kg: float = 1.0  # m
    gravity_m_s2: float = 9.81  # g
    rotor_inertia_kg_m2: float = 104e-6  # J_tp
    inertia_xx_kg_m2: float = 8.1e-3
    inertia_yy_kg_m2: float = 8.1e-3
    inertia_zz_kg_m2: float = 14.2e-3
    rotor_limit_rad_s: float = 1100.0
    attitude_p_roll_pitch_1_s: float = 6.0
    rate_p_roll_pitch_1_s: float = 16.0
    attitude_p_yaw_1_s: float = 3.0
    rate_p_yaw_1_s: float = 8.0
    tilt_limit_rad: float = math.radians(45.0)
    #: linear drag force per world velocity component (N per m/s); 0 is the paper's model.
    #: PX4's SIH flies with SIH_KDV = 1 N/(m/s) on its 1 kg vehicle.
    drag_x_n_s_m: float = 0.0
    drag_y_n_s_m: float = 0.0
    drag_z_n_s_m: float = 0.0
    #: quadratic drag force per world velocity component, −c |v_i| v_i (N per (m/s)²); 0 is the
    #: paper's model.  ArduPilot's SITL frame has it per body axis (the same at yaw 0; along a
    #: diagonal at 45° its drag is 0.71 of this) with 0.5 ρ/EK3_DRAG_BCOEF per unit mass: 0.0336
    #: at CMAC.  Flat at hover, so the linear design never sees it: the regulator cancels it as
    #: a known disturbance, fed forward along the reference (docs/theory.md §7d)
    drag_quadratic_n_s2_m2: float = 0.0
    #: the loop delay (s): from the instant a state is measured (the vehicle's clock) to the
    #: moment the setpoint answering it acts — telemetry age, the ground station, the uplink and
    #: the stack's handling; ``fly`` predicts over it (docs/theory.md §7c).  0 is the paper's loop.
    loop_delay_s: float = 0.0
    #: the stack's normalised thrust T_n near hover, as the vehicle answers it: its incremental
    #: gain dT/dT_n at the hover thrust h over the secant m g / h (1 = thrust proportional to
    #: T_n, the paper's and the built-in vehicle's).  The profiles send
    #: T_n = h (1 + (T/(m g) − 1) / s); `identify` finds s = 0.995 / 0.982 for a real
    #: ArduCopter SITL (its MCAP / .BIN) and 0.72 for PX4 SIH — docs/theory.md §7b.
    thrust_slope_ratio: float = 1.0
    #: the state estimate's noise per axis (x, y, z): its position (m) and velocity (m/s) — σ of
    #: white noise for the check's stochastic floor, or a per-sample bound for its worst case
    #: (docs/theory.md §7f); ``identify`` measures them from a hover
    position_noise_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    velocity_noise_m_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: bounds on the gusts |d_i(t) − d̄_i| (m/s², x y z): the time-varying part of the disturbance
    #: acceleration the check holds the verdict against (docs/theory.md §7f)
    gust_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: bounds on the rate of the disturbance's slow course |d̄_i′(t)| (m/s³, x y z): the drift the
    #: loop follows, which costs the error only through its rate (docs/theory.md §7f)
    drift_m_s3: tuple[float, float, float] = (0.0, 0.0, 0.0)
    #: the same variation as stochastic processes, for the probable answer (docs/theory.md §7h):
    #: the gusts (d's excursions about its slow course) and the slow course about its constant
    #: part, each a first-order Gauss–Markov process per axis — its σ (m/s²) and correlation
    #: time (s); ``identify`` fits them to the log's disturbance.  All zero: no stochastic model
    #: stated (the check then judges a vehicle with gust or drift bounds by its worst case)
    gust_sigma_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gust_correlation_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    course_sigma_m_s2: tuple[float, float, float] = (0.0, 0.0, 0.0)
    course_correlation_s: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in VECTOR_FIELDS:
            v = getattr(self, name)
            ok = isinstance(v, (list, tuple, np.ndarray)) and len(v) == 3
            ok = ok and all(
                not isinstance(x, bool)
                and isinstance(x, (int, float, np.floating))
                and math.isfinite(x)
                and x >= 0
                for x in v
            )
            if not ok:
                raise InputError(f"vehicle.{name}: must be 3 finite numbers >= 0 (x, y, z), got {v!r}")
            object.__setattr__(self, name, tuple(float(x) for x in v))
        for sigma, corr in STOCHASTIC_PAIRS:
            for axis, s, t in zip("xyz", getattr(self, sigma), getattr(self, corr)):
                if s > 0 and t <= 0:
                    raise InputError(
                        f"vehicle.{corr}: a process with {sigma} {s:g} on {axis} needs a correlation time > 0, got {t!r}"
                    )
        for f in fields(self):
            if f.name in VECTOR_FIELDS:
                continue
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise InputError(f"vehicle.{f.name}: must be a finite number, got {v!r}")
            if f.name in ZERO_ALLOWED:
                if v < 0:
                    raise InputError(f"vehicle.{f.name}: must be >= 0, got {v!r}")
            elif v <= 0:
                raise InputError(f"vehicle.{f.name}: must be > 0, got {v!r}")
        if not 0.3 <= self.thrust_slope_ratio <= 3.0:
            raise InputError(
                f"vehicle.thrust_slope_ratio: must be within [0.3, 3], got {self.thrust_slope_ratio!r}"
            )
        if self.loop_delay_s > 1.0:
            raise InputError(f"vehicle.loop_delay_s: must be <= 1 s, got {self.loop_delay_s!r}")
        if self.tilt_limit_rad >= math.pi / 2:
            raise InputError(f"vehicle.tilt_limit_rad: must be < pi/2, got {self.tilt_limit_rad!r}")
        if self.max_thrust_n <= self.weight_n:
            raise InputError(
                "vehicle: the rotors cannot lift the vehicle "
                f"(max thrust {self.max_thrust_n:.3g} N <= weight {self.weight_n:.3g} N)"
            )

    def floors(self) -> dict:
        """The floors a verdict judges with (the :data:`VECTOR_FIELDS`), as lists: JSON's
        ``floors_used``."""
        return {name: [float(v) for v in getattr(self, name)] for name in VECTOR_FIELDS}

    @property
    def states_stochastic_model(self) -> bool:
        """Whether the vehicle states its disturbance's variation as processes (σ and correlation
        time) wherever it bounds it: what the probable answer needs (no gusts, no drift: nothing to state)."""
        gust = any(self.gust_m_s2) or any(self.drift_m_s3)
        return not gust or any(self.gust_sigma_m_s2) or any(self.course_sigma_m_s2)

    @property
    def weight_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Hover trim u0 = sqrt(m g / 4 b) (eq. (8): 212.7183 rad/s for the paper)."""
        return math.sqrt(self.weight_n / (4.0 * self.thrust_coefficient_n_s2))

    @property
    def max_thrust_n(self) -> float:
        """Collective thrust with every rotor at its limit, 4 b ω_max²."""
        return 4.0 * self.thrust_coefficient_n_s2 * self.rotor_limit_rad_s**2

    @property
    def hover_thrust_fraction(self) -> float:
        """Hover thrust as a fraction of :attr:`max_thrust_n` (MAVLink's normalised thrust)."""
        return self.weight_n / self.max_thrust_n

    def as_array(self) -> np.ndarray:
        """The physical parameters as a float64 vector in field order (for compiled kernels)."""
        return np.array([getattr(self, name) for name in SCALAR_NAMES], dtype=np.float64)

    def replace(self, **changes: float) -> "Vehicle":
        return dataclasses.replace(self, **changes)


#: what the check assumes of a stack's vehicle that nothing identified (no vehicle file): the
#: estimate's noise, the gusts and the drift `identify` measured on that stack's SITL in calm air
#: from flights flown *without* a vehicle file (short_hop and the square, the larger of the two;
#: the default model's mismatch in manoeuvres included: more than the identified vehicle's), and
#: at least the shipped vehicle file's (docs/verdict.md).  A real vehicle in real air is worse:
#: identify it.  (PX4's noise and gusts are from flights of that kind identified with the gusts
#: counted about their median, which holds the drift too; its noise and drift are the shipped
#: file's where that is larger.)
UNIDENTIFIED = {
    "ardupilot": {
        "position_noise_m": (0.0008, 0.0009, 0.0009),
        "velocity_noise_m_s": (0.0019, 0.0020, 0.0075),
        "gust_m_s2": (0.063, 0.098, 0.014),
        "drift_m_s3": (0.077, 0.026, 0.0085),
    },
    "px4": {
        "position_noise_m": (0.0037, 0.0046, 0.0048),
        "velocity_noise_m_s": (0.0205, 0.0365, 0.0302),
        "gust_m_s2": (0.50, 1.08, 0.98),
        "drift_m_s3": (0.080, 0.147, 0.100),
    },
}


def unidentified(vehicle: "Vehicle", autopilot: str) -> "Vehicle":
    """``vehicle`` with the floors and gusts of :data:`UNIDENTIFIED` for ``autopilot`` where it
    states none (all zero); unchanged for another stack."""
    table = UNIDENTIFIED.get(autopilot)
    if table is None:
        return vehicle
    return vehicle.replace(**{k: v for k, v in table.items() if not any(getattr(vehicle, k))})


FIELD_NAMES: tuple[str, ...] = tuple(f.name for f in fields(Vehicle))
SCALAR_NAMES: tuple[str, ...] = tuple(n for n in FIELD_NAMES if n not in VECTOR_FIELDS)
PARAM_INDEX: dict[str, int] = {name: i for i, name in enumerate(SCALAR_NAMES)}


def vehicle_from_table(table: object, where: str = "[vehicle]", base: Vehicle | None = None) -> Vehicle:
    """Build a :class:`Vehicle` from a TOML table (over ``base``, default the paper's vehicle),
    naming any bad key in the error."""
    base = base or Vehicle()
    if table is None:
        return base
    if not isinstance(table, dict):
        raise InputError(f"{where}: expected a table of vehicle parameters")
    for key in table:
        if key not in FIELD_NAMES:
            raise InputError(f"{where}: unknown key {key!r} (known: {', '.join(FIELD_NAMES)})")
    for key, v in table.items():
        if key in VECTOR_FIELDS:
            if not isinstance(v, list) or len(v) != 3:
                raise InputError(f"{where}.{key}: must be 3 numbers [x, y, z], got {v!r}")
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise InputError(f"{where}.{key}: must be a number, got {v!r}")
    try:
        return base.replace(**{k: (tuple(v) if k in VECTOR_FIELDS else float(v)) for k, v in table.items()})
    except InputError as exc:
        raise InputError(f"{where}: {exc}") from None
