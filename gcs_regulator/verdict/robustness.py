"""How sure is the check?  One sample of a robustness sweep: draw the vehicle and the world from
an uncertainty spec, fly the whole mission in the nonlinear closed loop (hybrid exosystem,
jumps, limits, sample-and-hold, delay, the disturbance model's observer), judge it like a
flight.  Pure: no I/O; :mod:`gcs_regulator.scale.sweep` runs many of these on an engine.

Every sample is a function of (seed, index) only — its generator is
``numpy.random.default_rng([seed, index])`` — so any engine, any worker count and any batch
size give bit-identical results, and one sample can be replayed alone from its seed.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .simulate import simulate

#: the uncertainty a sweep draws from, per parameter a ± bound of a uniform distribution
#: (a number), or ``{low = …, high = …}``; units in the names.  The documented default:
DEFAULT_SPEC = {
    "mass_pct": 10.0,  # mass ± % (the thrust-to-weight ratio changes with it)
    "inertia_pct": 20.0,  # each principal inertia ± %
    "attitude_p_pct": 20.0,  # the autopilot's attitude P gains ± %
    "rate_p_pct": 20.0,  # its rate P gains ± %
    "hover_thrust_error_pct": 6.0,  # the stack's hover-thrust parameter off by ± % (a thrust scale error)
    "wind_speed_m_s": 3.0,  # a constant wind, 0 … this speed, direction uniform in the horizontal plane
    "telemetry_delay_ms": 40.0,  # a pure delay of the measured state, 0 … this
    "start_box_m": 0.3,  # the start position ± this per axis
    "position_noise_m": 0.002,  # white noise on the measured positions, σ 0 … this (m)
}
PARAMETERS = tuple(DEFAULT_SPEC)
#: the one-sided parameters (drawn in [0, bound]; the others in [−bound, +bound])
ONE_SIDED = ("wind_speed_m_s", "telemetry_delay_ms", "position_noise_m")
#: the force of the wind on the airframe (N per m/s of wind): a small quadrotor's linear drag
WIND_DRAG_N_S_M = 0.25
#: a sample may have its inputs at a limit this long in all (s) and still succeed
MAX_SATURATED_S = 0.5


@dataclass(frozen=True)
class SweepSpec:
    bounds: dict  # parameter → (low, high)
    control_rate_hz: float = 50.0
    dt_s: float = 4e-3

    @staticmethod
    def from_dict(d: dict, source: str = "spec") -> "SweepSpec":
        """Validate a spec table (a TOML's ``[parameters]`` and ``[simulation]``): one clear
        message naming the key for anything unknown or out of range."""
        unknown = set(d) - {"parameters", "simulation"}
        if unknown:
            raise InputError(
                f"{source}: unknown table {sorted(unknown)[0]!r} (a sweep spec has [parameters] and [simulation])"
            )
        params = dict(d.get("parameters", {}))
        bad = set(params) - set(PARAMETERS)
        if bad:
            raise InputError(
                f"{source}: unknown parameter {sorted(bad)[0]!r} (known: {', '.join(PARAMETERS)})"
            )
        bounds = {}
        for name in PARAMETERS:
            v = params.get(name, DEFAULT_SPEC[name])
            key = f"{source}: parameters.{name}"
            if isinstance(v, dict):
                if set(v) - {"low", "high"} or not {"low", "high"} <= set(v):
                    raise InputError(f"{key}: a range is {{low = …, high = …}}, got {v!r}")
                lo, hi = v["low"], v["high"]
            else:
                if isinstance(v, (int, float)) and not isinstance(v, bool) and v < 0:
                    raise InputError(
                        f"{key}: a single number is a half-width (the range is -v..v) and must be >= 0, got {v!r}; "
                        "give {low = …, high = …} for a range of your own"
                    )
                lo, hi = (0.0, v) if name in ONE_SIDED else (-v if isinstance(v, (int, float)) else v, v)
            for x in (lo, hi):
                if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
                    raise InputError(f"{key}: expected a finite number, got {x!r}")
            if hi < lo:
                raise InputError(f"{key}: high {hi} is below low {lo}")
            if (name.endswith("_pct") and (lo <= -100.0)) or (name in ONE_SIDED and lo < 0):
                raise InputError(f"{key}: {lo} is out of range")
            bounds[name] = (float(lo), float(hi))
        sim = dict(d.get("simulation", {}))
        if set(sim) - {"control_rate_hz", "dt_s"}:
            raise InputError(
                f"{source}: unknown key simulation.{sorted(set(sim) - {'control_rate_hz', 'dt_s'})[0]}"
            )
        rate = sim.get("control_rate_hz", 50.0)
        dt = sim.get("dt_s", 4e-3)
        if not (isinstance(rate, (int, float)) and 1 <= rate <= 1000):
            raise InputError(f"{source}: simulation.control_rate_hz must be within 1..1000, got {rate!r}")
        if not (isinstance(dt, (int, float)) and 1e-4 <= dt <= 0.01 and dt <= 0.5 / rate):
            raise InputError(
                f"{source}: simulation.dt_s must be within 1e-4..0.01 s and below half a control period, got {dt!r}"
            )
        return SweepSpec(bounds, float(rate), float(dt))


def draw(spec: SweepSpec, seed: int, index: int) -> dict:
    """The parameters of sample ``index`` (a function of the seed and the index only)."""
    rng = np.random.default_rng([int(seed), int(index)])
    out = {name: float(rng.uniform(lo, hi)) if hi > lo else lo for name, (lo, hi) in spec.bounds.items()}
    out["wind_direction_rad"] = float(rng.uniform(-math.pi, math.pi))
    out["start_offset_m"] = [float(v) for v in rng.uniform(-1.0, 1.0, 3) * spec.bounds["start_box_m"][1]]
    out["noise_seed"] = int(rng.integers(0, 2**31 - 1))
    return out


def sample_world(mission, params: dict):
    """(the simulated vehicle, the wind force N, the delay s, the start state) of a sample."""
    v = mission.vehicle
    f = 1.0 + params["mass_pct"] / 100.0
    # a thrust-scale error ε on the translational dynamics is a mass m/(1+ε) (docs/theory.md §7)
    mass = v.mass_kg * f / (1.0 + params["hover_thrust_error_pct"] / 100.0)
    ai = 1.0 + params["inertia_pct"] / 100.0
    ap = 1.0 + params["attitude_p_pct"] / 100.0
    rp = 1.0 + params["rate_p_pct"] / 100.0
    veh = v.replace(
        mass_kg=mass,
        inertia_xx_kg_m2=v.inertia_xx_kg_m2 * ai,
        inertia_yy_kg_m2=v.inertia_yy_kg_m2 * ai,
        inertia_zz_kg_m2=v.inertia_zz_kg_m2 * ai,
        attitude_p_roll_pitch_1_s=v.attitude_p_roll_pitch_1_s * ap,
        attitude_p_yaw_1_s=v.attitude_p_yaw_1_s * ap,
        rate_p_roll_pitch_1_s=v.rate_p_roll_pitch_1_s * rp,
        rate_p_yaw_1_s=v.rate_p_yaw_1_s * rp,
    )
    w = params["wind_speed_m_s"] * WIND_DRAG_N_S_M
    wind = (w * math.cos(params["wind_direction_rad"]), w * math.sin(params["wind_direction_rad"]), 0.0)
    x0 = np.array(mission.start_or_first_waypoint(), float)
    x0[[0, 2, 4]] += params["start_offset_m"]
    return veh, wind, params["telemetry_delay_ms"] / 1000.0, x0


def run_sample(mission, design, dm, spec: SweepSpec, seed: int, index: int) -> dict:
    """One sample: drawn, flown in the nonlinear closed loop, judged.  A JSON-able record."""
    params = draw(spec, seed, index)
    try:
        veh, wind, delay, x0 = sample_world(mission, params)
    except (
        InputError
    ) as exc:  # a drawn vehicle that cannot exist (it cannot lift itself): a failure, not an error
        return {
            "index": int(index),
            "seed": int(seed),
            "parameters": params,
            "metrics": {
                "success": False,
                "diverged": False,
                "max_waypoint_error_m": None,
                "peak_tilt_deg": None,
                "saturated_s": None,
                "why": str(exc),
            },
        }
    r = simulate(
        mission,
        design,
        x0,
        dt=spec.dt_s,
        control_rate_hz=spec.control_rate_hz,
        delay_s=delay,
        vehicle=veh,
        wind_force_n=wind,
        disturbance_model=dm,
        record_every=5,
        position_noise_m=params["position_noise_m"],
        noise_seed=params["noise_seed"],
    )
    return {
        "index": int(index),
        "seed": int(seed),
        "parameters": params,
        "metrics": judge(r, mission, veh, spec),
    }


def judge(r, mission, vehicle, spec: SweepSpec) -> dict:
    """Like a flight: it completed (no divergence), every waypoint within ε_s, the tilt within
    the limit, the inputs at a limit no longer than :data:`MAX_SATURATED_S` in all."""
    eps = mission.permissible_error_m
    if r.diverged:
        return {
            "success": False,
            "diverged": True,
            "max_waypoint_error_m": None,
            "peak_tilt_deg": None,
            "saturated_s": None,
            "why": "diverged",
        }
    wp = r.waypoint_errors()
    tilt = float(r.peak_tilt_rad)
    sat_s = float(np.count_nonzero(r.saturated) * (r.t_s[1] - r.t_s[0])) if r.t_s.size > 1 else 0.0
    why = []
    if np.any(wp >= eps):
        why.append(f"waypoint {int(np.argmax(wp >= eps)) + 2} missed by {float(np.max(wp)):.3g} m")
    if tilt > vehicle.tilt_limit_rad + 1e-3:
        why.append(f"tilt {math.degrees(tilt):.1f} deg")
    if sat_s > MAX_SATURATED_S:
        why.append(f"inputs at a limit for {sat_s:.2f} s")
    return {
        "success": not why,
        "diverged": False,
        "max_waypoint_error_m": float(np.max(wp)) if wp.size else 0.0,
        "peak_tilt_deg": math.degrees(tilt),
        "saturated_s": sat_s,
        "why": "; ".join(why),
    }


def run_batch(job: tuple, indices) -> list[dict]:
    """Samples ``indices`` of ``job`` = (mission, design, dm, spec, seed): the unit of work an
    engine ships (the compiled kernel is built where it runs; nothing compiled is pickled)."""
    mission, design, dm, spec, seed = job
    return [run_sample(mission, design, dm, spec, seed, i) for i in indices]


def wilson95(successes: int, n: int) -> tuple[float, float]:
    """The Wilson score interval (95 %) of a success probability."""
    if n == 0:
        return (0.0, 1.0)
    z = 1.959963984540054
    p = successes / n
    den = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / den
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def replace_spec(spec: SweepSpec, **bounds) -> SweepSpec:
    return dataclasses.replace(spec, bounds={**spec.bounds, **bounds})
