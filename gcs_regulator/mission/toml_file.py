"""Mission and vehicle files (TOML) ⇄ :class:`~gcs_regulator.mission.core.Mission` and :class:`~gcs_regulator.theory.vehicle.Vehicle` — the file shell.

Every problem is reported as one :class:`InputError` naming the file, the key and what is
wrong.  The format is the contract of the check issue (see README, "Mission file").
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import fields

import numpy as np

from ..theory.disturbance import (
    DEFAULT_BANDWIDTH_RAD_S,
    DEFAULT_BOX_M_S2,
    DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S,
)
from ..errors import InputError
from ..theory.frames import ned_to_nwu
from .geodesy import check_lat_lon, geodetic_position
from .core import DesignChoice, GeoReference, Mission
from ..validate import DEFAULT_MAX_RANGE_M, finite_vector, in_range, within_range_of_home
from ..theory.vehicle import Vehicle, vehicle_from_table

_MISSION_KEYS = {
    "max_range_m",
    "name",
    "frame",
    "closed",
    "continuity",
    "permissible_error_m",
    "yaw_rad",
    "start_state",
    "start_yaw_rad",
    "origin_m",
    "min_clearance_m",
    "home_lat_lon_alt",
    "altitude",
}
_DESIGN_KEYS = {
    "plant",
    "gain",
    "poles",
    "disturbance_m_s2",
    "estimator_bandwidth_rad_s",
    "velocity_bias_bandwidth_rad_s",
    "gust_m_s2",
}
_TOP = {"mission", "design", "vehicle", "waypoints", "segments"}


def read_toml(path: str) -> dict:
    try:
        with open(path, "rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc})") from None
    except UnicodeDecodeError:
        raise InputError(f"{path}: not a text file") from None
    except (OSError, ValueError) as exc:  # permission, a device, a name with a NUL byte
        raise InputError(f"{path!r}: cannot be read ({exc})") from None


def _unknown(table: dict, known: set, where: str) -> None:
    for k in table:
        if k not in known:
            raise InputError(f"{where}: unknown key {k!r} (known: {', '.join(sorted(known))})")


def _number(v, where: str, positive: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: must be a finite number, got {v!r}")
    if positive and v <= 0:
        raise InputError(f"{where}: must be > 0, got {v!r}")
    return float(v)


def _start_state_in_range(x, max_range_m: float, name: str) -> None:
    """A start state's position within range of home, its speeds, angles and rates physical."""
    within_range_of_home(x[[0, 2, 4]], max_range_m, name + " position")
    for i, kind, what in ((1, "speed_m_s", "vx"), (3, "speed_m_s", "vy"), (5, "speed_m_s", "vz")):
        in_range(abs(float(x[i])), kind, f"{name} {what}")
    for i, what in ((6, "roll"), (8, "pitch")):
        in_range(float(x[i]), "angle_rad", f"{name} {what}")
    in_range(float(x[10]), "yaw_rad", f"{name} yaw")
    for i, what in ((7, "roll rate"), (9, "pitch rate"), (11, "yaw rate")):
        in_range(float(x[i]), "rate_rad_s", f"{name} {what}")


def mission_from_dict(data: dict, source: str = "<memory>", vehicle: Vehicle | None = None) -> Mission:
    """Validate a parsed mission document and build the :class:`Mission`."""
    # long: one validation per key of the mission file, in file order, each naming its key
    _unknown(data, _TOP, source)
    m = data.get("mission", {})
    if not isinstance(m, dict):
        raise InputError(f"{source}: [mission] must be a table")
    _unknown(m, _MISSION_KEYS, f"{source}: [mission]")
    name = m.get("name", "mission")
    if not isinstance(name, str) or not name:
        raise InputError(f"{source}: [mission] name: must be a non-empty string")
    frame = m.get("frame", "nwu")
    if frame not in ("nwu", "ned"):
        raise InputError(f"{source}: [mission] frame: must be 'nwu' or 'ned', got {frame!r}")
    closed = m.get("closed", False)
    if not isinstance(closed, bool):
        raise InputError(f"{source}: [mission] closed: must be true or false, got {closed!r}")
    continuity = m.get("continuity", "c1")
    if continuity not in ("c1", "c2"):
        raise InputError(f"{source}: [mission] continuity: must be 'c1' or 'c2', got {continuity!r}")
    eps = _number(
        m.get("permissible_error_m", 0.01), f"{source}: [mission] permissible_error_m", positive=True
    )
    in_range(eps, "permissible_error_m", f"{source}: [mission] permissible_error_m")
    max_range = in_range(
        _number(m.get("max_range_m", DEFAULT_MAX_RANGE_M), f"{source}: [mission] max_range_m"),
        "max_range_m",
        f"{source}: [mission] max_range_m",
    )
    yaw = in_range(
        _number(m.get("yaw_rad", 0.0), f"{source}: [mission] yaw_rad"),
        "yaw_rad",
        f"{source}: [mission] yaw_rad",
    )
    start_yaw = None
    if "start_yaw_rad" in m:
        start_yaw = _number(m["start_yaw_rad"], f"{source}: [mission] start_yaw_rad")
    start = None
    if "start_state" in m:
        start = np.array(finite_vector(m["start_state"], 12, f"{source}: [mission] start_state"))
        _start_state_in_range(start, max_range, f"{source}: [mission] start_state")
    origin = None
    if "origin_m" in m:
        o = finite_vector(m["origin_m"], 3, f"{source}: [mission] origin_m")
        origin = ned_to_nwu(o) if frame == "ned" else np.array(o)
        within_range_of_home(origin, max_range, f"{source}: [mission] origin_m")
    clearance = _number(m.get("min_clearance_m", 1.0), f"{source}: [mission] min_clearance_m")
    in_range(clearance, "min_clearance_m", f"{source}: [mission] min_clearance_m")

    home = None
    if "home_lat_lon_alt" in m:
        home = tuple(finite_vector(m["home_lat_lon_alt"], 3, f"{source}: [mission] home_lat_lon_alt"))
        check_lat_lon(home[0], home[1], f"{source}: [mission] home_lat_lon_alt")
    altitude = m.get("altitude", "relative")
    if altitude not in ("relative", "amsl"):
        raise InputError(
            f"{source}: [mission] altitude: must be 'relative' (to home) or 'amsl', got {altitude!r}"
        )

    wps = data.get("waypoints")
    if not isinstance(wps, list) or len(wps) < 2:
        raise InputError(
            f"{source}: [[waypoints]]: a mission needs at least 2 waypoints, got {0 if not isinstance(wps, list) else len(wps)}"
        )
    pos, times = [], []
    for i, wp in enumerate(wps, start=1):
        where = f"{source}: waypoints[{i}]"
        if not isinstance(wp, dict):
            raise InputError(f"{where}: must be a table")
        _unknown(wp, {"position_m", "lat_lon_alt", "time_s"}, where)
        if ("position_m" in wp) == ("lat_lon_alt" in wp):
            raise InputError(
                f"{where}: give one of position_m (m from home) and lat_lon_alt ([lat_deg, lon_deg, alt_m])"
            )
        if "time_s" not in wp:
            raise InputError(f"{where}: missing time_s")
        if "lat_lon_alt" in wp:
            if home is None:
                raise InputError(
                    f"{where}.lat_lon_alt: needs [mission] home_lat_lon_alt = [lat_deg, lon_deg, alt_m AMSL], the frame's origin"
                )
            lat, lon, alt = finite_vector(wp["lat_lon_alt"], 3, f"{where}.lat_lon_alt")
            check_lat_lon(lat, lon, f"{where}.lat_lon_alt")
            pos.append(
                geodetic_position(
                    lat, lon, alt - home[2] if altitude == "amsl" else alt, home, f"{where}.lat_lon_alt"
                )
            )
        else:
            p = finite_vector(wp["position_m"], 3, f"{where}.position_m")
            pos.append(ned_to_nwu(p) if frame == "ned" else np.array(p))
        within_range_of_home(
            pos[-1], max_range, f"{where}.position_m" if "position_m" in wp else f"{where}.lat_lon_alt"
        )
        times.append(in_range(_number(wp["time_s"], f"{where}.time_s"), "time_s", f"{where}.time_s"))
    for i in range(1, len(times)):
        if times[i] <= times[i - 1]:
            raise InputError(
                f"{source}: waypoints[{i + 1}].time_s: times must be strictly increasing ({times[i]:g} <= {times[i - 1]:g})"
            )
    pos = np.array(pos, float)
    if closed and not np.allclose(pos[-1], pos[0], atol=1e-9):
        raise InputError(
            f"{source}: waypoints[{len(pos)}].position_m: a closed mission must end at its first waypoint {pos[0].tolist()}"
        )

    segs = data.get("segments", [])
    if not isinstance(segs, list):
        raise InputError(f"{source}: [[segments]] must be an array of tables")
    n = len(pos) - 1
    if segs and continuity == "c2":
        raise InputError(
            f"{source}: segments[1]: construction points are not allowed with continuity = 'c2' (the spline sets them)"
        )
    if len(segs) > n:
        raise InputError(f"{source}: segments[{n + 1}]: the mission has only {n} segments")
    construction = []
    for j, sg in enumerate(segs, start=1):
        where = f"{source}: segments[{j}]"
        if not isinstance(sg, dict):
            raise InputError(f"{where}: must be a table")
        _unknown(sg, {"p1_m", "p2_m"}, where)
        c = {}
        for key in ("p1_m", "p2_m"):
            if key in sg:
                v = finite_vector(sg[key], 3, f"{where}.{key}")
                c[key] = ned_to_nwu(v) if frame == "ned" else np.array(v)
        construction.append(c)
    if continuity == "c1":
        if not construction or "p1_m" not in construction[0] or "p2_m" not in construction[0]:
            raise InputError(
                f"{source}: segments[1]: continuity 'c1' needs p1_m and p2_m for the first segment"
            )
        for j in range(1, n - 1):
            if j >= len(construction) or "p2_m" not in construction[j]:
                raise InputError(
                    f"{source}: segments[{j + 1}]: continuity 'c1' needs p2_m for an intermediate segment"
                )
        if closed and n > 1 and len(construction) >= n and "p2_m" in construction[n - 1]:
            raise InputError(
                f"{source}: segments[{n}].p2_m: a closed c1 path sets its last p2 by closure; remove it"
            )

    d = data.get("design", {})
    if not isinstance(d, dict):
        raise InputError(f"{source}: [design] must be a table")
    _unknown(d, _DESIGN_KEYS, f"{source}: [design]")
    plant = d.get("plant", "attitude")
    if plant not in ("rotor", "attitude"):
        raise InputError(f"{source}: [design] plant: must be 'rotor' or 'attitude', got {plant!r}")
    gain = d.get("gain", "lqr")
    if gain not in ("lqr", "place", "paper"):
        raise InputError(f"{source}: [design] gain: must be 'lqr', 'place' or 'paper', got {gain!r}")
    if gain == "paper" and plant != "rotor":
        raise InputError(f"{source}: [design] gain: 'paper' is the paper's K for plant = 'rotor'")
    poles = None
    if "poles" in d:
        if not isinstance(d["poles"], list):
            raise InputError(f"{source}: [design] poles: must be a list of 12 numbers")
        poles = tuple(finite_vector(d["poles"], 12, f"{source}: [design] poles"))
    box = DEFAULT_BOX_M_S2
    if "disturbance_m_s2" in d:
        box = tuple(finite_vector(d["disturbance_m_s2"], 3, f"{source}: [design] disturbance_m_s2"))
        if any(v < 0 for v in box):
            raise InputError(f"{source}: [design] disturbance_m_s2: bounds must be >= 0, got {list(box)}")
        if any(v == 0 for v in box) and any(v > 0 for v in box):
            # fly's disturbance guard holds d̂ to this box: on a zero axis the estimate's own
            # noise would end every flight
            raise InputError(
                f"{source}: [design] disturbance_m_s2: a zero axis beside others ({list(box)}): give every axis at least "
                "the estimate's noise (identify's figure, e.g. 0.05 m/s²), or all three 0 for the nominal check"
            )
    bandwidth = DEFAULT_BANDWIDTH_RAD_S
    if "estimator_bandwidth_rad_s" in d:
        bandwidth = tuple(
            finite_vector(d["estimator_bandwidth_rad_s"], 3, f"{source}: [design] estimator_bandwidth_rad_s")
        )
        if any(v <= 0 for v in bandwidth):
            raise InputError(
                f"{source}: [design] estimator_bandwidth_rad_s: must be > 0, got {list(bandwidth)}"
            )
    gust = None
    if "gust_m_s2" in d:
        gust = tuple(finite_vector(d["gust_m_s2"], 3, f"{source}: [design] gust_m_s2"))
        if any(v < 0 for v in gust):
            raise InputError(f"{source}: [design] gust_m_s2: bounds must be >= 0, got {list(gust)}")
    bias_bandwidth = _number(
        d.get("velocity_bias_bandwidth_rad_s", DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S),
        f"{source}: [design] velocity_bias_bandwidth_rad_s",
        positive=True,
    )
    vehicle = vehicle_from_table(
        data.get("vehicle", {}), where=f"{source}: [vehicle]", base=vehicle
    )  # the mission's keys win
    return Mission(
        name=name,
        waypoints_m=pos,
        times_s=np.array(times),
        closed=closed,
        continuity=continuity,
        permissible_error_m=eps,
        yaw_rad=yaw,
        start_state=start,
        origin_m=origin,
        min_clearance_m=clearance,
        start_yaw_rad=start_yaw,
        construction=tuple(construction),
        design=DesignChoice(plant, gain, poles, box, bandwidth, bias_bandwidth, gust),
        vehicle=vehicle,
        source=source,
        geo=GeoReference(home_lat_lon_alt=home, kind="toml") if home is not None else None,
    )


def load_mission(path: str, vehicle: Vehicle | None = None) -> Mission:
    """Read and validate a mission file; construction points are checked by building segments.

    ``vehicle`` (from ``--vehicle FILE``) is the vehicle the mission's own ``[vehicle]`` keys
    override; default the paper's."""
    mission = mission_from_dict(read_toml(path), source=path, vehicle=vehicle)
    try:
        mission.segments()
    except InputError as exc:
        raise InputError(f"{path}: {exc}") from None
    return mission


def _fmt(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return repr(float(round(float(v), 12)))
    if isinstance(v, str):
        return '"' + v.replace("\\", "\\\\").replace('"', '\\"') + '"'
    raise TypeError(v)


def mission_to_toml(mission: Mission, comments: list[str] = (), explicit_construction: bool = False) -> str:
    """Serialise a mission (model frame, ``frame = "nwu"``) as a mission file.

    With ``explicit_construction`` every segment's p1/p2 is written out (a plan whose
    points must stay exactly where they are).
    """
    lines = [f"# {c}" for c in comments]
    lines += [
        "[mission]",
        f"name = {_fmt(mission.name)}",
        'frame = "nwu"',
        f"closed = {_fmt(mission.closed)}",
        f"continuity = {_fmt(mission.continuity)}",
        f"permissible_error_m = {_fmt(mission.permissible_error_m)}",
        f"yaw_rad = {_fmt(mission.yaw_rad)}",
    ]
    if mission.start_state is not None:
        lines.append(f"start_state = {_fmt(list(map(float, mission.start_state)))}")
    if mission.origin_m is not None:
        lines.append(
            f"origin_m = {_fmt(list(map(float, mission.origin_m)))}  # the mission frame's origin in the vehicle's local frame"
        )
    lines.append(f"min_clearance_m = {_fmt(float(mission.min_clearance_m))}")
    if mission.start_yaw_rad is not None:
        lines.append(
            f"start_yaw_rad = {_fmt(float(mission.start_yaw_rad))}  # segment 1 turns from this yaw to yaw_rad"
        )
    lines += ["", "[design]", f"plant = {_fmt(mission.design.plant)}", f"gain = {_fmt(mission.design.gain)}"]
    if mission.design.poles is not None:
        lines.append(f"poles = {_fmt(list(mission.design.poles))}")
    lines.append(f"disturbance_m_s2 = {_fmt(list(mission.design.disturbance_m_s2))}")
    lines.append(f"estimator_bandwidth_rad_s = {_fmt(list(mission.design.estimator_bandwidth_rad_s))}")
    lines.append(
        f"velocity_bias_bandwidth_rad_s = {_fmt(float(mission.design.velocity_bias_bandwidth_rad_s))}"
    )
    if mission.design.gust_m_s2 is not None:
        lines.append(f"gust_m_s2 = {_fmt(list(mission.design.gust_m_s2))}")
    default = Vehicle()
    changed = [
        (f.name, getattr(mission.vehicle, f.name))
        for f in fields(Vehicle)
        if getattr(mission.vehicle, f.name) != getattr(default, f.name)
    ]
    if changed:
        lines += ["", "[vehicle]"] + [f"{k} = {_fmt(v)}" for k, v in changed]
    for p, t in zip(mission.waypoints_m, mission.times_s):
        lines += [
            "",
            "[[waypoints]]",
            f"position_m = {_fmt(list(map(float, p)))}",
            f"time_s = {_fmt(float(t))}",
        ]
    if mission.continuity == "c1":
        if explicit_construction:
            segs = mission.segments()
            cons = [{"p1_m": s.control_points_m[1], "p2_m": s.control_points_m[2]} for s in segs]
            if mission.closed and len(cons) > 1:
                cons[-1] = {"p1_m": cons[-1]["p1_m"]}
        else:
            cons = list(mission.construction)
        for c in cons:
            lines.append("")
            lines.append("[[segments]]")
            for key in ("p1_m", "p2_m"):
                if key in c:
                    lines.append(f"{key} = {_fmt(list(map(float, c[key])))}")
    return "\n".join(lines) + "\n"


def load_vehicle_file(path: str) -> Vehicle:
    """Read a vehicle TOML file with a ``[vehicle]`` table."""
    data = read_toml(path)
    unknown = set(data) - {"vehicle"}
    if unknown:
        raise InputError(f"{path}: unknown table {sorted(unknown)[0]!r} (a vehicle file has [vehicle])")
    if "vehicle" not in data:
        raise InputError(f"{path}: no [vehicle] table")
    return vehicle_from_table(data["vehicle"], where=f"{path}: [vehicle]")
