"""The flight in the simulator's truth: an ArduPilot SITL's dataflash log (``.BIN``) records its
simulated vehicle (``SIM``: Lat, Lng, Alt, 10 Hz) beside the EKF; about the EKF origin
(``ORGN`` Type 0, the origin of LOCAL_POSITION_NED) that is where the estimate should have
put the vehicle.  Against the reference the ticks record (x − e), it gives the tracking error
as flown rather than as estimated, and the estimate's own error (docs/autopilots.md: the real
ArduCopter SITL's EKF is off its truth by 10–18 mm std per axis, ε_s is 10 mm).

The two logs share the vehicle's boot clock (TimeUS, time_boot_ms); the truth is interpolated
linearly at the ticks' times.  Lat/Lng are logged in 1e-7° steps (about 1 cm).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..mission.geodesy import geodetic_to_nwu
from ..verdict.metrics import waypoint_indices
from .sources import dataflash_series, open_dataflash

#: ORGN.Type of the EKF origin (1 is the AHRS home)
EKF_ORIGIN = 0


def read_sitl_truth(path: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_s (n,), p_nwu (n, 3)): the SITL's simulated position about the EKF origin."""
    log = open_dataflash(path)
    t, geo = dataflash_series(log, "SIM", ("Lat", "Lng", "Alt"))
    _, orgn = dataflash_series(log, "ORGN", ("Lat", "Lng", "Alt"), instance=("Type", EKF_ORIGIN))
    if t.size < 2:
        raise InputError(
            f"{path}: {t.size} SIM records: --truth needs the dataflash log of an ArduPilot SITL (its simulated vehicle)"
        )
    if not orgn.size:
        raise InputError(
            f"{path}: no ORGN record of the EKF origin: the truth cannot be put in the estimate's frame"
        )
    return t, geodetic_to_nwu(geo[:, 0], geo[:, 1], geo[:, 2], orgn[0])


def truth_errors(
    ticks: list, times_s, first_dwell_s: float, t_truth_s, p_truth_nwu, rate_hz: float = 50.0
) -> dict:
    """The mission's ticks (records with time_boot_ms, t_mission_s, x, error) against the truth:
    waypoint errors and max / RMS after the first dwell in truth, the estimate less the truth
    (mean and std per axis, NWU), over the ticks inside the truth's time span."""
    mt = [k for k in ticks if k.get("phase") == "mission"]
    t = np.array([k["time_boot_ms"] for k in mt], float) / 1000.0
    inside = (t >= t_truth_s[0]) & (t <= t_truth_s[-1])
    if inside.sum() < 2:
        raise InputError(
            "--truth: the dataflash log's SIM records do not cover the mission (another flight's log?)"
        )
    mt, t = [k for k, i in zip(mt, inside) if i], t[inside]
    est = np.array([np.asarray(k["x"], float)[[0, 2, 4]] for k in mt])
    ref = est - np.array([k["error"][:3] for k in mt], float)
    truth = np.column_stack([np.interp(t, t_truth_s, p_truth_nwu[:, i]) for i in range(3)])
    tm = np.array([k["t_mission_s"] for k in mt], float)
    e = np.linalg.norm(truth - ref, axis=1)
    after = e[tm >= first_dwell_s]
    dev = est - truth
    return {
        "waypoint_errors_m": [float(e[i]) for i in waypoint_indices(tm, times_s, rate_hz)],
        "max_error_after_dwell_m": float(after.max()) if after.size else None,
        "rms_error_after_dwell_m": float(np.sqrt(np.mean(after**2))) if after.size else None,
        "estimate_less_truth_mean_m": dev.mean(axis=0).tolist(),
        "estimate_less_truth_std_m": dev.std(axis=0).tolist(),
        "ticks": int(t.size),
    }
