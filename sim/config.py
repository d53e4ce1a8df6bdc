"""How the built-in vehicle runs: the flags of ``gcs-regulator sim`` as one frozen record."""

from __future__ import annotations

from dataclasses import dataclass, field

from gcs_regulator.theory.vehicle import Vehicle


@dataclass(frozen=True)
class SimConfig:
    """How the built-in vehicle runs (CLI flags of ``gcs-regulator sim``)."""

    url: str = "udpout:127.0.0.1:14550"
    speed: float = 1.0
    seed: int = 0
    start_nwu: tuple = (0.0, 0.0, 0.0, 0.0)  # x, y, z (m, model frame), yaw (rad)
    ground_z_m: float | None = None  # ground plane (model frame z); default min(0, start z)
    signing_key: bytes | None = None
    loss: float = 0.0
    delay_ms: float = 0.0  # one-way, in the vehicle's (simulated) time: wall delay = delay_ms / speed
    autopilot: str = "builtin"
    physics_hz: float = 500.0
    wind_force_n: tuple = (0.0, 0.0, 0.0)
    hover_param_error: float = 0.0  # the hover-thrust parameter reports (1 + this) × the truth
    uplink_cut_s: float | None = None  # fault injection: drop everything received after this vehicle time
    position_noise_m: float = 0.0
    attitude_noise_rad: float = 0.0
    velocity_bias_m_s: tuple = (
        0.0,
        0.0,
        0.0,
    )  # reported velocity less the position's rate, constant part (model frame)
    velocity_wander_m_s: float = 0.0  # std of its wander (sim/estimate.py)
    gcs_timeout_s: float | None = (
        None  # GCS-loss failsafe after this long without a GCS HEARTBEAT (None: off, as the stacks' default)
    )
    #: home on the WGS84 ellipsoid (deg, deg, m AMSL): GLOBAL_POSITION_INT, GPS_RAW_INT and HOME_POSITION
    #: are the local frame about it — by default ArduPilot's SITL field (CMAC, Canberra)
    home_lat_deg: float = -35.363261
    home_lon_deg: float = 149.165230
    home_alt_m: float = 584.0
    #: fault injection (sim --fail KIND T): (("gps", t_s), ("estimator", t_s), ...) in vehicle time
    faults: tuple = ()
    #: a gust (sim --wind-gust T,DURATION,FX,FY,FZ): extra wind force (N, model frame) over [T, T + DURATION)
    gust: tuple | None = None
    #: turbulence (sim --turbulence FX,FY,FZ): a bounded random wind force, |F_i| <= this (N), sim/turbulence.py
    turbulence_n: tuple | None = None
    #: white noise on the reported velocities, std (m/s)
    velocity_noise_m_s: float = 0.0
    system_id: int = 1
    component_id: int = 1
    vehicle: Vehicle = field(default_factory=Vehicle)
