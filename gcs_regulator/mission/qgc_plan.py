"""QGroundControl ``.plan`` files (and mission items from a vehicle) ⇄ :class:`~gcs_regulator.mission.core.Mission` — a file shell.

A plan is JSON with ``fileType: "Plan"``; its ``mission`` holds ``plannedHomePosition``
[lat, lon, alt AMSL], the multicopter speed ``hoverSpeed`` (``cruiseSpeed`` for fixed wing)
and ``items``.  The items flown are ``SimpleItem``\\ s:

=====  ======================  =============================================================
 cmd   MAV_CMD                 becomes
=====  ======================  =============================================================
  22   NAV_TAKEOFF             the first waypoint: above its lat/lon (home's when 0) at its altitude
  16   NAV_WAYPOINT            a waypoint; ``params[0]`` hold time (s): the waypoint repeated that much later
 178   DO_CHANGE_SPEED         ``params[1]`` m/s for the segments after it (how a written plan keeps its timing)
  20   NAV_RETURN_TO_LAUNCH    a last waypoint above home at the height flown; the mission then lands
  21   NAV_LAND                a last waypoint above its lat/lon at the height flown; the mission then lands
=====  ======================  =============================================================

``params[4..6]`` are latitude, longitude (deg) and altitude (m); ``frame`` 3 (and 6) is
relative to home, 0 (and 5) above mean sea level.  Segment times are distance / speed (at
least ``MIN_SEGMENT_S``); a plan's continuity is c2.  Every other item (survey and other
complex items, other DO_ commands, terrain frames) is listed and refused unless
``skip_unsupported``, then skipped with a warning.
"""

from __future__ import annotations

import copy
import json
import math
import os
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError
from .geodesy import check_lat_lon, geodetic_position, geodetic_to_nwu, horizontal_distance_m
from ..validate import DEFAULT_MAX_RANGE_M
from .core import GeoReference, Mission
from ..theory.vehicle import Vehicle
from .waypoints_file import WPL_HEADER, format_waypoints, has_header, read_waypoints

CMD_WAYPOINT, CMD_RTL, CMD_LAND, CMD_TAKEOFF, CMD_CHANGE_SPEED = 16, 20, 21, 22, 178
CMD_NAMES = {
    16: "NAV_WAYPOINT",
    20: "NAV_RETURN_TO_LAUNCH",
    21: "NAV_LAND",
    22: "NAV_TAKEOFF",
    178: "DO_CHANGE_SPEED",
}
FRAME_AMSL = (0, 5)  # MAV_FRAME_GLOBAL, MAV_FRAME_GLOBAL_INT
FRAME_RELATIVE = (3, 6)  # MAV_FRAME_GLOBAL_RELATIVE_ALT(_INT)
FRAME_MISSION = 2  # MAV_FRAME_MISSION: commands without a position (DO_CHANGE_SPEED)
DEFAULT_SPEED_M_S = 5.0
MIN_SEGMENT_S = 1.0
#: the farthest a waypoint may be from the plan's home (a typo in a coordinate, not a mission):
#: the same physical range as a mission file's default ``max_range_m`` (validate owns it)
MAX_RANGE_M = DEFAULT_MAX_RANGE_M


@dataclass(frozen=True)
class PlanItem:
    """One mission item as MAVLink carries it (MISSION_ITEM_INT fields; lat/lon in degrees)."""

    command: int
    frame: int
    params: tuple[float, float, float, float]
    lat_deg: float
    lon_deg: float
    alt_m: float
    autocontinue: int = 1

    def describe(self) -> str:
        return CMD_NAMES.get(self.command, f"MAV_CMD {self.command}")


#: the first line of the text mission files MAVProxy (`wp save`) and Mission Planner write
#: the extensions a plan (JSON or WPL text) may have wherever a mission file is accepted
PLAN_EXTENSIONS = (".plan", ".waypoints", ".txt")


def is_plan_path(path: str) -> bool:
    """A QGroundControl ``.plan`` or a ``QGC WPL 110`` file (by extension; ``.txt`` only with the header)."""
    low = path.lower()
    if low.endswith((".plan", ".waypoints")):
        return True
    return low.endswith(".txt") and has_header(path)


def waypoints_text(doc: dict) -> str:
    """A plan document as a ``QGC WPL 110`` file.  A waypoint file has no cruise or hover speed:
    the plan's speed goes in as its first item (DO_CHANGE_SPEED)."""
    items = list(doc["mission"]["items"])
    if not (items and items[0].get("command") == CMD_CHANGE_SPEED):
        items.insert(0, speed_item(plan_speed(doc, "the plan", None), 0))
    return format_waypoints(doc["mission"]["plannedHomePosition"], items)


def read_plan(path: str) -> dict:
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
        if raw.lstrip().startswith(WPL_HEADER.encode()):
            return read_waypoints(path, raw.decode("utf-8", "replace"))
        doc = json.loads(raw)
    except FileNotFoundError:
        raise InputError(f"{path}: no such file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a directory, expected a QGroundControl .plan file") from None
    except (ValueError, UnicodeDecodeError) as exc:
        raise InputError(f"{path!r}: not valid JSON or not readable ({exc})") from None
    except OSError as exc:
        raise InputError(f"{path}: cannot be read ({exc.strerror})") from None
    if not isinstance(doc, dict) or doc.get("fileType") != "Plan":
        got = doc.get("fileType") if isinstance(doc, dict) else type(doc).__name__
        raise InputError(f'{path}: fileType: not a QGroundControl plan (expected "Plan", got {got!r})')
    if not isinstance(doc.get("mission"), dict):
        raise InputError(f'{path}: mission: missing (a .plan keeps its items under "mission")')
    return doc


def _num(v, where: str) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise InputError(f"{where}: must be a finite number, got {v!r}")
    return float(v)


def plan_items(
    doc: dict, source: str
) -> tuple[list[tuple[int, PlanItem | None, str]], tuple[float, float, float]]:
    """The plan's items as (index, item or None for an unflyable one, its description) and its home."""
    m = doc["mission"]
    home = m.get("plannedHomePosition")
    if not isinstance(home, list) or len(home) != 3:
        raise InputError(f"{source}: mission.plannedHomePosition: must be [lat, lon, alt AMSL], got {home!r}")
    home = tuple(_num(v, f"{source}: mission.plannedHomePosition[{i}]") for i, v in enumerate(home))
    check_lat_lon(home[0], home[1], f"{source}: mission.plannedHomePosition")
    items = m.get("items")
    if not isinstance(items, list) or not items:
        raise InputError(f"{source}: mission.items: a plan needs items, got {items!r}")
    out = []
    for i, it in enumerate(items):
        where = f"{source}: mission.items[{i}]"
        if not isinstance(it, dict):
            raise InputError(f"{where}: must be an object")
        kind = it.get("type")
        if kind != "SimpleItem":
            out.append((i, None, f"{kind or 'untyped'} item {it.get('complexItemType', '')}".strip()))
            continue
        cmd = it.get("command")
        if isinstance(cmd, bool) or not isinstance(cmd, int):
            raise InputError(f"{where}.command: must be an integer MAV_CMD, got {cmd!r}")
        params = it.get("params")
        if not isinstance(params, list) or len(params) != 7:
            raise InputError(f"{where}.params: must be 7 numbers, got {params!r}")
        if cmd not in CMD_NAMES:
            out.append((i, None, f"MAV_CMD {cmd}"))
            continue
        frame = it.get("frame", 3)
        p = params
        if cmd == CMD_CHANGE_SPEED:
            speed = _num(p[1], f"{where}.params[1] (speed, m/s)")
            out.append(
                (
                    i,
                    PlanItem(
                        cmd,
                        FRAME_MISSION,
                        (_num(p[0] or 0, f"{where}.params[0]"), speed, 0.0, 0.0),
                        0.0,
                        0.0,
                        0.0,
                    ),
                    CMD_NAMES[cmd],
                )
            )
            continue
        if cmd == CMD_RTL:  # no position: home's
            out.append((i, PlanItem(cmd, FRAME_MISSION, (0.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0), CMD_NAMES[cmd]))
            continue
        if frame not in FRAME_AMSL + FRAME_RELATIVE:
            out.append((i, None, f"{CMD_NAMES[cmd]} in frame {frame} (only relative 3 and AMSL 0)"))
            continue
        lat, lon, alt = (_num(p[k], f"{where}.params[{k}]") for k in (4, 5, 6))
        hold = _num(p[0] or 0.0, f"{where}.params[0]")
        out.append(
            (
                i,
                PlanItem(
                    cmd,
                    frame,
                    (
                        hold,
                        _num(p[1] or 0, f"{where}.params[1]"),
                        _num(p[2] or 0, f"{where}.params[2]"),
                        0.0 if p[3] is None else _num(p[3], f"{where}.params[3]"),
                    ),
                    lat,
                    lon,
                    alt,
                    int(it.get("autoContinue", True)),
                ),
                CMD_NAMES[cmd],
            )
        )
    return out, home


def mission_from_items(
    items: list[tuple[int, PlanItem | None, str]],
    home: tuple[float, float, float],
    source: str,
    speed_m_s: float,
    skip_unsupported: bool = False,
    warn=None,
    vehicle: Vehicle | None = None,
    name: str = "plan",
    kind: str = "qgc-plan",
    document: str = "",
) -> Mission:
    """Mission items → a c2 mission in metres from ``home`` (see the module's table)."""
    # long: one branch per MAVLink mission item kind a plan may hold
    bad = [(i, d) for i, it, d in items if it is None]
    if bad:
        listed = "; ".join(f"item {i}: {d}" for i, d in bad)
        if not skip_unsupported:
            raise InputError(f"{source}: unsupported items ({listed}); --skip-unsupported flies the rest")
        if warn is not None:
            warn(f"{source}: skipping unsupported items ({listed})")
    if not (speed_m_s > 0 and math.isfinite(speed_m_s)):
        raise InputError(f"{source}: speed: must be > 0 m/s, got {speed_m_s!r}")
    pts: list[np.ndarray] = []
    times: list[float] = []
    origin_item: list[int] = []
    speed = speed_m_s
    land = False

    def add(p: np.ndarray, idx: int, hold_s: float = 0.0) -> None:
        if pts:
            d = float(np.linalg.norm(p - pts[-1]))
            times.append(times[-1] + max(d / speed, MIN_SEGMENT_S))
        else:
            times.append(0.0)
        pts.append(p)
        origin_item.append(idx)
        if hold_s > 0:  # hold: the same waypoint again, hold_s later
            pts.append(p.copy())
            times.append(times[-1] + hold_s)
            origin_item.append(idx)

    def position(it: PlanItem, where: str) -> np.ndarray:
        h = it.alt_m - home[2] if it.frame in FRAME_AMSL else it.alt_m
        if (
            it.lat_deg == 0.0 and it.lon_deg == 0.0
        ):  # a take-off or landing "here": above home, or the waypoint before
            return np.array([*(pts[-1][:2] if pts else (0.0, 0.0)), h])
        return geodetic_position(it.lat_deg, it.lon_deg, h, home, where, MAX_RANGE_M)

    for i, it, desc in items:
        if it is None:
            continue
        where = f"{source}: mission.items[{i}] ({desc})"
        if land:
            raise InputError(f"{where}: comes after the mission's landing, so it would never be flown")
        if it.command == CMD_CHANGE_SPEED:
            if not it.params[1] > 0:
                continue  # -1 / 0: "no change" in MAVLink
            speed = it.params[1]
            continue
        if it.command in (CMD_TAKEOFF, CMD_WAYPOINT):
            hold = it.params[0] if it.command == CMD_WAYPOINT else 0.0
            if hold < 0:
                raise InputError(f"{where}.params[0]: hold time must be >= 0 s, got {hold!r}")
            add(position(it, where), i, hold)
        elif it.command == CMD_RTL:
            if not pts:
                raise InputError(f"{where}: a return to launch needs a waypoint before it")
            add(np.array([0.0, 0.0, pts[-1][2]]), i)
            land = True
        elif it.command == CMD_LAND:
            if not pts:
                raise InputError(f"{where}: a landing needs a waypoint before it")
            p = position(it, where)
            add(np.array([p[0], p[1], pts[-1][2]]), i)
            land = True
    if len(pts) < 2:
        raise InputError(
            f"{source}: mission.items: a mission needs at least 2 waypoints to fly between, got {len(pts)}"
        )
    geo = GeoReference(
        home_lat_lon_alt=home, kind=kind, item_of_waypoint=tuple(origin_item), document=document
    )
    mission = Mission(
        name=name,
        waypoints_m=np.array(pts),
        times_s=np.array(times),
        continuity="c2",
        geo=geo,
        land_at_end=land,
        source=source,
        vehicle=vehicle if vehicle is not None else Vehicle(),
    )
    try:
        mission.segments()
    except InputError as exc:
        raise InputError(f"{source}: {exc}") from None
    return mission


def plan_speed(doc: dict, source: str, override: float | None) -> float:
    """The speed the plan's segments are timed with: ``--speed``, ``hoverSpeed``, ``cruiseSpeed``, 5 m/s."""
    if override is not None:
        return override
    m = doc["mission"]
    for key in ("hoverSpeed", "cruiseSpeed"):
        if key in m:
            v = _num(m[key], f"{source}: mission.{key}")
            if v <= 0:
                raise InputError(f"{source}: mission.{key}: must be > 0 m/s, got {v!r}")
            return v
    return DEFAULT_SPEED_M_S


def load_plan(
    path: str,
    vehicle: Vehicle | None = None,
    speed_m_s: float | None = None,
    skip_unsupported: bool = False,
    warn=None,
) -> Mission:
    """Read a QGroundControl ``.plan`` as a mission (metres from its planned home)."""
    doc = read_plan(path)
    items, home = plan_items(doc, path)
    name = os.path.splitext(os.path.basename(path))[0] or "plan"
    return mission_from_items(
        items,
        home,
        path,
        plan_speed(doc, path, speed_m_s),
        skip_unsupported,
        warn,
        vehicle,
        name,
        document=json.dumps(doc),
    )


def speed_item(speed_m_s: float, seq_hint: int) -> dict:
    """A DO_CHANGE_SPEED SimpleItem (ground speed) as QGroundControl writes one."""
    return {
        "type": "SimpleItem",
        "command": CMD_CHANGE_SPEED,
        "frame": FRAME_MISSION,
        "autoContinue": True,
        "doJumpId": seq_hint,
        "params": [1, float(speed_m_s), -1, 0, 0, 0, 0],
    }


def plan_document(mission: Mission) -> dict:
    """The mission (a plan's, possibly retimed) as a ``.plan`` document: the original plan
    with every item kept as it was, except that its timing is written as DO_CHANGE_SPEED
    items (one before each waypoint whose segment speed differs from the one before) and
    hold times in ``params[0]``; the plan's own DO_CHANGE_SPEED items are replaced."""
    geo = mission.geo
    if geo is None or geo.kind != "qgc-plan" or not geo.document:
        raise InputError(f"{mission.source}: a .plan can be written only for a mission read from a .plan")
    if len(geo.item_of_waypoint) != len(mission.waypoints_m):
        raise InputError(
            f"{mission.source}: the mission no longer matches its plan's items (a lead-in adds a waypoint no item holds); "
            "write a .toml instead"
        )
    doc = json.loads(geo.document)
    old = doc["mission"]["items"]
    hold: dict[int, float] = {}
    speed_before: dict[int, float] = {}
    t, p, src = mission.times_s, mission.waypoints_m, geo.item_of_waypoint
    for k in range(1, len(t)):
        dt = float(t[k] - t[k - 1])
        if src[k] == src[k - 1]:
            hold[src[k]] = dt
        elif src[k] not in speed_before:
            speed_before[src[k]] = float(np.linalg.norm(p[k] - p[k - 1])) / dt
    items, current = [], None
    base = plan_speed(doc, mission.source, None)
    jump = 1 + max([it.get("doJumpId", 0) for it in old if isinstance(it, dict)] + [0])
    for i, it in enumerate(old):
        if isinstance(it, dict) and it.get("type") == "SimpleItem" and it.get("command") == CMD_CHANGE_SPEED:
            continue
        it = copy.deepcopy(it)
        if i in speed_before:
            v = speed_before[i]
            if not math.isclose(v, base if current is None else current, rel_tol=1e-12):
                items.append(speed_item(v, jump))
                jump += 1
            current = v
        if i in hold:
            it["params"][0] = hold[i]
        items.append(it)
    doc["mission"]["items"] = items
    return doc


def write_plan(mission: Mission, path: str) -> None:
    """The mission as a ``.plan`` (JSON), or as a ``QGC WPL 110`` file for a ``.waypoints`` / ``.txt`` path."""
    doc = plan_document(mission)
    with open(path, "w") as fh:
        if path.lower().endswith((".waypoints", ".txt")):
            fh.write(waypoints_text(doc))
            return
        json.dump(doc, fh, indent=4)
        fh.write("\n")


def with_home(mission: Mission, vehicle_home_lat_lon_alt, home_local_nwu, max_distance_m: float) -> Mission:
    """The plan placed where the vehicle really is: refused when its planned home is more
    than ``max_distance_m`` from the vehicle's home; else ``origin_m`` puts the mission frame
    (the planned home) in the vehicle's local frame (home's local position + the offset)."""
    geo = mission.geo
    if geo is None:
        return mission
    d = horizontal_distance_m(vehicle_home_lat_lon_alt, geo.home_lat_lon_alt)
    if d > max_distance_m:
        raise InputError(
            f"{mission.source}: the plan's home ({geo.home_lat_lon_alt[0]:.7f}, {geo.home_lat_lon_alt[1]:.7f}) is {d:.0f} m from "
            f"the vehicle's home ({vehicle_home_lat_lon_alt[0]:.7f}, {vehicle_home_lat_lon_alt[1]:.7f}): beyond "
            f"--max-home-distance {max_distance_m:g} m"
        )
    off = geodetic_to_nwu(
        geo.home_lat_lon_alt[0],
        geo.home_lat_lon_alt[1],
        vehicle_home_lat_lon_alt[2],
        vehicle_home_lat_lon_alt,
    )
    origin = np.asarray(home_local_nwu, float) + np.array([off[0], off[1], 0.0])
    return replace(mission, origin_m=origin)


def classify(items: list[PlanItem]) -> list[tuple[int, PlanItem | None, str]]:
    """Items from a vehicle, marked flyable or not as :func:`plan_items` marks a plan's."""
    out = []
    for i, it in enumerate(items):
        name = CMD_NAMES.get(it.command)
        positioned = it.command in (CMD_WAYPOINT, CMD_TAKEOFF, CMD_LAND)
        if name is None:
            out.append((i, None, f"MAV_CMD {it.command}"))
        elif positioned and it.frame not in FRAME_AMSL + FRAME_RELATIVE:
            out.append((i, None, f"{name} in frame {it.frame} (only relative 3/6 and AMSL 0/5)"))
        else:
            out.append((i, it, name))
    return out


def simple_items(doc: dict, source: str) -> list[PlanItem]:
    """A plan's items as they go to a vehicle: SimpleItems only (a survey or other complex item
    is expanded by QGroundControl itself when it uploads; refused here)."""
    out = []
    for i, it in enumerate(doc["mission"].get("items") or []):
        if not isinstance(it, dict) or it.get("type") != "SimpleItem":
            kind = it.get("complexItemType", it.get("type")) if isinstance(it, dict) else type(it).__name__
            raise InputError(
                f"{source}: mission.items[{i}]: a {kind} item: only SimpleItems can be uploaded (QGroundControl expands complex items)"
            )
        p = it.get("params")
        if not isinstance(p, list) or len(p) != 7:
            raise InputError(f"{source}: mission.items[{i}].params: must be 7 numbers, got {p!r}")
        vals = []
        for k, v in enumerate(p):
            if v is None:
                v = float("nan")  # QGroundControl's null: MAVLink's NaN, "unchanged"
            if isinstance(v, bool) or not isinstance(v, (int, float)):
                raise InputError(
                    f"{source}: mission.items[{i}].params[{k}]: must be a number or null, got {v!r}"
                )
            vals.append(float(v))
        for k in (4, 5):
            if not math.isfinite(vals[k]):
                vals[k] = 0.0
        if not all(math.isfinite(v) for v in vals[4:]):
            raise InputError(
                f"{source}: mission.items[{i}].params[4..6]: coordinates must be finite, got {p[4:]!r}"
            )
        out.append(
            PlanItem(
                int(it.get("command", 0)),
                int(it.get("frame", 3)),
                tuple(vals[:4]),
                vals[4],
                vals[5],
                vals[6],
                int(bool(it.get("autoContinue", True))),
            )
        )
    return out


def plan_from_items(items: list[PlanItem], home_lat_lon_alt) -> dict:
    """Mission items (e.g. downloaded from a vehicle) as a QGroundControl plan document."""

    def num(v):
        return (
            None
            if not math.isfinite(v)
            else (int(v) if float(v).is_integer() and abs(v) < 2**53 else float(v))
        )

    out = []
    for k, it in enumerate(items, start=1):
        out.append(
            {
                "type": "SimpleItem",
                "command": it.command,
                "frame": it.frame,
                "autoContinue": bool(it.autocontinue),
                "doJumpId": k,
                "params": [num(v) for v in it.params] + [it.lat_deg, it.lon_deg, it.alt_m],
            }
        )
    return {
        "fileType": "Plan",
        "groundStation": "gcs_regulator",
        "version": 1,
        "geoFence": {"circles": [], "polygons": [], "version": 2},
        "rallyPoints": {"points": [], "version": 2},
        "mission": {
            "cruiseSpeed": 15,
            "firmwareType": 0,
            "hoverSpeed": DEFAULT_SPEED_M_S,
            "plannedHomePosition": [float(v) for v in home_lat_lon_alt],
            "vehicleType": 2,
            "version": 2,
            "items": out,
        },
    }
