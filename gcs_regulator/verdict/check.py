"""The pre-flight check (sections 3.2–3.4): per-jump dwell times from the start state.

For jump j (segment j starting at t_j) the state error just after the jump is
ε0_j = x(t_j) − Π w0_j (eq. (36)); x(t_1) is the start state and x(t_j), j ≥ 2, is where
the *linear* closed loop is at t_j, propagated exactly by the matrix exponential of the
augmented system [[A − BK, BL], [0, S]] (eq. (14)).  Within the segment
ε(t) = C e^{(A−BK)(t−t_j)} ε0_j (eq. (35)); :mod:`gcs_regulator.theory.dwell` turns that into the
paper / bound / exact dwell times.  Pure: no I/O.
"""

from __future__ import annotations

import numpy as np

from ..theory.design import Design
from ..theory.disturbance import (
    DisturbanceModel,
    disturbance_model,
)
from ..errors import DesignError, InputError
from ..theory.dwell import Modes, dwell_times, max_initial_error, paper_dwell_time
from ..theory.exosystem import flow
from .check_report import CheckReport, SegmentCheck
from .flown import as_flown, bounds_given
from .linear_loop import linear_response, propagate_linear, robust_dwell_times
from .memo import by_identity
from .question import DEFAULT_CONFIDENCE, GATES
from ..mission.core import Mission
from ..theory.bezier import Segment


def input_limits_warnings(
    design: Design, x: np.ndarray, w: np.ndarray
) -> tuple[float, float, float, list[str]]:
    """Peak tilt, peak/min input along a predicted response, and its violations of the limits."""
    from ..theory.model import tilt_angle

    v = design.plant.vehicle
    u = design.control(x, w)
    tilt = float(np.max(tilt_angle(x.T))) if len(x) else 0.0
    warn = []
    if tilt > v.tilt_limit_rad:
        warn.append(
            f"peak tilt {np.degrees(tilt):.1f} deg exceeds the tilt limit {np.degrees(v.tilt_limit_rad):.0f} deg (linear region left)"
        )
    if design.plant.name == "rotor":
        hi, lo = float(np.max(u)), float(np.min(u))
        if hi > v.rotor_limit_rad_s:
            warn.append(f"rotor speed {hi:.0f} rad/s exceeds the limit {v.rotor_limit_rad_s:.0f} rad/s")
        if lo < 0:
            warn.append(f"rotor speed command {lo:.0f} rad/s is negative")
    else:
        hi, lo = float(np.max(u[:, 0])), float(np.min(u[:, 0]))
        if hi > v.max_thrust_n:
            warn.append(f"thrust {hi:.1f} N exceeds the maximum {v.max_thrust_n:.1f} N")
        if lo < 0:
            warn.append(f"thrust command {lo:.1f} N is negative")
        sp_tilt = float(np.max(np.hypot(u[:, 1], u[:, 2])))
        if sp_tilt > v.tilt_limit_rad:
            warn.append(
                f"attitude setpoint {np.degrees(sp_tilt):.1f} deg beyond the tilt limit {np.degrees(v.tilt_limit_rad):.0f} deg (fly clips it)"
            )
    return tilt, hi, lo, warn


#: the loop rate the check analyses by default: ``fly``'s (Hz)
DEFAULT_RATE_HZ = 50.0
#: the noise floor is this many σ of the stochastic form by default
DEFAULT_NOISE_SIGMA = 3.0
#: a start this far below the ground's height (m) still counts as standing on it
GROUND_TOLERANCE_M = 0.05


def _predicted(mission: Mission, design: Design, modes: Modes, x, segments, exo, grid_step_s: float):
    """Segment by segment from ``x``: the state error after each jump (eq. (36)), the linear
    response over the segment (eq. (33)) on a grid, its limits and its lowest point, and the
    state at the next jump (exact, expm).  Returns (per-segment dicts, ε0 list, grids)."""
    C = design.plant.C
    ground = mission.ground_z_m  # home's height in the mission frame
    out, eps_list = [], []
    tg, eg, xg = [], [], []
    for j, seg in enumerate(segments):
        w0 = exo.w0[j]
        eps0 = x - design.Pi @ w0
        eps_list.append(eps0)
        T = seg.duration_s
        dt = np.linspace(0.0, T, max(int(np.ceil(T / grid_step_s)), 1) + 1)
        xs = linear_response(design, modes, eps0, w0, dt)
        ws = flow(np.broadcast_to(w0, (dt.size, w0.size)), dt)  # within the segment, before the next jump
        tilt, hi, lo, violations = input_limits_warnings(design, xs, ws)
        tg.append(seg.t_start_s + dt)
        eg.append(np.linalg.norm((xs @ C.T) - ws @ design.Q.T, axis=1))
        xg.append(xs)
        t_low, z_low = seg.lowest_point()
        if j == len(segments) - 1 and exo.back_s > 0:  # the turn-back to the final waypoint after it
            tb = seg.t_end_s + np.linspace(0.0, exo.back_s, 401)
            zb = exo(tb)[:, 8]
            if zb.min() < z_low:
                t_low, z_low = float(tb[np.argmin(zb)]), float(zb.min())
        heights = xs[:, 4] - ground
        if j == 0 and heights[0] >= -GROUND_TOLERANCE_M:
            # a start on (or just above) the ground climbs out first: the clearance holds from
            # the moment the predicted path has risen to it (a start below the ground is refused)
            above = np.nonzero(heights >= mission.min_clearance_m)[0]
            if len(above):
                heights = np.where(np.arange(len(heights)) >= above[0], heights, np.inf)
        k_low = int(np.argmin(heights))
        out.append(
            dict(
                seg=seg,
                w0=w0,
                tilt=tilt,
                hi=hi,
                lo=lo,
                violations=violations,
                low=(z_low - ground, t_low),
                low_flown=(float(heights[k_low]), seg.t_start_s + float(dt[k_low])),
            )
        )
        x = propagate_linear(design, x, w0, T)
    return out, eps_list, tg, eg, xg


def _segment_warnings(
    mission: Mission, j: int, seg, o: dict, res, robust, box, sampled, flown_info, rate_hz, probable=None
) -> list:
    """What the check says of segment ``j`` beyond its numbers: the bound against the exact time,
    the clearance, the box, the loop as flown and the smallest ε_s it holds."""
    eps_s = mission.permissible_error_m
    warn = []
    if res.bound_s[j] > seg.duration_s >= res.exact_s[j]:
        warn.append("feasible by the exact response, but the rigorous bound exceeds the segment time")
    clear = mission.min_clearance_m
    for what, (h, t) in (("planned path", o["low"]), ("predicted flown path", o["low_flown"])):
        if h < clear:
            warn.append(
                f"the {what} comes to {h:.2f} m above the ground at t = {t:.1f} s "
                + (f"({-h:.2f} m below it)" if h < 0 else f"(clearance {clear:g} m)")
                + ("; set [mission] origin_m to raise the mission" if mission.origin_m is None else "")
            )
    if robust[j] > seg.duration_s >= res.exact_s[j]:
        warn.append(
            f"feasible without disturbances, but a constant disturbance within ±{list(box)} m/s² can keep the error above eps_s "
            f"for {robust[j]:.2f} s"
            if np.isfinite(robust[j])
            else f"feasible without disturbances, but a constant disturbance within ±{list(box)} m/s² keeps the error above eps_s for ever "
            "(the regulator has no internal model of it)"
        )
    if probable is not None:
        if not probable.dwell_s[j] <= seg.duration_s:
            warn.append(
                f"the loop as flown is within eps_s at the segment's end with p = {probable.p_meet[j]:.4f} only "
                f"(< {probable.confidence:g}); smallest eps_s at {probable.confidence:g} here: {probable.min_permissible_error_m[j]:.4f} m"
            )
    elif sampled is not None:
        floor = sampled.gust_peak_m + sampled.drift_peak_m + sampled.noise_floor_m
        if floor >= eps_s:
            warn.append(
                f"the gusts, the drift and the estimate's noise alone keep the error at {floor:.4f} m >= eps_s {eps_s:g} m: "
                f"it never settles; smallest eps_s this vehicle can hold here: {sampled.min_permissible_error_m[j]:.4f} m"
            )
        elif sampled.robust_s[j] > seg.duration_s:
            warn.append(
                f"the loop as flown ({rate_hz:g} Hz, {flown_info.loop_delay_s * 1e3:g} ms delay"
                + (", gusts, drift and noise floor" if floor > 0 else "")
                + f") settles in {sampled.robust_s[j]:.2f} s > {seg.duration_s:.2f} s available; "
                f"smallest eps_s this vehicle can hold here: {sampled.min_permissible_error_m[j]:.4f} m"
            )
    return warn


def run_check(
    mission: Mission,
    design: Design,
    start_state=None,
    grid_step_s: float = 0.02,
    *,
    disturbance_m_s2=None,
    disturbance_model: DisturbanceModel | None | bool = True,
    rate_hz: float | None = DEFAULT_RATE_HZ,
    gust_m_s2=None,
    noise_sigma: float | None = DEFAULT_NOISE_SIGMA,
    drift_m_s3=None,
    settled_s: float | None = None,
    confidence: float | None = DEFAULT_CONFIDENCE,
    gate: str = "probable",
) -> CheckReport:
    """Dwell-time check of every jump of ``mission`` from ``start_state`` (model frame).

    ``disturbance_m_s2`` is the box of constant disturbance accelerations the verdict must hold
    for (default: the mission's ``[design] disturbance_m_s2``; zeros: the nominal check).
    ``disturbance_model``: True (the default) builds the internal model with the mission's
    estimator bandwidth, a :class:`DisturbanceModel` is used as given, False/None analyses the
    paper's plain regulator u = u0 − K x + L w.

    ``rate_hz``: the loop as flown (:mod:`gcs_regulator.verdict.flown`) at that rate, with the vehicle's
    loop delay, gusts (``gust_m_s2``, default the mission's ``[design] gust_m_s2`` or the
    vehicle's), the drift of the disturbance's slow course (``drift_m_s3``, default the
    vehicle's) and its estimate noise (k σ with ``noise_sigma`` = k, None: the bounded worst
    case) — the verdict uses its robust dwell times; None: the continuous loop only.

    ``settled_s``: the start is a hover in which the disturbance estimate has converged for that
    long (the question ``fly``'s gate asks: what that hover leaves of d̄ unknown, not the whole
    box); None: d̂ starts at 0.  ``confidence`` P: the probable answer
    (:mod:`gcs_regulator.verdict.probable`) at P, where the vehicle states a stochastic model
    of its variation (None: not computed).  ``gate`` ``"probable"`` (the verdict is the probable
    answer where there is one) or ``"worst-case"``.
    """
    # long: the check's steps in order (prediction, dwell times, the box, the loop as flown, the report), each a call; what is left is their wiring
    x = np.asarray(mission.start_or_first_waypoint() if start_state is None else start_state, float)
    eps_s = mission.permissible_error_m
    segments: list[Segment] = mission.segments()
    exo = mission.exosystem(segments)
    modes = _modes(design)
    C = design.plant.C
    x_start = x.copy()
    out, eps_list, tg, eg, xg = _predicted(mission, design, modes, x, segments, exo, grid_step_s)
    res = dwell_times(modes, C, np.array(eps_list), eps_s, alpha_paper=design.alpha)
    bad = [
        j + 1
        for j in range(len(segments))
        if not (np.all(np.isfinite(eps_list[j])) and np.isfinite(res.output_error_norm[j]))
        or np.isnan(res.exact_s[j])
    ]
    if bad:  # never a nan in a table or a PASS: the input is what is wrong
        raise InputError(
            f"{mission.source}: segment {bad[0]}: the check cannot be computed (a value is not finite: "
            "a waypoint, time or start state out of any physical range?)"
        )
    box = tuple(
        float(v) for v in (mission.design.disturbance_m_s2 if disturbance_m_s2 is None else disturbance_m_s2)
    )
    if disturbance_model is True:
        dm = _disturbance_model(design, mission.design.estimator_bandwidth_rad_s)
    else:
        dm = disturbance_model or None
    if any(box):
        robust, robust_bound = robust_dwell_times(
            design,
            dm,
            eps_list,
            [seg.duration_s for seg in segments],
            box,
            eps_s,
            mission.vehicle.loop_delay_s,
            settled_s,
        )
    else:
        robust, robust_bound = res.exact_s, res.bound_s
    paper1 = paper_dwell_time(res.output_error_norm, eps_s, 1.0)
    if gate not in GATES:
        raise InputError(f"gate {gate!r}: must be one of {', '.join(GATES)}")
    sampled, flown_info, probable = as_flown(
        mission,
        design,
        dm,
        exo,
        x_start,
        box,
        gust_m_s2,
        rate_hz,
        noise_sigma,
        guide_s=robust_bound,
        drift_m_s3=drift_m_s3,
        settled_s=settled_s,
        confidence=confidence,
    )
    basis, note = _basis(mission, gate, confidence, sampled, probable, gust_m_s2, drift_m_s3)
    checks = []
    for j, o in enumerate(out):
        seg = o["seg"]
        warn = _segment_warnings(
            mission,
            j,
            seg,
            o,
            res,
            robust,
            box,
            sampled,
            flown_info,
            rate_hz,
            probable if basis.startswith("probable") else None,
        )
        checks.append(
            SegmentCheck(
                index=seg.index,
                t_start_s=seg.t_start_s,
                t_end_s=seg.t_end_s,
                control_points_m=seg.control_points_m,
                w0=o["w0"],
                initial_error_norm=float(res.output_error_norm[j]),
                initial_state_error_norm=float(res.state_error_norm[j]),
                dwell_time_paper_s=float(res.paper_s[j]),
                dwell_time_paper_alpha1_s=float(paper1[j]),
                dwell_time_bound_s=float(res.bound_s[j]),
                dwell_time_exact_s=float(res.exact_s[j]),
                dwell_time_robust_s=float(robust[j]),
                dwell_time_robust_bound_s=float(robust_bound[j]),
                available_s=seg.duration_s,
                peak_error_m=float(res.peak_error_m[j]),
                peak_tilt_rad=o["tilt"],
                peak_input=o["hi"],
                min_input=o["lo"],
                warnings=tuple(warn),
                min_height_m=o["low"][0],
                min_height_t_s=o["low"][1],
                min_height_flown_m=o["low_flown"][0],
                min_height_flown_t_s=o["low_flown"][1],
                min_clearance_m=mission.min_clearance_m,
                limit_violations=tuple(o["violations"]),
                dwell_time_sampled_s=float(sampled.nominal_s[j]) if sampled else float("nan"),
                dwell_time_robust_sampled_s=float(sampled.robust_s[j]) if sampled else float("nan"),
                worst_case_min_permissible_error_m=float(sampled.min_permissible_error_m[j])
                if sampled
                else float("nan"),
                p_meet=float(probable.p_meet[j]) if probable else float("nan"),
                dwell_time_probable_s=float(probable.dwell_s[j]) if probable else float("nan"),
                probable_min_permissible_error_m=float(probable.min_permissible_error_m[j])
                if probable
                else float("nan"),
                verdict_basis=basis,
            )
        )
    first = eps_list[0]
    mp, me = (
        max_initial_error(modes, C, first, eps_s, segments[0].duration_s, design.alpha)
        if np.linalg.norm(C @ first) > 0
        else (float("inf"), float("inf"))
    )
    return CheckReport(
        mission,
        design,
        x_start,
        tuple(checks),
        mp,
        me,
        box,
        dm is not None,
        np.concatenate(tg),
        np.concatenate(eg),
        np.concatenate(xg),
        flown=flown_info,
        p_meet=probable.p_meet_all if probable else float("nan"),
        probable_min_permissible_error_m=probable.min_permissible_error_all_m if probable else float("nan"),
        confidence=probable.confidence if probable else None,
        probable_floor_m=probable.floor_m if probable else float("nan"),
        basis_note=note,
    )


def _basis(mission, gate, confidence, sampled, probable, gust_m_s2, drift_m_s3) -> tuple[str, str | None]:
    """(the verdict's basis, why it is the worst case although the probable answer was asked)."""
    if probable is not None and gate == "probable":
        return f"probable {probable.confidence:g}", None
    if sampled is None:
        return "continuous", None
    if gate != "probable" or confidence is None:
        return "worst case", None
    if bounds_given(mission, gust_m_s2, drift_m_s3):
        why = "the gusts or the drift are given as bounds (--gust, --drift, [design] gust_m_s2), not as processes"
    else:
        why = (
            "the vehicle bounds its gusts and drift but states no stochastic model of them "
            "(gust_sigma_m_s2, gust_correlation_s, course_sigma_m_s2, course_correlation_s: identify writes them)"
        )
    return "worst case", why


@by_identity
def _modes(design: Design) -> Modes:
    """The modes of A − BK seen through C, once per design."""
    return Modes.of(design.A1, design.plant.C)


@by_identity
def _disturbance_model(design: Design, bandwidth_rad_s) -> DisturbanceModel | None:
    """The internal model, or None where the design has a transmission zero at 0 (no steady state against d)."""
    try:
        return disturbance_model(design, bandwidth_rad_s)
    except DesignError:
        return None
