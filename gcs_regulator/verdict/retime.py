"""Affordable missions (the paper's stated aim): the fastest timing of the same mandatory
waypoints that the vehicle can fly from where it is, optionally with a lead-in segment.

What is optimised: the total mission time Σ T_j over the segment durations T_j (waypoints
and their order fixed; construction points given in absolute coordinates stay, c1-derived
ones follow the new durations).  Subject to, on the predicted linear response of the
check: every jump's exact dwell time × (1 + margin) ≤ T_j (with a lead-in, also its own
dwell ≤ ``lead_in_dwell_s``, 1 s: the lead-in exists to collapse it), peak tilt ≤ the tilt limit,
thrust (attitude plant) or rotor speeds (rotor plant) within their limits; and the
nonlinear simulation (sample-and-hold at the fly loop's rate) meets ε_s at every waypoint.

How: (1) a global time scale s (T_j = s T_j⁰) by doubling then bisection on the linear
check; the nonlinear simulation of that uniform result is verified (s grows 5 % at a time
until it passes); (2) per-segment coordinate descent, shrinking each T_j by bisection with
the linear check as oracle; (3) nonlinear verification of the result — if it fails, the
uniform result is returned.  Every loop is bounded, so it terminates; the result is never
longer than the uniform scaling that passed.  Pure: no I/O.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from .check import run_check
from .check_report import finite_or_none
from ..theory.design import Design
from ..mission.core import Mission
from .question import SURVEY_S
from .simulate import simulate

MIN_SEGMENT_S = 0.5


@dataclass(frozen=True)
class PlanResult:
    feasible: bool
    reason: str
    mission: Mission | None
    durations_old_s: tuple
    durations_new_s: tuple
    total_old_s: float
    total_new_s: float
    uniform_scale: float
    dwell_exact_s: tuple = ()
    peak_tilt_rad: tuple = ()
    waypoint_errors_m: tuple = ()
    lead_in_s: float | None = None
    checks: int = 0
    simulations: int = 0
    notes: tuple = field(default_factory=tuple)

    def to_json(self) -> dict:
        """The ``plan --json`` object; JSON has no NaN or infinity: those are null."""
        d = dataclasses.asdict(self)
        d.pop("mission")
        return {k: (finite_or_none(v) if isinstance(v, float) else v) for k, v in d.items()}


def with_durations(mission: Mission, durations) -> Mission:
    t = mission.times_s[0] + np.concatenate([[0.0], np.cumsum(durations)])
    return dataclasses.replace(mission, times_s=t)


def lead_in_mission(mission: Mission, start_state, lead_s: float, durations) -> Mission:
    """Prepend a segment from the start position/velocity to the first waypoint, joining the
    first segment with its velocity (C1), as an explicit-c1 open mission; the lead-in also
    turns from the start yaw to the mission's yaw."""
    base = with_durations(mission, durations)
    segs = base.segments()
    x = np.asarray(start_state, float)
    p_s, v_s = x[[0, 2, 4]], x[[1, 3, 5]]
    first = segs[0].control_points_m
    v1 = 3.0 * (first[1] - first[0]) / segs[0].duration_s
    lead = np.array([p_s, p_s + v_s * lead_s / 3.0, first[0] - v1 * lead_s / 3.0, first[0]])
    cons = [{"p1_m": lead[1], "p2_m": lead[2]}] + [
        {"p1_m": s.control_points_m[1], "p2_m": s.control_points_m[2]} for s in segs
    ]
    wp = np.vstack([p_s, base.waypoints_m])
    t = base.times_s[0] + np.concatenate([[0.0], lead_s + base.times_s - base.times_s[0]])
    return dataclasses.replace(
        base,
        name=base.name + "-lead-in",
        waypoints_m=wp,
        times_s=t,
        closed=False,
        continuity="c1",
        construction=tuple(cons),
        start_state=x,
        start_yaw_rad=float(x[10]),
    )


def _limits_ok(
    report, design: Design, margin: float, lead_in_dwell_s: float | None = None
) -> tuple[bool, str]:
    v = design.plant.vehicle
    if lead_in_dwell_s is not None and report.segments[0].dwell_time_exact_s > lead_in_dwell_s:
        return (
            False,
            f"lead-in: first dwell {report.segments[0].dwell_time_exact_s:.2f} s above {lead_in_dwell_s:g} s",
        )
    for s in report.segments:
        if not s.clear_of_ground:  # no timing lifts a path off the ground
            h = min(s.min_height_m, s.min_height_flown_m)
            return (
                False,
                f"segment {s.index}: comes to {h:.2f} m above the ground (clearance {s.min_clearance_m:g} m; raise it with [mission] origin_m)",
            )
        if (
            s.verdict_dwell_s * (1.0 + margin) > s.available_s
        ):  # the check's verdict: the loop as flown, robust over the disturbance box, gusts and noise
            return (
                False,
                f"segment {s.index}: robust dwell {s.verdict_dwell_s:.2f} s (+{margin:.0%}) exceeds its {s.available_s:.2f} s",
            )
        # the predicted response's limits that a timing can change (the attitude setpoint's tilt
        # from a large initial error cannot: fly clips it, the nonlinear verification judges it)
        if s.peak_tilt_rad > v.tilt_limit_rad:
            return (
                False,
                f"segment {s.index}: peak tilt {np.degrees(s.peak_tilt_rad):.1f} deg beyond the tilt limit {np.degrees(v.tilt_limit_rad):.0f} deg",
            )
        if design.plant.name == "rotor":
            if s.peak_input > v.rotor_limit_rad_s or s.min_input < 0:
                return False, f"segment {s.index}: rotor speed outside [0, {v.rotor_limit_rad_s:.0f}] rad/s"
        elif s.peak_input > v.max_thrust_n or s.min_input < 0:
            return False, f"segment {s.index}: thrust outside [0, {v.max_thrust_n:.1f}] N"
    return True, ""


#: the regulator's own take-off: average climb speed (m/s) and the shortest climb (s)
TAKEOFF_CLIMB_M_S = 0.6
TAKEOFF_MIN_S = 4.0


def takeoff_height_m(mission: Mission) -> float:
    """The height the take-off climbs to (vehicle frame, m above home): the first waypoint's,
    and at least the mission's clearance above the ground."""
    return max(float(mission.waypoints_m[0][2]), mission.ground_z_m + mission.min_clearance_m)


def takeoff_mission(mission: Mission, ground_state) -> Mission:
    """A vertical rest-to-rest climb from where the vehicle stands to :func:`takeoff_height_m`
    (one C2 Bézier segment, zero end velocities), turning to the mission's yaw — the exosystem
    the regulator tracks from the ground.  Same design, vehicle and ε_s as ``mission``."""
    x = np.asarray(ground_state, float)
    top = np.array([x[0], x[2], takeoff_height_m(mission)])
    climb = top[2] - x[4]
    T = max(TAKEOFF_MIN_S, climb / TAKEOFF_CLIMB_M_S)
    return dataclasses.replace(
        mission,
        name=mission.name + "-takeoff",
        waypoints_m=np.vstack([x[[0, 2, 4]], top]),
        times_s=np.array([0.0, T]),
        closed=False,
        continuity="c2",
        construction=(),
        start_state=x,
        start_yaw_rad=float(x[10]),
        origin_m=None,
    )


def hover_state(mission: Mission) -> np.ndarray:
    """The state at the end of ``mission``: at rest, level, at its last waypoint and yaw."""
    x = np.zeros(12)
    x[[0, 2, 4]] = mission.waypoints_m[-1]
    x[10] = mission.yaw_rad
    return x


def confirm_nonlinear(report, rate_hz: float = 50.0):
    """``check --nonlinear``: the report with the nonlinear simulation of its mission from its
    start state — the design plant with its limits (thrust range, tilt and rotor clipping),
    sample-and-hold at ``rate_hz`` — the same one ``plan`` verifies with.  It *tracks* when it
    does not diverge and meets ε_s at every waypoint."""
    m = report.mission
    r = simulate(m, report.design, report.start_state, dt=2e-3, control_rate_hz=rate_hz)
    wp = r.waypoint_errors()
    tracked = not r.diverged and bool(np.all(wp < m.permissible_error_m))
    return dataclasses.replace(
        report,
        nonlinear={
            "tracked": tracked,
            "waypoint_errors_m": [float(e) for e in wp],
            "peak_tilt_rad": float(r.peak_tilt_rad) if not r.diverged else None,
            "diverged": bool(r.diverged),
        },
    )


#: lead-in durations tried (s) as multiples of the distance at this average speed (m/s), and their bounds
LEAD_IN_SPEED_M_S = 0.5
LEAD_IN_MIN_S = 2.0
LEAD_IN_MAX_S = 60.0


def lead_in(
    mission: Mission, design: Design, start_state, *, disturbance_model=True, rate_hz: float = 50.0, **check
):
    """The shortest lead-in (from a geometric ladder) that makes ``mission`` — its own segment
    durations kept — feasible from ``start_state``: a C1 Bézier segment from the start
    position and velocity to the first waypoint, entering it with the first segment's velocity
    (:func:`lead_in_mission`).  Returns (mission with the lead-in, lead-in duration s, its
    check report); the report of the longest try when none passes (``feasible`` False).
    ``check``: more of :func:`~gcs_regulator.verdict.check.run_check`'s keywords (the box, the
    gusts, the drift, the noise's sigma)."""
    x0 = np.asarray(start_state, float)
    first = mission.segments()[0].control_points_m[0]
    dist = float(np.linalg.norm(first - x0[[0, 2, 4]]))
    durations = np.diff(
        mission.times_s
    )  # the segments' durations, closed or open (build_segments takes them from times_s)
    lead_s = max(LEAD_IN_MIN_S, dist / LEAD_IN_SPEED_M_S)
    while True:
        m = lead_in_mission(mission, x0, lead_s, durations)
        rep = run_check(m, design, x0, disturbance_model=disturbance_model, rate_hz=rate_hz, **check)
        # no lead-in helps when the gusts and the estimate's noise alone reach ε_s
        if rep.feasible or lead_s >= LEAD_IN_MAX_S or rep.floor_m >= m.permissible_error_m:
            return m, lead_s, rep
        lead_s = min(lead_s * 1.5, LEAD_IN_MAX_S)


def confirm_limits(report, rate_hz: float):
    """The report, confirmed by the nonlinear simulation with the limits where only the limits
    fail (``fly`` clips the setpoints it sends)."""
    if not report.feasible and not report.within_limits and all(s.timing_ok for s in report.segments):
        return confirm_nonlinear(report, rate_hz)
    return report


def from_hover(
    mission: Mission,
    design: Design,
    hover,
    *,
    disturbance_model=True,
    rate_hz: float = 50.0,
    settled_s: float | None = SURVEY_S,
    **check,
):
    """From a hover the disturbance estimate has converged in for ``settled_s``: (mission with
    the shortest lead-in the loop as flown certifies, its duration s, the report with the limits
    confirmed) — :func:`lead_in`, then :func:`confirm_limits`."""
    m, lead_s, rep = lead_in(
        mission,
        design,
        hover,
        disturbance_model=disturbance_model,
        rate_hz=rate_hz,
        settled_s=settled_s,
        **check,
    )
    return m, lead_s, confirm_limits(rep, rate_hz)


def from_ground(
    mission: Mission, design: Design, ground_state, *, disturbance_model=True, rate_hz: float = 50.0, **check
):
    """The question ``fly``'s gate asks before arming a vehicle standing on the ground, and the
    one ``check`` asks by default: the regulator's take-off climb from ``ground_state``
    (:func:`takeoff_mission`), then from its predicted hover the lead-in to the first waypoint
    and the mission (:func:`from_hover`).  Returns (take-off mission, hover state, mission with
    its lead-in, lead-in s, report)."""
    takeoff = takeoff_mission(mission, ground_state)
    hover = hover_state(takeoff)
    m, lead_s, rep = from_hover(
        mission, design, hover, disturbance_model=disturbance_model, rate_hz=rate_hz, **check
    )
    return takeoff, hover, m, lead_s, rep


def ground_under_first_waypoint(mission: Mission) -> np.ndarray:
    """Where a vehicle flying ``mission`` stands before take-off by default: at rest on the
    mission's ground under its first waypoint, facing its start yaw (model frame, 12 states)."""
    x = np.zeros(12)
    first = mission.waypoints_m[0]
    x[0], x[2], x[4] = first[0], first[1], mission.ground_z_m
    if mission.start_state is not None:
        x[10] = mission.start_state[10]
    elif mission.start_yaw_rad is not None:
        x[10] = mission.start_yaw_rad
    return x


class _Oracle:
    def __init__(self, mission, design, start, margin, lead_in, rate_hz, lead_in_dwell_s):
        self.mission, self.design, self.start, self.margin, self.lead_in, self.rate_hz = (
            mission,
            design,
            start,
            margin,
            lead_in,
            rate_hz,
        )
        self.lead_in_dwell_s = lead_in_dwell_s if lead_in else None
        self.checks = 0
        self.sims = 0

    def build(self, T: np.ndarray) -> Mission:
        if self.lead_in:
            return lead_in_mission(self.mission, self.start, float(T[0]), T[1:])
        return with_durations(self.mission, T)

    def linear(self, T) -> tuple[bool, str, object]:
        if np.any(T < MIN_SEGMENT_S):
            return False, f"a segment shorter than {MIN_SEGMENT_S} s", None
        m = self.build(T)
        self.checks += 1
        rep = run_check(m, self.design, self.start, grid_step_s=0.1, rate_hz=self.rate_hz)
        ok, why = _limits_ok(rep, self.design, self.margin, self.lead_in_dwell_s)
        return ok, why, rep

    def nonlinear(self, T) -> tuple[bool, str, np.ndarray]:
        m = self.build(T)
        self.sims += 1
        r = simulate(m, self.design, self.start, dt=2e-3, control_rate_hz=self.rate_hz)
        wp = r.waypoint_errors()
        if r.diverged:
            return False, "the nonlinear simulation diverges", wp
        bad = np.nonzero(wp >= m.permissible_error_m)[0]
        if bad.size:
            return False, f"nonlinear simulation misses waypoint {bad[0] + 2} by {wp[bad[0]]:.3g} m", wp
        return True, "", wp


def retime(
    mission: Mission,
    design: Design,
    start_state=None,
    *,
    margin: float = 0.10,
    lead_in: bool = False,
    rate_hz: float = 50.0,
    max_scale: float = 16.0,
    rel_tol: float = 0.01,
    rounds: int = 1,
    lead_in_dwell_s: float = 1.0,
) -> PlanResult:
    """The fastest feasible timing of ``mission`` from ``start_state`` (see the module doc)."""
    # long: the search's stages (uniform scale, per segment, lead-in, verification) share its oracle and its notes
    start = np.asarray(mission.start_or_first_waypoint() if start_state is None else start_state, float)
    T_old = np.diff(mission.times_s)
    orc = _Oracle(mission, design, start, margin, lead_in, rate_hz, lead_in_dwell_s)
    T0 = T_old.copy()
    fixed = np.zeros(len(T_old))  # the part of each duration the uniform scale does not touch
    if lead_in:
        # a generous lead-in (≈ 0.5 m/s average), fixed during the uniform stage, then shrunk
        dist = float(np.linalg.norm(start[[0, 2, 4]] - mission.waypoints_m[0]))
        T0 = np.concatenate([[0.0], T_old])
        fixed = np.concatenate([[max(4.0, 2.0 * dist)], np.zeros(len(T_old))])
        # the lead-in must collapse the first dwell (≤ lead_in_dwell_s): lengthen it until it does
        while fixed[0] < 120.0:
            rep_ok, why_l, _ = orc.linear(fixed + np.concatenate([[0.0], T_old]))
            if rep_ok or not why_l.startswith("lead-in"):
                break
            fixed[0] *= 1.5
    notes = []

    def result(feasible, reason, T=None, wp=(), s=float("nan")):
        m = orc.build(T) if T is not None else None
        rep = run_check(m, design, start, rate_hz=rate_hz) if m is not None else None
        return PlanResult(
            feasible,
            reason,
            m,
            tuple(T_old),
            tuple(T) if T is not None else (),
            float(T_old.sum()),
            float(np.sum(T)) if T is not None else float("nan"),
            s,
            tuple(x.dwell_time_exact_s for x in rep.segments) if rep else (),
            tuple(x.peak_tilt_rad for x in rep.segments) if rep else (),
            tuple(float(e) for e in wp),
            float(T[0]) if (lead_in and T is not None) else None,
            orc.checks,
            orc.sims,
            tuple(notes),
        )

    # (1) uniform scale: double until feasible, then bisect down
    hi = 1.0
    ok, why, _ = orc.linear(fixed + T0 * hi)
    while not ok:
        hi *= 2.0
        if hi > max_scale:
            return result(False, f"infeasible in any time up to {max_scale:g}x the given durations: {why}")
        ok, why, _ = orc.linear(fixed + T0 * hi)
    lo = max(MIN_SEGMENT_S / float(np.min(T_old)), hi / 64.0)
    if orc.linear(fixed + T0 * lo)[0]:
        hi = lo
    else:
        while hi / lo > 1.0 + rel_tol:
            mid = np.sqrt(lo * hi)
            if orc.linear(fixed + T0 * mid)[0]:
                hi = mid
            else:
                lo = mid
    s = hi
    for _ in range(30):  # lengthen 5 % at a time until the nonlinear simulation meets eps_s
        ok, why, wp = orc.nonlinear(fixed + T0 * s)
        if ok:
            break
        s *= 1.05
    else:
        return result(False, f"the nonlinear simulation never meets eps_s (last: {why})")
    uniform = fixed + T0 * s
    uniform_wp = wp
    notes.append(
        f"uniform scale {s:.4f} of the given durations passes the check and the nonlinear simulation"
    )
    # (2) coordinate descent, segment by segment: the linear check finds how far T_j can
    # shrink; the nonlinear simulation then confirms it, or a short bisection backs off, so
    # the timing stays verified after every segment
    T = uniform.copy()
    wp = uniform_wp
    for _ in range(rounds):
        for j in range(len(T)):
            lo_j, hi_j = MIN_SEGMENT_S, T[j]
            trial = T.copy()
            trial[j] = lo_j
            if not orc.linear(trial)[0]:
                while hi_j / lo_j > 1.0 + rel_tol:
                    mid = np.sqrt(lo_j * hi_j)
                    trial[j] = mid
                    if orc.linear(trial)[0]:
                        hi_j = mid
                    else:
                        lo_j = mid
                trial[j] = hi_j
            if trial[j] >= T[j] * (1.0 - rel_tol):
                continue
            good, bad = T[j], trial[j]
            ok, why, wp_t = orc.nonlinear(trial)
            if ok:
                T, wp = trial, wp_t
                continue
            for _ in range(3):
                mid = 0.5 * (good + bad)
                trial[j] = mid
                ok, why, wp_t = orc.nonlinear(trial)
                if ok:
                    good, wp = mid, wp_t
                else:
                    bad = mid
            T[j] = good
    return result(True, "", T, wp, s)
