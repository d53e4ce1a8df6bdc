"""Latitude, longitude and altitude ⇄ the model frame (NWU, metres from a reference point).

All geodesy is ``pymap3d`` on the WGS84 ellipsoid (geodetic → ENU about the reference, then
ENU → NWU: north = E-N's N, west = −east, up = up); nothing here is a flat-earth formula.
Altitudes are metres above the reference's altitude, i.e. ``alt_m`` and ``ref[2]`` on the
same datum (AMSL, or both relative to home).
"""

from __future__ import annotations

import numpy as np
import pymap3d

from ..errors import InputError


def check_lat_lon(lat_deg: float, lon_deg: float, where: str) -> None:
    """One line naming ``where`` for a latitude or longitude that is not a coordinate."""
    if not (np.isfinite(lat_deg) and np.isfinite(lon_deg)):
        raise InputError(f"{where}: latitude/longitude must be finite numbers, got {lat_deg!r}, {lon_deg!r}")
    if not -90.0 <= lat_deg <= 90.0:
        raise InputError(f"{where}: latitude must be within [-90, 90] deg, got {lat_deg!r}")
    if not -180.0 <= lon_deg <= 180.0:
        raise InputError(f"{where}: longitude must be within [-180, 180] deg, got {lon_deg!r}")


def geodetic_to_nwu(lat_deg, lon_deg, alt_m, ref_lat_lon_alt) -> np.ndarray:
    """Points (scalars or arrays) → NWU metres about ``ref_lat_lon_alt`` (shape (3,) or (n, 3))."""
    lat0, lon0, alt0 = (float(v) for v in ref_lat_lon_alt)
    e, n, u = pymap3d.geodetic2enu(lat_deg, lon_deg, alt_m, lat0, lon0, alt0)
    return np.stack([np.asarray(n, float), -np.asarray(e, float), np.asarray(u, float)], axis=-1)


def nwu_to_geodetic(p_nwu, ref_lat_lon_alt) -> np.ndarray:
    """NWU metres about ``ref_lat_lon_alt`` → (lat_deg, lon_deg, alt_m) (shape (3,) or (n, 3))."""
    p = np.asarray(p_nwu, float)
    lat0, lon0, alt0 = (float(v) for v in ref_lat_lon_alt)
    lat, lon, alt = pymap3d.enu2geodetic(-p[..., 1], p[..., 0], p[..., 2], lat0, lon0, alt0)
    return np.stack([np.asarray(lat, float), np.asarray(lon, float), np.asarray(alt, float)], axis=-1)


def horizontal_distance_m(a_lat_lon_alt, b_lat_lon_alt) -> float:
    """The horizontal distance between two points (m), on the ellipsoid's local tangent plane at ``a``."""
    p = geodetic_to_nwu(b_lat_lon_alt[0], b_lat_lon_alt[1], a_lat_lon_alt[2], a_lat_lon_alt)
    return float(np.hypot(p[0], p[1]))


def geodetic_position(
    lat_deg: float,
    lon_deg: float,
    height_m: float,
    home_lat_lon_alt,
    where: str,
    max_range_m: float = 20_000.0,
) -> np.ndarray:
    """A waypoint given by coordinates → NWU metres from home: north and west on the ellipsoid
    (at home's altitude), up = ``height_m`` above home along the point's vertical — as the
    autopilots' local frames place it.  Farther than ``max_range_m`` from home: one line."""
    check_lat_lon(lat_deg, lon_deg, where)
    ne = geodetic_to_nwu(lat_deg, lon_deg, home_lat_lon_alt[2], home_lat_lon_alt)
    dist = float(np.hypot(ne[0], ne[1]))
    if dist > max_range_m:
        raise InputError(
            f"{where}: ({lat_deg:.7f}, {lon_deg:.7f}) is {dist / 1000:.1f} km from home: beyond {max_range_m / 1000:g} km"
        )
    return np.array([ne[0], ne[1], float(height_m)])
