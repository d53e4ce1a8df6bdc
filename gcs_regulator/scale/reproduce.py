"""``gcs-regulator reproduce``: regenerate the paper's results section (section 3.3–3.4).

:func:`reproduce_numbers` is pure (numbers only); :func:`write_report` draws the figures and
writes ``report.md`` beside them.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from dataclasses import dataclass

import numpy as np

from ..verdict.check import run_check
from ..theory.design import Design, design
from ..theory.disturbance import disturbance_model, steady_offset
from ..mission.core import Mission
from ..theory.plants import make_plant
from ..verdict.simulate import SimResult, simulate

X01 = np.array([9, 0, 7, 0, -1, 0, 0, 0, 0, 0, 1, 0], dtype=float)
TABLE1_NORMS = (6.083, 10.1, 17.41, 86.27, 913.5)
#: The paper's Table 1: τ_D, arrival (linear), final error linear, final error nonlinear.
TABLE1_PAPER = {
    6.083: (7.4107, 7.4105, 0.01028, "0.02244 m"),
    10.1: (7.92, 7.92, 0.0117, "fail"),
    17.41: (8.4622, 8.4602, 0.01042, "fail"),
    86.27: (10.0627, 10.0621, 0.01039, "fail"),
    913.5: (12.4225, 12.42, 0.0112, "fail"),
}
PAPER_DWELL_J = {2: 32.9361, 3: 58.3482, 4: 95.9947}


@dataclass(frozen=True)
class Table1Row:
    norm_m: float
    tau_paper_alpha1_s: float
    tau_paper_alpha_s: float
    tau_exact_s: float
    arrival_linear_s: float
    arrival_nonlinear_s: float
    error_at_tau_linear_m: float
    error_at_tau_nonlinear_m: float
    final_error_linear_m: float
    final_error_nonlinear_m: float
    verdict: str  # "tracked" or "fail: <reasons>" (the tracking outcome)
    clip_s: float  # how long an actuator command was clipped (reported beside the verdict)


def nonlinear_verdict(r: SimResult, eps_s: float) -> str:
    """The tracking outcome on the nonlinear model: ``tracked`` when the error is below ε_s by
    the end of segment 1 with no tumble (tilt ≤ 90°) and no divergence, else ``fail: …``.
    A short actuator clip is not a failure: :func:`actuator_clip_s` reports it beside."""
    reasons = []
    if r.diverged or not np.all(np.isfinite(r.x)):
        reasons.append("diverged")
    else:
        if r.error_norm[-1] >= eps_s:
            reasons.append(f"error {r.error_norm[-1]:.3g} m >= eps_s at segment end")
        if r.peak_tilt_rad > math.pi / 2:
            reasons.append(f"tilt {math.degrees(r.peak_tilt_rad):.0f} deg > 90 deg")
    return "tracked" if not reasons else "fail: " + ", ".join(reasons)


def actuator_clip_s(r: SimResult, plant_name: str) -> float:
    """How long (s) an actuator command was clipped: rotor plant, a rotor at 0 or its limit;
    attitude plant, the commanded thrust clipped to [0, max] (the autopilot's own rotor
    clipping is its business).  Needs ``record_every=1``."""
    dt = float(r.t_s[1] - r.t_s[0]) if len(r.t_s) > 1 else 0.0
    if plant_name == "rotor":
        clipped = r.saturated > 0
    else:
        clipped = r.u[:, 0] != r.u_unclipped[:, 0]
    return float(np.count_nonzero(clipped)) * dt


def _error_at(r: SimResult, t: float) -> float:
    k = min(int(np.searchsorted(r.t_s, t)), len(r.t_s) - 1)
    return float(r.error_norm[k])


def table1(mission: Mission, d: Design, dt: float = 1e-3) -> list[Table1Row]:
    """Table 1: start states along the x01 error direction scaled to the five norms.

    The whole 12-state error ε01 = x01 − Π w01 is scaled (position, velocity, attitude and
    rate components alike): x0 = Π w01 + s · ε01 / ‖C ε01‖, so that ‖C (x0 − Π w01)‖ = s.
    """
    eps_s = mission.permissible_error_m
    w01 = mission.exosystem().w0[0]
    e01 = X01 - d.Pi @ w01
    direction = e01 / np.linalg.norm(d.plant.C @ e01)
    rows = []
    for norm in TABLE1_NORMS:
        x0 = d.Pi @ w01 + norm * direction
        chk = run_check(mission, d, x0, disturbance_m_s2=(0.0, 0.0, 0.0), disturbance_model=False)
        s = chk.segments[0]
        lin = simulate(mission, d, x0, model="linear", dt=dt, n_segments=1, record_every=1)
        non = simulate(mission, d, x0, model="nonlinear", dt=dt, n_segments=1, record_every=1)
        verdict = nonlinear_verdict(non, eps_s)
        arr_non = non.arrival_time(eps_s) if verdict == "tracked" else float("nan")
        clip = actuator_clip_s(non, d.plant.name) if not non.diverged else float("nan")
        rows.append(
            Table1Row(
                norm,
                s.dwell_time_paper_alpha1_s,
                s.dwell_time_paper_s,
                s.dwell_time_exact_s,
                lin.arrival_time(eps_s),
                arr_non,
                _error_at(lin, s.dwell_time_paper_alpha1_s),
                _error_at(non, s.dwell_time_paper_alpha1_s) if not non.diverged else float("nan"),
                float(lin.error_norm[-1]),
                float(non.error_norm[-1]) if not non.diverged else float("nan"),
                verdict,
                clip,
            )
        )
    return rows


def _fmt(v, spec=".4f") -> str:
    return "—" if v is None or (isinstance(v, float) and not math.isfinite(v)) else format(v, spec)


def _display_path(path: str) -> str:
    """A path as a report shows it: relative to the working directory when inside it."""
    try:
        return Path(path).resolve().relative_to(Path.cwd().resolve()).as_posix()
    except ValueError:
        return Path(path).name


def steady_error_m(
    d: Design, hover_thrust_error: float = 0.06, with_disturbance_model: bool = False
) -> float:
    """The steady output error (m) under a hover-thrust error, linear closed loop.

    A thrust-scale error F is a constant vertical acceleration F·g on ż
    (:func:`gcs_regulator.theory.disturbance.steady_offset`, docs/theory.md §7)."""
    dist = np.array([0.0, 0.0, hover_thrust_error * d.plant.vehicle.gravity_m_s2])
    dm = disturbance_model(d) if with_disturbance_model else None
    return float(np.linalg.norm(steady_offset(d, dist, dm)))


def write_report(mission: Mission, out_dir: str, dt: float = 1e-3, progress=print) -> str:
    """Run everything for the paper's K and the default design; write figures and report.md.

    Every number in the prose comes from the computation of this run."""
    # long: the reproduction report's sections in the paper's order
    from .. import plots

    os.makedirs(out_dir, exist_ok=True)
    designs = [
        ("paper", design(make_plant("rotor", mission.vehicle), "paper")),
        ("default", design(make_plant(mission.design.plant, mission.vehicle), mission.design.gain)),
    ]
    paper_first = TABLE1_PAPER[TABLE1_NORMS[0]]
    md = [
        "# Reproduction of the paper's results (section 3.3–3.4)",
        "",
        f"Mission `{_display_path(mission.source)}` ({mission.name}), start state x01 = {X01.tolist()}, eps_s = {mission.permissible_error_m} m, "
        f"RK4 dt = {dt * 1e3:g} ms with every jump on a step boundary.",
        "",
        'Misprints of the paper corrected as listed in `docs/theory.md` (section "The paper\'s misprints"): A(4,7) = -g, the B sign pattern, '
        "C(1,3) → C(2,3), Π(2,2), Π(12,14), y(0), z(0), z(0)'s last entry 3/2000, the copied j = 4 vectors.",
        "",
    ]
    for tag, d in designs:
        label = f"{d.plant.name}/{d.gain}"
        progress(f"reproduce: {tag} design ({label}) ...")
        chk = run_check(
            mission, d, X01, disturbance_m_s2=(0.0, 0.0, 0.0), disturbance_model=False
        )  # the paper's regulator
        lin = simulate(mission, d, X01, model="linear", dt=dt, hold_s=10.0)
        non = simulate(mission, d, X01, model="nonlinear", dt=dt, hold_s=10.0)
        rows = table1(mission, d, dt)
        prefix = os.path.join(out_dir, tag)
        plots.reproduction_figures(mission, chk, lin, non, prefix)
        first = rows[0]
        alpha_note = f"; the paper claims -1, but its own K gives {-d.alpha:.4f}" if tag == "paper" else ""
        md += [
            f"## {'The paper K' if tag == 'paper' else 'The default design'}: plant `{d.plant.name}`, gain `{d.gain}`",
            "",
            f"alpha = {d.alpha:.4f} (the slowest eigenvalue of A - B K is {-d.alpha:.4f}{alpha_note}).",
            "",
            "### Table 1 (first jump, start states along the x01 error direction)",
            "",
            "The start error scaled is the whole 12-state ε01 = x01 − Π w01 (position, velocity, attitude and rate components alike): "
            "x0 = Π w01 + s·ε01/‖C ε01‖ with s the first column.",
            "",
            "| ‖Cε0‖ (m) | τ_D α=1 (ours / paper) | τ_D α design | exact dwell | arrival linear sim (ours / paper) | arrival nonlinear | "
            "‖ε‖ at τ_D linear (ours / paper) | ‖ε‖ at τ_D nonlinear | ‖ε‖ at t=20 s linear | ‖ε‖ at t=20 s nonlinear (paper) | nonlinear | actuator clip |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for r in rows:
            p = TABLE1_PAPER[r.norm_m]
            clip = "none" if r.clip_s == 0 else f"{_fmt(r.clip_s * 1e3, '.0f')} ms"
            md.append(
                f"| {r.norm_m:g} | {r.tau_paper_alpha1_s:.4f} / {p[0]} | {r.tau_paper_alpha_s:.4f} | {r.tau_exact_s:.4f} | "
                f"{r.arrival_linear_s:.4f} / {p[1]} | {_fmt(r.arrival_nonlinear_s, '.4f')} | {_fmt(r.error_at_tau_linear_m, '.4g')} / {p[2]} | "
                f"{_fmt(r.error_at_tau_nonlinear_m, '.4g')} | {r.final_error_linear_m:.3g} | {_fmt(r.final_error_nonlinear_m, '.3g')} ({p[3]}) | "
                f"{r.verdict} | {clip} |"
            )
        md += [
            "",
            "The nonlinear column is the tracking outcome: the error below eps_s at the end of segment 1, no tumble (tilt ≤ 90 deg), no divergence. "
            "An actuator clip (rotor plant: a rotor at 0 or its limit; attitude plant: the commanded thrust clipped) is reported beside it, not as a failure.",
            f"τ_D with α = 1 reproduces the paper's column to 4 decimals. Our linear arrival time is the exact dwell time of the check "
            f"({first.tau_exact_s:.2f} s for {first.norm_m:g} m with this design).",
        ]
        if tag == "paper":
            md.append(
                f"The paper's arrival column sits within 2 ms of its own τ_D; with its printed K the linear system arrives at {first.arrival_linear_s:.2f} s "
                f"for {first.norm_m:g} m (the slowest eigenvalue is {-d.alpha:.4f}, not -1), so that column cannot be reproduced from the printed gain."
            )
        md += [
            "The paper's 'final error' column is ≈ eps_s, i.e. the error at τ_D, which is what the ‖ε‖-at-τ_D columns show.",
            "",
            f"Steady error under a 6 % hover-thrust error (a constant {0.06 * d.plant.vehicle.gravity_m_s2:.3f} m/s² on ż), linear model: "
            f"plain regulator {steady_error_m(d):.4f} m, with the disturbance model {steady_error_m(d, with_disturbance_model=True):.2g} m "
            "(docs/theory.md §7; the tables above use the paper's plain regulator).",
            "",
        ]
        md += [
            "### Dwell time of every jump (from x01)",
            "",
            "| j | t_j | ‖ε0‖ state | τ paper (α design) | bound | exact | available | peak ‖ε‖ after jump | paper |",
            "|---|---|---|---|---|---|---|---|---|",
        ]
        for s in chk.segments:
            printed = PAPER_DWELL_J.get(s.index, paper_first[0] if s.index == 1 else "—")
            md.append(
                f"| {s.index} | {s.t_start_s:g} | {s.initial_state_error_norm:.4g} | {s.dwell_time_paper_s:.4f} | {s.dwell_time_bound_s:.3f} | "
                f"{s.dwell_time_exact_s:.3f} | {s.available_s:g} | {s.peak_error_m:.4g} | {printed} |"
            )
        peaks = ", ".join(f"{s.peak_error_m:.3g}" for s in chk.segments[1:])
        printed_later = ", ".join(f"{v:.2f}" for v in PAPER_DWELL_J.values())
        md += [
            "",
            f"The paper's τ_D for j = 2..4 ({printed_later} s) cannot be reproduced from its text. "
            "Here the dwell time of jump j is measured from t_j with ε0_j = x(t_j) − Π w0_j: C1 joins keep the position continuous but jump in "
            f"the second and third derivatives, so the attitude/rate error jumps and the output error climbs back (peaks {peaks} m after the later jumps): "
            "the paper's claim that later segments stay within 0.01 m does not hold for C1 joins.",
            "",
            f"Nonlinear flight of the whole mission: waypoint errors {np.array2string(non.waypoint_errors(), precision=5)} m, "
            f"peak tilt {math.degrees(non.peak_tilt_rad):.1f} deg, max input {np.max(non.u, axis=0).round(2).tolist()}, "
            f"final error linear {lin.error_norm[-1]:.3g} m / nonlinear {non.error_norm[-1]:.3g} m "
            f"(paper: {paper_first[3]} for the {TABLE1_NORMS[0]} m case).",
            "",
        ]
        for fig, cap in (
            ("fig3_path", "Fig. 3 — 3-D path, waypoints, construction points, nonlinear flight"),
            ("fig4_6_tracking", "Fig. 4–6 — x, y, z tracking against the exosystem (nonlinear model)"),
            ("fig7_error", "Fig. 7 — error norm, linear vs nonlinear, eps_s and jumps marked"),
            ("fig8_timer", "Fig. 8 — timer τ"),
        ):
            md += [f"![{cap}]({tag}_{fig}.png)", f"*{cap}*", ""]
    path = os.path.join(out_dir, "report.md")
    with open(path, "w") as fh:
        fh.write("\n".join(md) + "\n")
    return path
