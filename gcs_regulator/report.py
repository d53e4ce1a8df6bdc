"""Every human-readable rendering: design, check table, plan table, flight and replay summaries.

Jobs return data (dataclasses and dicts); the CLI and ``fly`` print what this module renders.
Nothing here computes a number of its own: a value that is not in the data is not shown
(``not reached`` instead of ``nan``).
"""

from __future__ import annotations

import json
import math

import numpy as np


def _num(v, fmt: str, missing: str = "not reached") -> str:
    """``v`` formatted, or ``missing`` for None/NaN/inf."""
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return missing
    return format(v, fmt)


# ---------------------------------------------------------------- design
def _mm(v) -> str:
    """Metres (per axis) as millimetres, one decimal."""
    return ", ".join(f"{1000 * x:.1f}" for x in v)


def format_design(d, dm=None) -> str:
    """The design: plant, gain, α, eigenvalues of A − BK, the nonzero Π and Γ entries (and L_d)."""
    rows = [
        f"design: plant {d.plant.name} (inputs {', '.join(d.plant.input_names)}), gain {d.gain}",
        f"alpha = {d.alpha:.6f}  (slowest closed-loop eigenvalue {-d.alpha:.6f})",
        "eigenvalues of A - B K:",
    ]
    rows += [f"  {z.real:12.6f} {z.imag:+12.6f}j" for z in d.eigenvalues]
    for name, M in (("Pi", d.Pi), ("Gamma", d.Gamma)):
        rows.append(f"nonzero entries of {name} (1-based):")
        rows += [f"  {name}({i + 1},{j + 1}) = {M[i, j]: .6g}" for i, j in np.argwhere(np.abs(M) > 1e-12)]
    rows.append(
        f"residuals: ||A Pi + B Gamma - Pi S|| = {d.residuals['sylvester']:.3g}, ||C Pi - Q|| = {d.residuals['output']:.3g}"
    )
    if dm is not None:
        rows.append(
            "disturbance model (u += L_d d_hat; d = constant accelerations on x', y', z'), nonzero entries of L_d (1-based):"
        )
        rows += [
            f"  L_d({i + 1},{j + 1}) = {dm.L_d[i, j]: .6g}" for i, j in np.argwhere(np.abs(dm.L_d) > 1e-12)
        ]
        rows.append(
            f"estimator poles {', '.join(f'{p:g}' for p in dm.estimator_poles)} 1/s; residual ||A Pi_d + B Gamma_d + E|| + ||C Pi_d|| = {dm.residual:.3g}"
        )
    return "\n".join(rows)


# ---------------------------------------------------------------- check
def segment_passes(segment, report) -> bool:
    """A segment's share of the report's verdict (the check table's column): its time and
    clearance hold, and its prediction stays within the limits or the nonlinear simulation tracks."""
    tracks = bool(report.nonlinear and report.nonlinear["tracked"])
    return segment.timing_ok and (segment.within_limits or tracks)


def _triple(v) -> str:
    return ", ".join(f"{x:g}" for x in v)


def _probable_dwell(s) -> str:
    """The probable dwell time's cell: '-' not computed, 'late' when the segment's last sample is not below eps_s."""
    if s.dwell_time_probable_s != s.dwell_time_probable_s:
        return "-"
    return f"{s.dwell_time_probable_s:8.3f}" if math.isfinite(s.dwell_time_probable_s) else "late"


def format_check(report) -> str:
    """The pre-flight check as a table, one row per segment, and the verdict."""
    # long: the check's table and its notes, line by line
    box = ", ".join(f"{v:g}" for v in report.disturbance_m_s2)
    model = (
        "with the internal model of constant disturbances"
        if report.disturbance_model
        else "plain regulator (no disturbance model)"
    )
    rows = [
        f"mission {report.mission.name}: {report.mission.n_segments} segments, eps_s = {report.mission.permissible_error_m:g} m; "
        f"design {report.design.plant.name}/{report.design.gain}, alpha = {report.alpha:.4f}; {model}, disturbance box ±[{box}] m/s²"
    ]
    hdr = (
        f"{'seg':>3} {'t_j':>7} {'|C e0|':>9} {'|e0|':>9} {'tau paper':>9} {'bound':>8} {'exact':>8} {'robust':>8} {'flown':>8} "
        f"{'probable':>8} {'p meet':>7} {'avail':>7} {'min eps':>8} {'peak err':>9} {'tilt':>6}  verdict"
    )
    units = (
        f"{'':>3} {'s':>7} {'m':>9} {'-':>9} {'s':>9} {'s':>8} {'s':>8} {'s':>8} {'s':>8} "
        f"{'s':>8} {'-':>7} {'s':>7} {'m':>8} {'m':>9} {'deg':>6}"
    )
    rows += [hdr, units, "-" * len(hdr)]
    for s in report.segments:
        passes = segment_passes(s, report)
        rows.append(
            f"{s.index:>3} {s.t_start_s:>7.2f} {s.initial_error_norm:>9.4g} {s.initial_state_error_norm:>9.4g} {s.dwell_time_paper_s:>9.4f} "
            f"{s.dwell_time_bound_s:>8.3f} {s.dwell_time_exact_s:>8.3f} {_num(s.dwell_time_robust_s, '8.3f', 'never'):>8} "
            f"{_num(s.dwell_time_robust_sampled_s, '8.3f', 'never'):>8} {_probable_dwell(s):>8} {_num(s.p_meet, '7.4f', '-'):>7} "
            f"{s.available_s:>7.2f} {_num(s.min_permissible_error_m, '8.4f', '-'):>8} "
            f"{s.peak_error_m:>9.4g} {math.degrees(s.peak_tilt_rad):>5.1f}°  "
            f"{'PASS' if passes else 'FAIL'}"
        )
        rows += [f"      limit: {w}" for w in s.limit_violations]
        rows += [f"      warning: {w}" for w in s.warnings]
    if report.segments and report.segments[0].initial_error_norm == 0.0:
        rows.append(
            "the start position is on the path: no initial output error (the largest admissible one has no direction to be measured along)"
        )
    else:
        rows.append(
            f"largest first-segment initial error along this start direction: paper formula {_num(report.max_initial_error_paper_m, '.4g', 'unbounded')} m, "
            f"exact (linear) {_num(report.max_initial_error_exact_m, '.4g', 'unbounded')} m"
        )
    fl = report.flown
    rows.append(
        "t_j: the segment's start; |C e0|, |e0|: the output and state error there; "
        "tau paper: eq. (37), a heuristic (its norm bound fails for non-normal A-BK); bound: rigorous modal bound; exact: last time ||e|| >= eps_s; "
        "robust: the exact time for the worst constant disturbance in the box (continuous loop); "
        + (
            "flown: the same for the loop as flown, sampled and delayed, with the worst gusts, drift and noise floor (the worst case); "
            "probable: one period after the last sample whose error is at or above eps_s at the confidence asked, and p meet the "
            "probability the segment's last sample before its waypoint is within eps_s (the probable answer); "
            f"avail: the segment's time; min eps: the smallest eps_s it holds in that time ({report.verdict_basis}); "
            "verdict: the basis's time <= avail, clear of the ground, within the limits (or the nonlinear simulation tracks)"
            if fl
            else "(the time the verdict uses); avail: the segment's time"
        )
    )
    if fl:
        gust = ", ".join(f"{v:g}" for v in fl.gust_m_s2)
        rows.append(
            f"loop as flown: {fl.loop_rate_hz:g} Hz, delay {fl.loop_delay_s * 1e3:.1f} ms predicted over (docs/theory.md §7f); "
            f"gusts ±[{gust}] m/s² → worst-case error {fl.gust_peak_m:.4f} m; "
            + (
                f"drift ±[{', '.join(f'{v:g}' for v in fl.drift_m_s3)}] m/s³ → {fl.drift_peak_m:.4f} m; "
                if any(fl.drift_m_s3)
                else ""
            )
            + f"estimate noise floor {fl.noise_floor_m:.4f} m, "
            f"{fl.noise_model}"
        )
        if report.confidence is not None:
            v = report.mission.vehicle
            rows.append(
                f"probable answer at {report.confidence:g} (docs/theory.md §7h): every waypoint within eps_s with p = {report.p_meet:.4f}; "
                f"gusts σ [{_triple(v.gust_sigma_m_s2)}] m/s², τ [{_triple(v.gust_correlation_s)}] s; slow course σ "
                f"[{_triple(v.course_sigma_m_s2)}] m/s², τ [{_triple(v.course_correlation_s)}] s; white estimate noise; "
                f"the fluctuation alone {report.probable_floor_m:.4f} m at {report.confidence:g}"
            )
        if fl.kernels_truncated:
            rows.append(
                "warning: the gust, drift and noise worst cases are partial sums: the loop as flown forgets too slowly for "
                "their period limit (a loop this slow is not one to fly)"
            )
        if fl.settled_s:
            rows.append(
                f"start: a hover the disturbance estimate has converged in for {fl.settled_s:g} s (fly's take-off survey), "
                "so the box of constant disturbances is what it leaves, not the whole box"
            )
        mp, wc = report.min_permissible_error_m, report.worst_case_min_permissible_error_m
        if mp == mp:
            rows.append(
                f"smallest eps_s this vehicle can hold on this mission: {mp:.4f} m ({report.verdict_basis}"
                + (f"; worst case {wc:.4f} m" if report.probable and wc == wc else "")
                + ")"
            )
        if report.basis_note:
            rows.append(f"the verdict is the worst case: {report.basis_note}")
    ua = report.mission.unidentified_autopilot
    if ua:
        rows.append(
            f"the verdict is for an unidentified {ua} vehicle: its SITL's calm-air estimate noise and gusts are assumed "
            "(docs/verdict.md); identify yours — `gcs-regulator fly MISSION --identify ...`, then "
            "`gcs-regulator identify LOG -o vehicle.toml` — and check with --vehicle vehicle.toml"
        )
    late = [s.index for s in report.segments if s.verdict_dwell_s > s.available_s]
    jointly = report.probable and not late and not report.p_meet >= report.confidence
    low = [s for s in report.segments if not s.clear_of_ground]
    beyond = [s.index for s in report.segments if not s.within_limits]
    nl = report.nonlinear
    if nl is not None:
        wp = ", ".join(f"{e:.4g}" for e in nl["waypoint_errors_m"])
        rows.append(
            f"nonlinear simulation with the limits: {'tracks' if nl['tracked'] else 'does NOT track'} — waypoint errors [{wp}] m, "
            f"peak tilt {math.degrees(nl['peak_tilt_rad']):.1f}°" + (", diverged" if nl["diverged"] else "")
        )
    limits_ok = not beyond or bool(nl and nl["tracked"])
    basis = f"{report.verdict_basis}" + (f": p = {report.p_meet:.4f}" if report.probable else "")
    if not late and not jointly and not low and limits_ok:
        how = (
            " (beyond the linear limits in segment(s) "
            + ", ".join(map(str, beyond))
            + ", confirmed by the nonlinear simulation)"
            if beyond
            else ""
        )
        rows.append(
            f"verdict: FEASIBLE ({basis}) for {report.vehicle_named} — every segment reaches eps_s within its time, "
            f"at least {report.mission.min_clearance_m:g} m above the ground{how}"
        )
    else:
        why = []
        if late:
            why.append(f"segment(s) {', '.join(map(str, late))} cannot reach eps_s in the time allowed")
            mp = report.min_permissible_error_m
            if mp == mp:
                why.append(f"smallest eps_s this vehicle can hold here: {mp:.4g} m")
        if jointly:
            why.append(
                f"every segment alone reaches eps_s at {report.confidence:g}, but all of them together only with p = {report.p_meet:.4f}; "
                f"smallest eps_s at {report.confidence:g}: {report.min_permissible_error_m:.4g} m"
            )
        for s in low:
            h, t = min((s.min_height_m, s.min_height_t_s), (s.min_height_flown_m, s.min_height_flown_t_s))
            why.append(
                f"segment {s.index} comes to {h:.2f} m above the ground at t = {t:.1f} s "
                + (f"({-h:.2f} m below it)" if h < 0 else f"(clearance {s.min_clearance_m:g} m)")
            )
        if not limits_ok:
            why.append(
                f"segment(s) {', '.join(map(str, beyond))} leave the vehicle's limits"
                + (
                    " and the nonlinear simulation does not track"
                    if nl
                    else " (check --nonlinear simulates them with the limits)"
                )
            )
        rows.append(f"verdict: INFEASIBLE ({basis}) for {report.vehicle_named} — " + "; ".join(why))
    return "\n".join(rows)


# ---------------------------------------------------------------- plan
def format_plan(r, source: str) -> str:
    """The retimed mission: old and new durations, dwell times, tilt, nonlinear waypoint errors."""
    if not r.feasible:
        return f"plan: INFEASIBLE — {r.reason}"
    old = list(r.durations_old_s)
    new = list(r.durations_new_s)
    lines = [
        f"plan for {source}: total {r.total_old_s:.2f} s -> {r.total_new_s:.2f} s "
        f"({'saves' if r.total_new_s < r.total_old_s else 'costs'} {abs(r.total_old_s - r.total_new_s):.2f} s)"
    ]
    if r.lead_in_s is not None:
        lines.append(
            f"  lead-in from the start state: {r.lead_in_s:.2f} s (first dwell {r.dwell_exact_s[0]:.3f} s)"
        )
        old = [None] + old
    lines.append(
        f"{'seg':>4} {'old (s)':>8} {'new (s)':>8} {'exact dwell':>11} {'peak tilt':>9} {'nonlinear wp err':>16}"
    )
    for j, (o, n_) in enumerate(zip(old, new)):
        lab = (
            "lead" if (r.lead_in_s is not None and j == 0) else str(j + (0 if r.lead_in_s is not None else 1))
        )
        wp = r.waypoint_errors_m[j] if j < len(r.waypoint_errors_m) else None
        lines.append(
            f"{lab:>4} {_num(o, '8.2f', '-'):>8} {n_:>8.2f} {r.dwell_exact_s[j]:>11.3f} {math.degrees(r.peak_tilt_rad[j]):>8.1f}° {_num(wp, '16.4f', '-'):>16}"
        )
    lines.append(
        f"  ({r.checks} linear checks, {r.simulations} nonlinear simulations; uniform scale {r.uniform_scale:.4f})"
    )
    lines += [f"  note: {n}" for n in r.notes]
    return "\n".join(lines)


def plan_comments(r, source: str, margin: float) -> list[str]:
    """The comment block on top of a retimed mission file."""
    c = [
        f"Retimed by `gcs-regulator plan` from {source}: the fastest timing of the same mandatory waypoints",
        f"that passes the dwell-time check with a {margin:.0%} margin, the tilt and thrust limits, and the nonlinear simulation.",
        f"Segment durations (s): {', '.join(f'{t:.3f}' for t in r.durations_old_s)} -> {', '.join(f'{t:.3f}' for t in r.durations_new_s)}",
        f"Total {r.total_old_s:.2f} s -> {r.total_new_s:.2f} s.",
    ]
    if r.lead_in_s is not None:
        c.append(
            f"A {r.lead_in_s:.2f} s lead-in segment from the start state was prepended; all construction points are explicit (c1)."
        )
    return c


def _after_each_dwell(per_segment: list, largest) -> str:
    """What each segment's dwell time promised, as flown: the largest error from its verdict
    time to its waypoint, per segment ("" when none was measured)."""
    if largest is None:
        return ""
    cells = ", ".join("-" if v is None else f"{v:.4f}" for v in per_segment)
    return f"from each segment's verdict time to its waypoint: max error {largest:.4f} m (per segment [{cells}] m)"


# ---------------------------------------------------------------- fly
def format_flight(s) -> str:
    """The summary ``fly`` prints at the end of a flight (a :class:`~gcs_regulator.fly.session.FlightSummary`):
    what happened, and of what did not, one line saying why."""
    head = "flight: COMPLETED" if s.completed else f"flight: NOT COMPLETED ({s.reason})"
    lines = [f"{head}; autopilot profile {s.autopilot}"]
    if s.started_on_ground and s.takeoff_s is not None:
        lead = f", then a {s.lead_in_s:.2f} s lead-in to the first waypoint" if s.lead_in_s else ""
        lines.append(f"  from the ground: {s.takeoff_s:.2f} s from arming to a steady hover{lead}")
    if s.waypoint_errors_m:
        wp = ", ".join(f"{e:.4f}" for e in s.waypoint_errors_m)
        lines.append(f"  waypoint position errors (m): [{wp}]")
    if s.max_error_after_dwell_m is not None and math.isfinite(s.max_error_after_dwell_m):
        robust = _num(s.dwell_robust_s[0] if s.dwell_robust_s else None, ".2f", "never")
        lines.append(
            f"  from segment 1's dwell time to the end: max error {s.max_error_after_dwell_m:.4f} m, RMS {s.rms_error_after_dwell_m:.4f} m; "
            + (
                f"segment 1 within eps_s after {s.arrival_s:.2f} s"
                if s.arrival_s is not None and math.isfinite(s.arrival_s)
                else "segment 1 never within eps_s"
            )
            + f" (the verdict's time: {robust} s)"
        )
    each = _after_each_dwell(s.error_after_each_dwell_m, s.max_error_after_each_dwell_m)
    if each:
        lines.append(f"  {each}")
    if s.ticks:
        lines.append(
            f"  loop {_num(s.loop_rate_hz, '.1f', '-')} Hz (vehicle time), {s.ticks} ticks, {s.deadline_misses} deadline misses, "
            f"{s.telemetry_gaps} telemetry gaps, latency p50 {_num(s.latency_p50_ms, '.2f', '-')} ms p99 {_num(s.latency_p99_ms, '.2f', '-')} ms, "
            f"jitter {_num(s.jitter_ms, '.2f', '-')} ms"
        )
        why = _deadline_misses_why(s)
        if why:
            lines.append(f"  {why}")
    elif not s.completed:
        lines.append("  no control tick ran: no tracking or loop figures")
    if s.clipped_ticks:
        lines.append(
            f"  {s.clipped_ticks} ticks with a setpoint clipped to the tilt limit or the thrust range"
        )
    if s.foreign_datagrams:
        lines.append(
            f"  {s.foreign_datagrams} datagrams from {s.foreign_peers} other addresses ignored (the link is locked onto the vehicle)"
        )
    if s.setpoints == "position":
        lines.append(
            "  setpoints: position (the autopilot's own position controller fed the exosystem's p, v, a: the baseline)"
        )
    elif not s.disturbance_model:
        lines.append("  plain regulator (--no-disturbance-model): no internal model of constant disturbances")
    elif s.d_hat_final_m_s2 and s.ticks:
        lines.append(
            f"  disturbance estimate at the end: [{', '.join(f'{v:+.3f}' for v in s.d_hat_final_m_s2)}] m/s² (NWU; internal model on)"
        )
    lines += _safety_lines(s)
    if s.log:
        lines.append(f"  log: {s.log}")
    if s.log_error:
        lines.append(f"  LOG INCOMPLETE: {s.log_error}")
    return "\n".join(lines)


def _deadline_misses_why(s) -> str:
    """Why the loop missed its deadlines, when it did: the machine (each tick's wall time against
    the loop's latency) or the link's gaps."""
    if not s.deadline_misses or not s.loop_rate_hz:
        return ""
    clock = s.vehicle_clock_x
    wall_ms = 1000.0 / (s.loop_rate_planned_hz or s.loop_rate_hz) / clock
    p99 = s.latency_p99_ms if s.latency_p99_ms is not None else 0.0
    if p99 >= 0.5 * wall_ms or clock > 1.5:
        return (
            f"deadline misses: a tick has {wall_ms:.1f} ms of wall time at a vehicle clock {clock:.2g}× wall and the loop's "
            f"latency reached {p99:.1f} ms (p99): this machine is the cause (its load"
            + (", or a --sim-speed faster than it keeps up with" if clock > 1.5 else "")
            + ")"
        )
    return (
        f"deadline misses: the loop's latency stayed below {p99:.1f} ms (p99) of a {wall_ms:.1f} ms tick: the samples "
        f"came late ({s.telemetry_gaps} telemetry gaps) — the link or the vehicle, not this machine"
    )


def _safety_lines(s) -> list[str]:
    """What the flight did for safety: the failsafes flown, the guard that ended it, the handover."""
    out = []
    fs = getattr(s, "failsafe", None)
    if fs:
        params = ", ".join(f"{k} {v:g}" for k, v in fs.get("parameters", {}).items())
        out.append(
            f"  failsafes (--on-loss {fs.get('policy')}): {params}"
            + (f"; UNSAFE, flown anyway: {fs['unsafe']}" if fs.get("unsafe") else "")
        )
    if getattr(s, "aborted", None):
        out.append(f"  aborted by a guard: {s.aborted}")
    ex = getattr(s, "exit_action", None)
    if ex:
        how = ex.get("how") or ""
        if ex.get("confirmed"):
            state = how if how.startswith("confirmed") else "confirmed" + (f": {how}" if how else "")
        else:
            state = "NOT CONFIRMED" + (f": {how}" if how else "")
        out.append(f"  handed over to {ex.get('mode')} ({state})")
    if getattr(s, "disturbance_outside_box_s", 0.0) > 0:
        out.append(
            f"  the disturbance estimate was outside the certified box for {s.disturbance_outside_box_s:.1f} s: "
            "the verdict was not for this disturbance (identify the vehicle, or check with a larger --disturbance / --gust)"
        )
    if getattr(s, "heartbeats_withheld", 0):
        out.append(f"  {s.heartbeats_withheld} GCS heartbeats withheld while the control loop was stalled")
    return out


# ---------------------------------------------------------------- replay
def format_replay(r: dict) -> str:
    """The replay summary (the dict of :func:`gcs_regulator.replay.analysis.analyse`)."""
    # long: the replay summary's sections line by line: channels, loop, tracking, the segments, the verdict judged
    lines = [
        f"log {r['log']}: {'complete' if r['complete'] else 'RECOVERED (cut short)'}, {r['duration_s']:.1f} s, {sum(c['messages'] for c in r['channels'].values())} messages"
    ]
    if "mission" in r:
        d = r["design"]
        lines.append(
            f"mission {r['mission']}; design {d.get('plant')}/{d.get('gain')}, alpha {float(d['alpha']):.4f}"
            if d.get("alpha")
            else f"mission {r['mission']}"
        )
        if r.get("vehicle"):
            lines.append(
                "vehicle "
                + ", ".join(
                    f"{k} {v:.6g}" if isinstance(v, float) else f"{k} {v}" for k, v in r["vehicle"].items()
                )
            )
    lines.append("channels:")
    lines += [f"  {t:45s} {c['messages']:8d}  {c['rate_hz']:8.1f} Hz" for t, c in r["channels"].items()]
    m = r.get("metrics")
    if m:
        lines.append(
            f"loop: {_num(m['loop_rate_hz'], '.1f')} Hz (vehicle time), {m['ticks']} ticks, {m['deadline_misses']} deadline misses, {m['telemetry_gaps']} telemetry gaps, "
            f"latency p50 {_num(m['latency_p50_ms'], '.2f')} ms p99 {_num(m['latency_p99_ms'], '.2f')} ms, jitter {_num(m['jitter_ms'], '.2f')} ms"
        )
        lines.append(
            f"tracking: waypoint errors [{', '.join(f'{e:.4f}' for e in m['waypoint_errors_m'])}] m; from segment 1's dwell time "
            f"to the end max {_num(m['max_error_after_dwell_m'], '.4f', '-')} m, RMS {_num(m['rms_error_after_dwell_m'], '.4f', '-')} m"
        )
        each = _after_each_dwell(
            m.get("error_after_each_dwell_m") or [], m.get("max_error_after_each_dwell_m")
        )
        if each:
            lines.append(f"tracking: {each}")
        vb = r.get("velocity_bias")
        if vb:
            below = f", removed below {vb['bandwidth_rad_s']:g} rad/s" if vb.get("bandwidth_rad_s") else ""
            lines.append(
                f"velocity estimate less the position's rate (x, y, z): mean [{_mm(vb['mean_m_s'])}] mm/s, std [{_mm(vb['std_m_s'])}] mm/s{below}"
            )
        tr = r.get("truth")
        if tr:
            lines.append(
                f"in the simulator's truth: waypoint errors [{', '.join(f'{e:.4f}' for e in tr['waypoint_errors_m'])}] m; after the first "
                f"dwell time max {_num(tr['max_error_after_dwell_m'], '.4f')} m, RMS {_num(tr['rms_error_after_dwell_m'], '.4f')} m; "
                f"the estimate less the truth (x, y, z): mean [{_mm(tr['estimate_less_truth_mean_m'])}] mm, std [{_mm(tr['estimate_less_truth_std_m'])}] mm"
            )
        age = r.get("attitude_age_ms")
        if age:
            lines.append(
                f"ATTITUDE paired with each position: {age['median']:.1f} ms older (median; at most {age['max']:.1f} ms), "
                f"carried to the position's time along its rates"
            )
        lines.append(
            f"{'seg':>4} {'arrival':>8} {'exact':>8} {'bound':>8} {'robust':>8} {'verdict':>8} {'max err':>9} {'rms err':>9} {'wp err':>9}"
        )
        for s in r["segments"]:
            if not s.get("reached", True):
                lines.append(f"{s['index']:>4} {'never reached':>13}")
                continue
            lines.append(
                f"{s['index']:>4} {s['arrival_s']:>8.3f} {s['predicted_exact_s']:>8.3f} {_num(s['predicted_bound_s'], '8.3f', '-'):>8} "
                f"{_num(s.get('predicted_robust_s'), '8.3f', 'never'):>8} {_num(s.get('predicted_s'), '8.3f', 'never'):>8} {s['max_error_m']:>9.4f} "
                f"{s['rms_error_m']:>9.4f} {_num(s['waypoint_error_m'], '9.4f', '-'):>9}"
            )
        lines += [
            f"event {e['kind']}: {e['text']}"
            for e in r["events"]
            if e["kind"] in ("failsafe", "refused", "forced", "hold", "land", "disarmed")
        ]
        pe = [
            f"{s['index']}: {s['prediction_error_s']:+.2f} s"
            for s in r["segments"]
            if s.get("prediction_error_s") is not None
        ]
        if pe:
            lines.append("arrival − the verdict's time per segment: " + ", ".join(pe))
        lines += [f"DISAGREES WITH THE CHECK: {f}" for f in r["flags"]]
        if not r["flags"]:
            lines.append(
                "the flight agrees with the check: every segment was reached and within eps_s by the verdict's time plus one loop "
                "period, every waypoint within eps_s, the disturbance estimate inside the certified box"
            )
    elif not r.get("ours"):
        lines.append("(not a gcs_regulator flight log: generic summary only)")
    elif r.get("note"):
        lines.append(f"({r['note']})")
    return "\n".join(lines)


def format_reanalysis(r: dict) -> str:
    """The re-analysis of a flight with another design (:func:`gcs_regulator.replay.analysis.reanalyse`)."""
    chk = r["check"]
    lines = [
        f"re-analysis with design {r['design']['plant']}/{r['design']['gain']} (alpha {r['design']['alpha']:.4f}) from the flight's start state:",
        f"{'seg':>4} {'exact dwell':>11} {'bound':>8} {'sim arrival':>11} {'flown arrival':>13} {'sim wp err':>10}",
    ]
    for s, row in zip(chk.segments, r["segments"]):
        lines.append(
            f"{s.index:>4} {s.dwell_time_exact_s:>11.3f} {s.dwell_time_bound_s:>8.3f} {row['sim_arrival_s']:>11.3f} {row['flown_arrival_s']:>13.3f} {row['sim_waypoint_error_m']:>10.4f}"
        )
    lines.append(
        f"feasible by the check: {chk.feasible}; RMS difference flown vs simulated position error: {r['rms_difference_m']:.4f} m"
    )
    return "\n".join(lines)


# ---------------------------------------------------------------- sweep
def format_sweep(s: dict, mission: str, with_dm: bool) -> str:
    """A sweep's summary: P(success) with its Wilson interval, the engine, the worst samples."""
    lo, hi = s["wilson95"]
    lines = [
        f"sweep of {mission} ({'with the disturbance model' if with_dm else 'plain regulator'}): {s['successes']}/{s['samples']} succeeded, "
        f"P(success) = {_num(s['p_success'], '.3f', '-')} (Wilson 95 % [{lo:.3f}, {hi:.3f}])",
        f"  engine {s['engine']}, {s['workers']} workers, {_num(s['samples_per_s'], '.1f', '-')} samples/s",
    ]
    for r in s["worst"]:
        m, p = r["metrics"], r["parameters"]
        lines.append(
            f"  worst: sample {r['index']} (seed {r['seed']}): {'ok' if m['success'] else 'FAILED'} "
            f"max wp error {_num(m['max_waypoint_error_m'], '.4f', '-')} m, tilt {_num(m['peak_tilt_deg'], '.1f', '-')} deg"
            + (f" — {m['why']}" if m["why"] else "")
            + f"; mass {p['mass_pct']:+.1f} %, hover {p['hover_thrust_error_pct']:+.1f} %, wind {p['wind_speed_m_s']:.2f} m/s, "
            f"delay {p['telemetry_delay_ms']:.0f} ms"
        )
    return "\n".join(lines)


# ---------------------------------------------------------------- JSON
def json_text(obj) -> str:
    """``--json`` output: valid JSON always — no NaN or Infinity (null instead, as the README
    says), numpy scalars and arrays as numbers and lists, anything else as its string."""
    return json.dumps(_json_safe(obj), allow_nan=False, default=str)


def _json_safe(obj):
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {str(k): _json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_json_safe(v) for v in obj]
    if hasattr(obj, "tolist"):  # numpy
        return _json_safe(obj.tolist())
    return obj
