"""A mission as data (pure): waypoints with times, continuity, tolerance, design choice."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from ..theory.disturbance import (
    DEFAULT_BANDWIDTH_RAD_S,
    DEFAULT_BOX_M_S2,
    DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S,
)
from ..theory.exosystem import HybridExosystem
from ..theory.bezier import Segment, build_segments, exosystem_for
from .geodesy import nwu_to_geodetic
from ..theory.vehicle import Vehicle


@dataclass(frozen=True)
class DesignChoice:
    """What the mission (or the CLI) asks of the regulator design."""

    plant: str = "attitude"
    gain: str = "lqr"
    poles: tuple[float, ...] | None = None
    #: bounds |d_i| of the constant disturbance accelerations the check must hold against (m/s²)
    disturbance_m_s2: tuple[float, float, float] = DEFAULT_BOX_M_S2
    #: the disturbance observer's bandwidth Λ per axis (rad/s)
    estimator_bandwidth_rad_s: tuple[float, float, float] = DEFAULT_BANDWIDTH_RAD_S
    #: the bandwidth λ_b of the measured velocity's bias estimate (rad/s, docs/theory.md §7)
    velocity_bias_bandwidth_rad_s: float = DEFAULT_VELOCITY_BIAS_BANDWIDTH_RAD_S
    #: bounds |d_i(t) − d̄_i| of the gusts the check must hold against (m/s²); None: the vehicle's
    gust_m_s2: tuple[float, float, float] | None = None


@dataclass(frozen=True)
class GeoReference:
    """Where a geodetic mission (a QGroundControl plan, or ``lat_lon_alt`` waypoints) is on
    the earth: the mission frame's origin is ``home_lat_lon_alt`` (deg, deg, m AMSL); heights
    are metres above home along each point's vertical (as the autopilots' local frames)."""

    home_lat_lon_alt: tuple[float, float, float]
    kind: str = "toml"  # "qgc-plan" or "toml"
    #: a plan: the index in ``mission.items`` of the item each waypoint comes from
    item_of_waypoint: tuple[int, ...] = ()
    #: a plan: the original ``.plan`` JSON, whose other fields a written plan keeps
    document: str = ""


@dataclass(frozen=True)
class Mission:
    """A mission in the model frame (north-west-up, metres from home).

    ``construction`` holds the user's construction points per segment (``p1_m``/``p2_m``,
    c1 only), already converted to the model frame.
    """

    name: str
    waypoints_m: np.ndarray  # (N+1, 3)
    times_s: np.ndarray  # (N+1,)
    closed: bool = False
    continuity: str = "c1"
    permissible_error_m: float = 0.01
    yaw_rad: float = 0.0
    start_state: np.ndarray | None = None  # (12,) model frame
    start_yaw_rad: float | None = None  # the first segment turns from this yaw to yaw_rad (lead-ins)
    construction: tuple[dict, ...] = ()
    design: DesignChoice = field(default_factory=DesignChoice)
    vehicle: Vehicle = field(default_factory=Vehicle)
    source: str = "<memory>"
    #: the mission frame's origin in the vehicle's local frame (model frame NWU, m from home);
    #: None: the mission is written from home.  The ground is home's height, z = 0.
    origin_m: np.ndarray | None = None
    #: the lowest height above the ground the planned and the predicted flown path may reach (m)
    min_clearance_m: float = 1.0
    #: a geodetic mission's place on the earth (None: a mission in metres from home)
    geo: GeoReference | None = None
    #: the mission ends by landing (a plan's NAV_LAND or RETURN_TO_LAUNCH): ``fly`` lands after the final hover
    land_at_end: bool = False
    #: the stack whose unidentified vehicle's floors and gusts the verdict assumes (vehicle.UNIDENTIFIED);
    #: None: the vehicle is as its file (or the mission) states it
    unidentified_autopilot: str | None = None

    def replace(self, **changes) -> "Mission":
        """This mission with some fields changed (``dataclasses.replace``), e.g.
        ``mission.replace(permissible_error_m=0.03)``."""
        return dataclasses.replace(self, **changes)

    def assuming_unidentified(self, autopilot: str | None) -> "Mission":
        """The mission with an unidentified ``autopilot`` vehicle's floors and gusts where its
        vehicle states none (:func:`gcs_regulator.theory.vehicle.unidentified`); itself otherwise."""
        from ..theory.vehicle import UNIDENTIFIED, unidentified

        if autopilot not in UNIDENTIFIED:
            return self
        v = unidentified(self.vehicle, autopilot)
        return (
            self
            if v == self.vehicle
            else dataclasses.replace(self, vehicle=v, unidentified_autopilot=autopilot)
        )

    @property
    def n_segments(self) -> int:
        return len(self.times_s) - 1

    @property
    def duration_s(self) -> float:
        return float(self.times_s[-1] - self.times_s[0])

    def segments(self) -> list[Segment]:
        return build_segments(
            self.waypoints_m,
            self.times_s,
            closed=self.closed,
            continuity=self.continuity,
            given=list(self.construction),
        )

    def exosystem(self, segments: list[Segment] | None = None) -> HybridExosystem:
        """The hybrid exosystem (of ``segments`` when the caller already built them)."""
        return exosystem_for(
            self.segments() if segments is None else segments, self.yaw_rad, self.start_yaw_rad
        )

    @property
    def ground_z_m(self) -> float:
        """The ground's height in the mission frame (z of home = −origin z)."""
        return -float(self.origin_m[2]) if self.origin_m is not None else 0.0

    def in_vehicle_frame(self) -> "Mission":
        """The same mission written in the vehicle's local frame (shifted by ``origin_m``)."""
        if self.origin_m is None:
            return self
        o = np.asarray(self.origin_m, float)
        start = None
        if self.start_state is not None:
            start = np.array(self.start_state, float)
            start[[0, 2, 4]] += o
        cons = tuple({k: np.asarray(v, float) + o for k, v in c.items()} for c in self.construction)
        return dataclasses.replace(
            self,
            waypoints_m=np.asarray(self.waypoints_m, float) + o,
            start_state=start,
            construction=cons,
            origin_m=None,
        )

    def lat_lon_alt(self, k: int) -> tuple[float, float, float] | None:
        """Waypoint ``k`` as (lat deg, lon deg, m above home) for a geodetic mission, else None."""
        if self.geo is None:
            return None
        p = np.asarray(self.waypoints_m[k], float)
        lat, lon, _ = nwu_to_geodetic([p[0], p[1], 0.0], self.geo.home_lat_lon_alt)
        return (float(lat), float(lon), float(p[2]))

    def start_or_first_waypoint(self) -> np.ndarray:
        """The mission's start state, or hovering at the first waypoint when it has none."""
        if self.start_state is not None:
            return np.asarray(self.start_state, float)
        x = np.zeros(12)
        x[[0, 2, 4]] = self.waypoints_m[0]
        x[10] = self.yaw_rad
        return x


def start_state_from(position_m, yaw_rad: float = 0.0, velocity_m_s=(0.0, 0.0, 0.0)) -> np.ndarray:
    """A 12-state (model frame) at rest attitude with the given position, velocity and yaw."""
    x = np.zeros(12)
    x[[0, 2, 4]] = position_m
    x[[1, 3, 5]] = velocity_m_s
    x[10] = yaw_rad
    return x
