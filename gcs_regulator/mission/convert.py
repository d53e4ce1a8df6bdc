"""A mission from one file format to another: the project's TOML, QGroundControl's ``.plan``
and the ``QGC WPL 110`` ``.waypoints`` of MAVProxy and Mission Planner.

- plan ↔ waypoints: the plan's items as they were (:func:`..qgc_plan.write_plan`).
- plan/waypoints → TOML: the mission in metres from the plan's home, timed as ``check`` and
  ``fly`` time it (its speeds and holds), the home kept in a comment.
- TOML → plan/waypoints (:func:`plan_of_mission`): one NAV_WAYPOINT per waypoint at its
  latitude, longitude and height above home (``home``: where on the earth the mission's home
  is — ``--home``, else the file's own ``home_lat_lon_alt``), a DO_CHANGE_SPEED before each waypoint whose segment's speed differs from the one
  before (its length over its time), a zero-length segment as the hold time of the waypoint
  it stays at, and NAV_LAND at the end of a mission that lands.  Read back it is the same
  waypoints and times; what a plan cannot carry is listed (:func:`not_carried`).
"""

from __future__ import annotations

import math
import os

import numpy as np

from ..errors import InputError
from .core import Mission
from .geodesy import check_lat_lon, nwu_to_geodetic
from .qgc_plan import (
    CMD_CHANGE_SPEED,
    CMD_LAND,
    CMD_WAYPOINT,
    FRAME_MISSION,
    MIN_SEGMENT_S,
    PlanItem,
    is_plan_path,
    load_plan,
    plan_from_items,
    waypoints_text,
    write_plan,
)
from .toml_file import load_mission, mission_to_toml

#: MAV_FRAME_GLOBAL_RELATIVE_ALT: heights above home, as QGroundControl writes waypoints
FRAME_RELATIVE_ALT = 3
#: two waypoints closer than this are one place (a hold), m
SAME_PLACE_M = 1e-9


def plan_of_mission(mission: Mission, home_lat_lon_alt) -> dict:
    """A ``.plan`` document flying ``mission`` (model frame NWU, metres from home) from
    ``home_lat_lon_alt`` (deg, deg, m AMSL); see the module's list for the items."""
    home = tuple(float(v) for v in home_lat_lon_alt)
    origin = np.zeros(3) if mission.origin_m is None else np.asarray(mission.origin_m, float)
    p = np.asarray(mission.waypoints_m, float) + origin
    t = np.asarray(mission.times_s, float)
    # yaw: MAVLink's heading (deg, clockwise from north) of the mission's constant NWU yaw
    yaw_deg = (-math.degrees(mission.yaw_rad)) % 360.0 if mission.yaw_rad else math.nan
    rows: list[dict] = []
    speed = first_speed = None
    for k in range(len(p)):
        if k:
            d, dt = float(np.linalg.norm(p[k] - p[k - 1])), float(t[k] - t[k - 1])
            if d < SAME_PLACE_M:
                rows[-1]["hold"] += dt
                continue
            v = d / dt
            if speed is not None and not math.isclose(v, speed, rel_tol=1e-9):
                rows.append({"speed": v})
            speed = v
            first_speed = v if first_speed is None else first_speed
        lat, lon, _ = nwu_to_geodetic(p[k], home)
        rows.append({"lat": float(lat), "lon": float(lon), "alt": float(p[k][2]), "hold": 0.0})
    items = []
    for r in rows:
        if "speed" in r:
            items.append(
                PlanItem(CMD_CHANGE_SPEED, FRAME_MISSION, (1.0, r["speed"], -1.0, 0.0), 0.0, 0.0, 0.0)
            )
        else:
            params = (r["hold"], 0.0, 0.0, yaw_deg)
            items.append(PlanItem(CMD_WAYPOINT, FRAME_RELATIVE_ALT, params, r["lat"], r["lon"], r["alt"]))
    if mission.land_at_end:
        last = items[-1]
        items.append(
            PlanItem(CMD_LAND, FRAME_RELATIVE_ALT, (0.0, 0.0, 0.0, math.nan), last.lat_deg, last.lon_deg, 0.0)
        )
    doc = plan_from_items(items, home)
    doc["mission"]["hoverSpeed"] = first_speed if first_speed is not None else doc["mission"]["hoverSpeed"]
    return doc


def not_carried(mission: Mission) -> list[str]:
    """What of a TOML mission a ``.plan`` does not hold (read back, it has the plan's defaults)."""
    out = [
        f"permissible_error_m {mission.permissible_error_m:g} m (say it to check/fly as the mission's eps_s)"
    ]
    if mission.continuity != "c2" or mission.construction:
        out.append(f"continuity {mission.continuity} and its control points (a plan's path is the C2 spline)")
    if mission.closed:
        out.append("closed (the plan ends at its last waypoint)")
    if mission.start_state is not None:
        out.append("start_state")
    out.append("[design] and [vehicle] (give --vehicle to check and fly)")
    short = [k + 1 for k, dt in enumerate(np.diff(mission.times_s)) if 0 < dt < MIN_SEGMENT_S]
    if short:
        out.append(
            f"segments {short} shorter than {MIN_SEGMENT_S:g} s (a plan times them {MIN_SEGMENT_S:g} s)"
        )
    return out


def parse_home(text: str | None, flag: str = "--home") -> tuple[float, float, float] | None:
    """``LAT,LON,ALT`` (deg, deg, m AMSL), or None for none given."""
    if text is None:
        return None
    parts = text.split(",")
    try:
        lat, lon, alt = (float(v) for v in parts)
    except ValueError:
        raise InputError(f"{flag}: LAT,LON,ALT (deg, deg, m above mean sea level), got {text!r}") from None
    if not math.isfinite(alt):
        raise InputError(f"{flag}: the altitude must be finite, got {alt!r}")
    check_lat_lon(lat, lon, flag)
    return lat, lon, alt


def convert(src: str, dst: str, home_lat_lon_alt=None, speed_m_s: float | None = None) -> dict:
    """Write ``src``'s mission as ``dst`` (format by each one's extension); what was done and
    what the output cannot hold, as a dict."""
    to_plan = is_plan_path(dst)
    if not to_plan and not dst.lower().endswith(".toml"):
        raise InputError(
            f"{dst}: mission convert writes .toml, .plan or .waypoints (.txt), not {os.path.splitext(dst)[1]!r}"
        )
    out = {"input": src, "output": dst, "not_carried": []}
    if is_plan_path(src):
        mission = load_plan(src, speed_m_s=speed_m_s)
        if to_plan:
            write_plan(mission, dst)
        else:
            home = mission.geo.home_lat_lon_alt
            text = mission_to_toml(
                mission,
                [
                    f"converted from {os.path.basename(src)}; its planned home (lat, lon, alt AMSL) is {home[0]:.7f}, {home[1]:.7f}, {home[2]:.2f}"
                ],
            )
            _write(dst, text)
    else:
        if speed_m_s is not None:
            raise InputError("--speed: times a .plan's segments; a TOML mission has its own times")
        mission = load_mission(src)
        if to_plan:
            if home_lat_lon_alt is None and mission.geo is not None:
                home_lat_lon_alt = mission.geo.home_lat_lon_alt  # [mission] home_lat_lon_alt
            if home_lat_lon_alt is None:
                raise InputError(
                    f"{src}: a TOML mission is in metres from home: say where home is with --home LAT,LON,ALT"
                )
            doc = plan_of_mission(mission, home_lat_lon_alt)
            out["not_carried"] = not_carried(mission)
            if dst.lower().endswith((".waypoints", ".txt")):
                _write(dst, waypoints_text(doc))
            else:
                import json

                _write(dst, json.dumps(doc, indent=4) + "\n")
        else:
            _write(dst, mission_to_toml(mission, [f"converted from {os.path.basename(src)}"]))
    out.update(
        waypoints=len(mission.waypoints_m), segments=mission.n_segments, duration_s=float(mission.times_s[-1])
    )
    return out


def _write(path: str, text: str) -> None:
    try:
        with open(path, "w", encoding="utf-8") as fh:
            fh.write(text)
    except OSError as exc:
        raise InputError(f"{path}: cannot write ({exc.strerror or exc})") from None
