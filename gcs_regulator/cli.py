"""``gcs-regulator`` — one console script, subcommands; imports stay lazy (fast start).

Every :class:`~gcs_regulator.errors.GcsRegulatorError` becomes one line on stderr and exit
code 2; a traceback reaching a user is a bug.
"""

from __future__ import annotations

import argparse
import json
import sys


def _floats(text: str, name: str, n: tuple[int, ...] | None = None) -> list[float]:
    from .errors import InputError

    try:
        vals = [float(v) for v in text.replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise InputError(f"{name}: expected comma-separated numbers, got {text!r}") from None
    import math

    if any(not math.isfinite(v) for v in vals):
        raise InputError(f"{name}: values must be finite, got {text!r}")
    if n is not None and len(vals) not in n:
        raise InputError(f"{name}: expected {' or '.join(map(str, n))} numbers, got {len(vals)}")
    return vals


def parse_start(text: str):
    """``--start x,y,z[,yaw]`` (model frame) or all 12 states."""
    from .mission import start_state_from

    import numpy as np

    v = _floats(text, "--start", (3, 4, 12))
    if len(v) == 12:
        return np.array(v)
    return start_state_from(v[:3], v[3] if len(v) == 4 else 0.0)


def _design_args(p: argparse.ArgumentParser, defaults: bool) -> None:
    p.add_argument("--plant", choices=("rotor", "attitude"), default="attitude" if defaults else None, help="plant the regulator is designed for")
    p.add_argument("--gain", choices=("lqr", "place", "paper"), default="lqr" if defaults else None, help="how K is obtained")
    p.add_argument("--poles", help="12 comma-separated closed-loop poles for --gain place")


def build_design(plant_name: str, gain: str, poles, vehicle):
    from .design import design
    from .plants import make_plant

    return design(make_plant(plant_name, vehicle), gain, poles=poles)


def mission_design(mission, args):
    """The design a mission asks for, with CLI overrides (--plant/--gain/--poles)."""
    plant = args.plant or mission.design.plant
    gain = args.gain or mission.design.gain
    poles = _floats(args.poles, "--poles", (12,)) if args.poles else mission.design.poles
    return build_design(plant, gain, poles, mission.vehicle)


# ---------------------------------------------------------------- design
def cmd_design(args) -> int:
    import numpy as np

    from .vehicle import Vehicle, load_vehicle_file

    vehicle = load_vehicle_file(args.vehicle) if args.vehicle else Vehicle()
    poles = _floats(args.poles, "--poles", (12,)) if args.poles else None
    d = build_design(args.plant, args.gain, poles, vehicle)
    if args.json:
        out = {k: getattr(d.plant, k).tolist() for k in ("A", "B", "C")}
        out.update({k: getattr(d, k).tolist() for k in ("K", "S", "Q", "Pi", "Gamma", "L")})
        out["eigenvalues"] = [[float(z.real), float(z.imag)] for z in d.eigenvalues]
        out["alpha"] = d.alpha
        out["residuals"] = d.residuals
        out["plant"] = d.plant.name
        out["gain"] = d.gain
        out["inputs"] = list(d.plant.input_names)
        print(json.dumps(out))
        return 0
    print(f"design: plant {d.plant.name} (inputs {', '.join(d.plant.input_names)}), gain {d.gain}")
    print(f"alpha = {d.alpha:.6f}  (slowest closed-loop eigenvalue {-d.alpha:.6f})")
    print("eigenvalues of A - B K:")
    for z in d.eigenvalues:
        print(f"  {z.real:12.6f} {z.imag:+12.6f}j")
    for name, M in (("Pi", d.Pi), ("Gamma", d.Gamma)):
        print(f"nonzero entries of {name} (1-based):")
        for i, j in np.argwhere(np.abs(M) > 1e-12):
            print(f"  {name}({i + 1},{j + 1}) = {M[i, j]: .6g}")
    print(f"residuals: ||A Pi + B Gamma - Pi S|| = {d.residuals['sylvester']:.3g}, ||C Pi - Q|| = {d.residuals['output']:.3g}")
    return 0


# ---------------------------------------------------------------- check
def format_check(report) -> str:
    import math

    rows = [f"mission {report.mission.name}: {report.mission.n_segments} segments, eps_s = {report.mission.permissible_error_m:g} m; "
            f"design {report.design.plant.name}/{report.design.gain}, alpha = {report.alpha:.4f}"]
    hdr = f"{'seg':>3} {'t_j':>7} {'|C e0|':>9} {'|e0|':>9} {'tau paper':>9} {'bound':>8} {'exact':>8} {'avail':>7} {'peak err':>9} {'tilt':>6}  verdict"
    rows += [hdr, "-" * len(hdr)]
    for s in report.segments:
        rows.append(
            f"{s.index:>3} {s.t_start_s:>7.2f} {s.initial_error_norm:>9.4g} {s.initial_state_error_norm:>9.4g} {s.dwell_time_paper_s:>9.4f} "
            f"{s.dwell_time_bound_s:>8.3f} {s.dwell_time_exact_s:>8.3f} {s.available_s:>7.2f} {s.peak_error_m:>9.4g} {math.degrees(s.peak_tilt_rad):>5.1f}°  "
            f"{'PASS' if s.feasible else 'FAIL'}{'' if s.bound_feasible else ' (bound exceeds)'}"
        )
        for w in s.warnings:
            rows.append(f"      warning: {w}")
    rows.append(f"largest first-segment initial error along this start direction: paper formula {report.max_initial_error_paper_m:.4g} m, exact (linear) {report.max_initial_error_exact_m:.4g} m")
    rows.append("tau paper: eq. (37), a heuristic (its norm bound fails for non-normal A-BK); bound: rigorous modal bound; exact: last time ||e|| >= eps_s")
    bad = [s.index for s in report.segments if not s.feasible]
    rows.append("verdict: FEASIBLE — every segment reaches eps_s within its time" if not bad else f"verdict: INFEASIBLE — segment(s) {', '.join(map(str, bad))} cannot reach eps_s in the time allowed")
    return "\n".join(rows)


def cmd_check(args) -> int:
    from .check import run_check
    from .mission_file import load_mission

    mission = load_mission(args.mission)
    start = parse_start(args.start) if args.start else None
    report = run_check(mission, mission_design(mission, args), start)
    if args.plot:
        from .plots import check_figure

        check_figure(report, args.plot)
    if args.json:
        print(json.dumps(report.to_json()))
    else:
        print(format_check(report))
        if args.plot:
            print(f"plot: {args.plot}")
    return 0 if report.feasible else 1


# ---------------------------------------------------------------- entry
def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcs-regulator", description="Output linear regulation with a hybrid Bezier exosystem, over MAVLink.")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("design", help="print the regulator design (K, Pi, Gamma, L)")
    _design_args(p, defaults=True)
    p.add_argument("--vehicle", help="vehicle TOML file with a [vehicle] table")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.set_defaults(func=cmd_design)

    p = sub.add_parser("check", help="pre-flight dwell-time check of a mission (exit 0 feasible, 1 infeasible, 2 bad input)")
    p.add_argument("mission", help="mission TOML file")
    p.add_argument("--start", help="start state x,y,z[,yaw] in the model frame (NWU, m, rad), or all 12 states")
    _design_args(p, defaults=False)
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="PNG", help="write the path and the predicted error norm to a PNG")
    p.set_defaults(func=cmd_check)

    from . import cli_more

    cli_more.add_subcommands(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    from .errors import GcsRegulatorError

    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except GcsRegulatorError as exc:
        print(f"gcs-regulator {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gcs-regulator {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
