"""Guards in flight: what ends a flight in the ``--on-loss`` policy's safe mode (docs/safety.md).

Each guard reads one tick (the state in the model frame, the phase, the error, d̂) and the
vehicle's own reports the link keeps (EKF_STATUS_REPORT, ESTIMATOR_STATUS, GPS_RAW_INT), and
names the fault it sees; :class:`Guards` runs them in order.  A report that never came is no
fault (the built-in vehicle's builtin face has no EKF_STATUS_REPORT): a guard on a report fires
only once that report has been good, each report on its own; one that was good and falls
silent is a fault after :data:`HEALTH_STALE_S` (its last word is no longer today's).  Times are
wall seconds (the persistence a fault needs).
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import numpy as np

from ..link.gcs import tries_for
from ..link.mavlink import mavlink

#: a degraded estimator or a lost GPS fix must persist this long (wall s) before the abort
ESTIMATOR_PERSIST_S = 0.5
#: d̂ outside the certified box this long (wall s) is reported (the verdict no longer holds);
#: outside DISTURBANCE_ABORT_FACTOR times the box this long ends the flight — a disturbance the
#: certificate does not cover by a wide margin (a real PX4 SIH's estimate wanders to 1.3 × the
#: default box in calm air: reported, not aborted; a 15 m/s wind on ArduCopter reached 2.8 ×)
DISTURBANCE_PERSIST_S = 1.0
DISTURBANCE_ABORT_FACTOR = 2.0
#: the EKF's own failsafe threshold (ArduCopter FS_EKF_THRESH default 0.8): a normalised
#: innovation variance above it is a degraded estimate
EKF_VARIANCE_LIMIT = 0.8
#: the estimator flags a position-controlled flight needs (MAVLink ESTIMATOR_STATUS_FLAGS, the
#: same bits in ArduPilot's EKF_STATUS_REPORT and PX4's ESTIMATOR_STATUS)
NEEDED_FLAGS = mavlink.ESTIMATOR_ATTITUDE | mavlink.ESTIMATOR_VELOCITY_HORIZ | mavlink.ESTIMATOR_POS_HORIZ_ABS
BAD_FLAGS = mavlink.ESTIMATOR_GPS_GLITCH | mavlink.ESTIMATOR_ACCEL_ERROR
#: a 3D fix or better (GPS_FIX_TYPE)
GOOD_FIX = mavlink.GPS_FIX_TYPE_3D_FIX
#: the vehicle's health reports the estimator guard reads, each with its own age
HEALTH_REPORTS = ("GPS_RAW_INT", "EKF_STATUS_REPORT", "ESTIMATOR_STATUS")
#: a health report that has been good and then falls silent this long (wall s) is a fault: the
#: guard would judge its last report forever (its stream asked again after a second,
#: :data:`gcs_regulator.link.streams.HEALTH_SILENT_S`, has not come back)
HEALTH_STALE_S = 3.0
#: ... and at least this many of its own usual intervals (a 1 Hz report over a lossy radio
#: misses one or two in a row now and then; the built-in vehicle's plain face streams at 1 Hz)
HEALTH_STALE_INTERVALS = 4.0


def stale_intervals(loss: float) -> float:
    """How many of a report's usual intervals it may stay silent before it is a fault:
    :data:`HEALTH_STALE_INTERVALS`, or, on a link losing the share ``loss`` of the vehicle's
    packets, as many as are lost in a row by chance with at most
    :data:`~gcs_regulator.link.gcs.GIVE_UP_PROBABILITY` (:func:`~gcs_regulator.link.gcs.tries_for`)."""
    if loss <= 0.0:
        return HEALTH_STALE_INTERVALS
    return max(HEALTH_STALE_INTERVALS, tries_for(min(loss, 0.95)))


def default_abort_error_m(permissible_error_m: float) -> float:
    """``--abort-error-m``'s default: the larger of 1 m and 20 ε_s."""
    return max(1.0, 20.0 * float(permissible_error_m))


@dataclass(frozen=True)
class Fence:
    """The box the vehicle must stay in (model frame NWU about home, m) and the lowest height
    allowed during the mission (m above home; -inf: none)."""

    lo_m: tuple[float, float, float]
    hi_m: tuple[float, float, float]
    floor_m: float

    @classmethod
    def around(cls, points_m, margin_m: float, min_clearance_m: float) -> "Fence":
        """The bounding box of ``points_m`` (n × 3: the mission's path, its start and home) grown
        by ``margin_m``; the floor at half the mission's clearance."""
        p = np.asarray(points_m, float).reshape(-1, 3)
        lo, hi = p.min(axis=0) - margin_m, p.max(axis=0) + margin_m
        floor = 0.5 * min_clearance_m if min_clearance_m > 0 else -np.inf
        return cls(tuple(map(float, lo)), tuple(map(float, hi)), float(floor))

    def breach(self, p_m, mission_phase: bool) -> str | None:
        p = np.asarray(p_m, float)
        lo, hi = np.asarray(self.lo_m), np.asarray(self.hi_m)
        if np.any(p < lo) or np.any(p > hi):
            return (
                f"left the fence box (x {lo[0]:.1f}..{hi[0]:.1f}, y {lo[1]:.1f}..{hi[1]:.1f}, "
                f"z {lo[2]:.1f}..{hi[2]:.1f} m) at ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m"
            )
        if mission_phase and p[2] < self.floor_m:
            return f"below half the mission's clearance: z = {p[2]:.2f} m < {self.floor_m:.2f} m"
        return None


def report_fault(kind: str, m) -> str | None:
    """What one health report (``kind``: one of :data:`HEALTH_REPORTS`) says is wrong with the
    vehicle's position estimate, or None."""
    if kind == "GPS_RAW_INT":
        if m.fix_type < GOOD_FIX:
            return f"GPS fix lost (GPS_RAW_INT fix_type {m.fix_type}, satellites {m.satellites_visible})"
        return None
    missing = NEEDED_FLAGS & ~int(m.flags)
    if missing or int(m.flags) & BAD_FLAGS:
        return f"estimator degraded ({kind} flags 0x{int(m.flags):x})"
    if kind == "EKF_STATUS_REPORT":
        worst = max(m.velocity_variance, m.pos_horiz_variance, m.compass_variance)
        if worst > EKF_VARIANCE_LIMIT:
            return f"estimator degraded (EKF_STATUS_REPORT variance {worst:.2f} > {EKF_VARIANCE_LIMIT:g})"
    return None


def estimator_fault(latest: dict) -> str | None:
    """What the vehicle's own reports say is wrong with its position estimate, or None."""
    for kind in HEALTH_REPORTS:
        m = latest.get(kind)
        if m is not None:
            why = report_fault(kind, m)
            if why is not None:
                return why
    return None


class Guards:
    """The guards of one flight; :meth:`check` once per tick returns the fault that ends it."""

    def __init__(self, fence: Fence | None, box_m_s2, clock=time.monotonic) -> None:
        self.fence = fence
        self.box = np.asarray(box_m_s2, float)
        self.clock = clock
        #: the health reports seen good at least once (a guard on a report fires only after)
        self.good_once: set[str] = set()
        #: per report: its age at the last check and its usual interval (a running mean, wall s)
        self._age: dict[str, float] = {}
        self._interval: dict[str, float] = {}
        self.estimator_bad_since: float | None = None
        #: the estimator fault this check returned (a lost position: fly.brake stops the vehicle first)
        self.estimator_fault: str | None = None
        #: the estimator fault seen at the last check, persisting or not (None: a good estimate)
        self.estimator_seen: str | None = None
        self.outside_box_since: float | None = None
        self.saturated_since: float | None = None
        #: wall seconds d̂ spent outside the certified box during the mission
        self.outside_box_s = 0.0
        #: what the pilot should know but does not end the flight (the loop logs each as an event)
        self.warnings: list[str] = []
        self._warned_box = False
        self._last_t: float | None = None
        self.climbed = False  # the vehicle has been above the fence's floor
        #: the constant disturbance the survey hover found: the certified box is about it
        self.centre = np.zeros(3)
        #: d̂'s spread over the last ``_air_window`` ticks above this (per axis) is today's air
        #: worsened past the certified one (None: no survey measured the air)
        self.air_limit: np.ndarray | None = None
        self._air_window: deque = deque()
        self._warned_air = False
        self._air_ticks = 0

    def todays_air(self, centre_m_s2, spread_limit_m_s2, window_ticks: int) -> None:
        """The survey hover's air (fly.airborne): the box about the constant it found, and the
        in-flight spread of d̂ that says the air has worsened past the certified one."""
        self.centre = np.asarray(centre_m_s2, float)
        self.air_limit = np.asarray(spread_limit_m_s2, float)
        self._air_window = deque(maxlen=max(int(window_ticks), 10))

    def check(
        self,
        latest: dict,
        p_m,
        d_hat_m_s2,
        phase: str,
        airborne: bool,
        ages_s: dict | None = None,
        loss: float = 0.0,
    ) -> str | None:
        """The fault that ends the flight, or None; ``ages_s``: each report's age (wall s);
        ``loss``: the share of the vehicle's packets the link loses (a silence it explains is
        not a fault)."""
        now = self.clock()
        dt = 0.0 if self._last_t is None else now - self._last_t
        self._last_t = now
        stale = self._stale(ages_s or {}, dt, loss)
        if stale is not None:
            return stale
        why = None
        for kind in HEALTH_REPORTS:
            m = latest.get(kind)
            if m is None:
                continue
            bad = report_fault(kind, m)
            if bad is None:
                self.good_once.add(kind)
            elif kind in self.good_once and why is None:
                why = bad
        if why is None:
            self.estimator_bad_since = None
            self.estimator_seen = None
        else:
            self.estimator_seen = why
            self.estimator_bad_since = (
                self.estimator_bad_since if self.estimator_bad_since is not None else now
            )
            if now - self.estimator_bad_since >= ESTIMATOR_PERSIST_S:
                self.estimator_fault = why
                return why
        if self.fence is not None and airborne:
            # the floor once the vehicle has risen above it: a ground start in the stack's own
            # position control (--setpoints position) climbs to it after the mission clock starts
            self.climbed = self.climbed or float(p_m[2]) >= self.fence.floor_m
            breach = self.fence.breach(p_m, phase in ("mission", "hover") and self.climbed)
            if breach is not None:
                return breach
        if phase in ("mission", "hover") and np.any(
            self.box > 0
        ):  # (a zero axis beside others: the mission file is refused)
            d = np.asarray(d_hat_m_s2, float)
            self._air(d)
            return self._disturbance(d - self.centre, now, dt)
        return None

    def _air(self, d) -> None:
        """d̂'s spread over the window against today's certified air: a warning, once."""
        if self.air_limit is None or self._warned_air:
            return
        w = self._air_window
        w.append(d)
        self._air_ticks += 1
        if len(w) < w.maxlen or self._air_ticks % 10:  # judged every tenth tick
            return
        spread = np.std(np.array(w), axis=0)
        if bool(np.any(spread > self.air_limit)):
            self._warned_air = True
            s, lim = spread, self.air_limit
            self.warnings.append(
                f"the disturbance estimate varies more than the air certified: its spread ({s[0]:.3f}, {s[1]:.3f}, "
                f"{s[2]:.3f}) m/s^2 over the last {len(w)} ticks is past ({lim[0]:.3f}, {lim[1]:.3f}, {lim[2]:.3f}) m/s^2 "
                "(the air worsened, or the manoeuvres excite a mismatch the vehicle file does not state): the check's "
                "verdict does not cover this flight"
            )

    def _stale(self, ages_s: dict, dt: float, loss: float = 0.0) -> str | None:
        """A health report that was good and has fallen silent for :data:`HEALTH_STALE_S`, and
        for :func:`stale_intervals` of its usual interval."""
        intervals = stale_intervals(loss)  # once per check, not per report
        for kind in HEALTH_REPORTS:
            age = ages_s.get(kind)
            if age is None:
                continue
            before = self._age.get(kind)
            if before is not None and age < before:  # a fresh one came, this long after the last
                gap = before + dt - age
                mean = self._interval.get(kind)
                self._interval[kind] = gap if mean is None else 0.9 * mean + 0.1 * gap
            self._age[kind] = age
            limit = max(HEALTH_STALE_S, intervals * self._interval.get(kind, 0.0))
            if kind in self.good_once and age >= limit:
                return (
                    f"the vehicle's {kind} silent for {age:.1f} s (its stream stopped, asked again after 1 s: "
                    "another station's stream rates?): its estimate can no longer be judged"
                )
        return None

    def _disturbance(self, d, now: float, dt: float) -> str | None:
        """d̂ against the certified box: outside it for DISTURBANCE_PERSIST_S a warning (once),
        outside DISTURBANCE_ABORT_FACTOR × the box for as long the fault that ends the flight."""
        c = self.centre
        said = f"disturbance estimate ({d[0] + c[0]:.2f}, {d[1] + c[1]:.2f}, {d[2] + c[2]:.2f}) m/s^2 outside"
        if np.any(c):
            said += f" (about today's ({c[0]:.2f}, {c[1]:.2f}, {c[2]:.2f}) m/s^2)"
        b = self.box
        if bool(np.any(np.abs(d) > b)):
            self.outside_box_s += dt
            self.outside_box_since = self.outside_box_since if self.outside_box_since is not None else now
            if now - self.outside_box_since >= DISTURBANCE_PERSIST_S and not self._warned_box:
                self._warned_box = True
                self.warnings.append(
                    f"{said} the certified box ±({b[0]:g}, {b[1]:g}, {b[2]:g}) for {DISTURBANCE_PERSIST_S:g} s: "
                    "the check's verdict does not cover this flight"
                )
        else:
            self.outside_box_since = None
        if bool(np.any(np.abs(d) > DISTURBANCE_ABORT_FACTOR * b)):
            self.saturated_since = self.saturated_since if self.saturated_since is not None else now
            if now - self.saturated_since >= DISTURBANCE_PERSIST_S:
                return (
                    f"{said} {DISTURBANCE_ABORT_FACTOR:g} x the certified box ±({b[0]:g}, {b[1]:g}, {b[2]:g}) "
                    f"for {DISTURBANCE_PERSIST_S:g} s"
                )
        else:
            self.saturated_since = None
        return None
