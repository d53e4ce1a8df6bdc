"""``gcs-regulator identify``: the vehicle that was flown, fitted from a log (MCAP, dataflash, ULog).

Writes a ``[vehicle]`` file that ``check``, ``fly``, ``plan`` and ``sim`` take with ``--vehicle``.
"""

from __future__ import annotations

import math
import os


from ..validate import check_output_dir, check_output_file
from .common import add_log_argument, log_path

AXES = ("roll", "pitch", "yaw")


def add_parser(sub) -> None:
    p = sub.add_parser(
        "identify",
        help="fit the vehicle's attitude loop, hover thrust and drag from a flight log; write a [vehicle] file",
    )
    add_log_argument(
        p,
        "this project's MCAP flight log (best: of a `fly --identify` flight), an ArduPilot .BIN, a PX4 .ulg or a MAVLink .tlog",
    )
    p.add_argument("-o", "--out", metavar="VEHICLE.toml", help="write the fitted [vehicle] table there")
    p.add_argument(
        "--mass", type=float, metavar="KG", help="the mass the drag is scaled to (default: the model's, 1 kg)"
    )
    p.add_argument(
        "--floors-from",
        metavar="LOG",
        action="append",
        default=[],
        help="another flight's log whose floors count too (repeatable): each floor the largest of every log's, "
        "per axis; the dynamics from the first log alone",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="DIR", help="measured vs fitted attitude responses as PNGs in DIR")
    p.set_defaults(func=run)


def run(args) -> int:
    # long: the identification's text report, line by line
    import numpy as np
    from ..identify.fit import axis_grid, flight_floors, identify, simulate_axis
    from ..replay.sources import load_flight_data
    from ..report import json_text
    from ..theory.vehicle import Vehicle

    from ..errors import InputError

    args.log = log_path(args)
    if args.out:
        check_output_file(args.out, "--out")
    if args.plot:
        check_output_dir(args.plot, "--plot")
    if args.mass is not None and not (args.mass > 0 and math.isfinite(args.mass)):
        raise InputError(f"--mass: must be > 0 kg, got {args.mass:g}")
    mass = args.mass or Vehicle().mass_kg
    for log in (args.log, *args.floors_from):
        if not os.path.isfile(log):
            raise InputError(f"{log}: no such file")
    data = load_flight_data(args.log)
    others = [load_flight_data(log) for log in args.floors_from]  # each read (or refused) before the fit
    try:
        r = identify(data)
    except InputError as exc:
        # a mission's log may not excite the attitude loop; its floors are still in it
        fl = flight_floors(data, None)
        if fl is None or (fl.gust_m_s2 is None and data.truth_position_m is None):
            raise
        return floors_only(args, _with_others(fl, others, None, args), str(exc))
    fields = r.vehicle_fields(mass)
    fl = _with_others(flight_floors(data, r), others, r, args)
    if fl is not None:
        fields.update(fl.vehicle_fields())
    Vehicle().replace(
        **{k: tuple(v) if isinstance(v, list) else v for k, v in fields.items()}
    )  # valid (or one clear line)
    out = {
        "vehicle": fields,
        "hover_thrust": r.hover_thrust,
        "intervals": r.intervals(mass),
        "fit": {
            **{n: a.vaf for n, a in r.axes.items()},
            "vertical": r.vaf_vertical,
            "x": r.vaf_horizontal[0],
            "y": r.vaf_horizontal[1],
        },
        "delay_s": {n: a.delay_s for n, a in r.axes.items()},
        "samples": r.samples,
        "source": r.source,
        "notes": list(r.notes),
        "floors": None if fl is None else floors_json(fl),
    }
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(vehicle_toml(args.log, r, fields, out["intervals"]))
    if args.plot:
        u, hz = axis_grid(data)
        ks = [k for k, n in enumerate(AXES) if n in r.axes]  # a mission's log may leave yaw out
        sim = np.column_stack(
            [
                simulate_axis(
                    r.axes[AXES[k]], u.euler_sp_rad[:, k], u.euler_rad[0, k], u.rates_rad_s[0, k], hz
                )
                for k in ks
            ]
        )
        from ..plots import identify_figures

        files = identify_figures(
            u.t_s, u.euler_rad[:, ks], sim, u.euler_sp_rad[:, ks], tuple(AXES[k] for k in ks), args.plot
        )
    if args.json:
        print(json_text(out))
        return 0
    print(f"identified from {args.log} ({r.source}, {r.samples} samples):")
    print(f"  {'axis':6s} {'attitude P (1/s)':>20s} {'rate P (1/s)':>18s} {'delay (ms)':>10s} {'VAF':>6s}")
    for n, a in r.axes.items():
        print(
            f"  {n:6s} {a.attitude_p_1_s:10.3f} ± {a.attitude_p_hw:<7.3f} {a.rate_p_1_s:9.3f} ± {a.rate_p_hw:<6.3f} {a.delay_s * 1e3:10.1f} {a.vaf:6.3f}"
        )
    print(
        f"  hover thrust {r.hover_thrust:.4f} ± {r.hover_thrust_hw:.4f} (normalised, as the stack's thrust means it; VAF {r.vaf_vertical:.3f}),"
        f" its incremental gain {r.thrust_slope_ratio:.3f} ± {r.thrust_slope_ratio_hw:.3f} of the proportional one"
    )
    print(
        "  drag (N/(m/s) on "
        + f"{mass:g} kg): "
        + ", ".join(
            f"{ax} {fields[f'drag_{ax}_n_s_m']:.3f} ± {out['intervals'][f'drag_{ax}_n_s_m']:.3f}"
            for ax in "xyz"
        )
    )
    if "drag_quadratic_n_s2_m2" in fields:
        print(
            f"  quadratic drag (N/(m/s)² on {mass:g} kg, x and y): {fields['drag_quadratic_n_s2_m2']:.4f} ± {out['intervals']['drag_quadratic_n_s2_m2']:.4f}"
        )
    if fl is not None:
        print(floors_line(fl))
    for note in r.notes:
        print(f"  note: {note}")
    if args.out:
        print(f"vehicle file: {args.out} (use with --vehicle)")
    if args.plot:
        print(f"plots: {', '.join(files)}")
    return 0


def _with_others(fl, others, r, args):
    """The floors of the first log and of every ``--floors-from`` log as one (the largest)."""
    if not others:
        return fl
    from ..errors import InputError
    from ..identify.fit import flight_floors
    from ..identify.floors import largest_floors

    every = [fl] + [flight_floors(d, r) for d in others]
    for log, f in zip((args.log, *args.floors_from), every):
        if f is None:
            raise InputError(f"{log}: no airborne positions to measure the floors on")
    return largest_floors(every)


def floors_line(fl) -> str:
    mm = lambda v: ", ".join(f"{1e3 * x:.1f}" for x in v)  # noqa: E731
    line = (
        f"  estimate noise (its wander about its smooth course, x y z): position [{mm(fl.position_noise_m)}] mm, "
        f"velocity [{mm(fl.velocity_noise_m_s)}] mm/s; "
        + (
            f"gusts ({fl.method}, about its slow course) [{mm(fl.gust_m_s2)}] mm/s², "
            f"the course's drift [{mm(fl.drift_m_s3)}] mm/s³"
            if fl.gust_m_s2 is not None
            else "no gust bound (identify this project's MCAP, or a log that excites the thrust, for it)"
        )
    )
    if fl.constant_m_s2 is not None:
        from ..theory.disturbance import DEFAULT_BOX_M_S2

        box = ", ".join(
            f"{max(abs(x) * 1.2 + 0.05, b):.2f}" for x, b in zip(fl.course_peak_m_s2, DEFAULT_BOX_M_S2)
        )
        line += (
            f"\n  the disturbance's constant part (x y z): [{mm(fl.constant_m_s2)}] mm/s², its slow course up to "
            f"[{mm(fl.course_peak_m_s2)}] mm/s² — a mission's box must hold it, "
            f"e.g. [design] disturbance_m_s2 = [{box}]"
        )
    gp, cp = fl.gust_process, fl.course_process
    if gp is not None:
        g3 = lambda v: ", ".join(f"{x:.3g}" for x in v)  # noqa: E731
        line += (
            f"\n  as processes (Gauss–Markov, the probable answer's): gusts σ [{mm(gp.sigma_m_s2)}] mm/s², "
            f"τ [{g3(gp.correlation_s)}] s; slow course σ [{mm(cp.sigma_m_s2)}] mm/s², τ [{g3(cp.correlation_s)}] s; "
            f"misfit of the autocovariance [{', '.join(f'{x:.0%}' for x in gp.misfit)}]"
        )
    if fl.truth_position_std_m is not None:
        line += (
            f"\n  the estimate less the simulator's truth (std): position [{mm(fl.truth_position_std_m)}] mm, "
            f"velocity [{mm(fl.truth_velocity_std_m_s)}] mm/s — the flown path is that far from the logged one"
        )
    return line


def floors_json(fl) -> dict:
    return {
        "position_noise_m": list(fl.position_noise_m),
        "velocity_noise_m_s": list(fl.velocity_noise_m_s),
        "gust_m_s2": list(fl.gust_m_s2) if fl.gust_m_s2 is not None else None,
        "method": fl.method,
        "samples": fl.samples,
        "truth_position_std_m": list(fl.truth_position_std_m) if fl.truth_position_std_m else None,
        "truth_velocity_std_m_s": list(fl.truth_velocity_std_m_s) if fl.truth_velocity_std_m_s else None,
        "constant_m_s2": list(fl.constant_m_s2) if fl.constant_m_s2 else None,
        "drift_m_s3": list(fl.drift_m_s3) if fl.drift_m_s3 else None,
        "course_peak_m_s2": list(fl.course_peak_m_s2) if fl.course_peak_m_s2 else None,
        **{
            f"{name}_process": None
            if proc is None
            else {
                "sigma_m_s2": list(proc.sigma_m_s2),
                "correlation_s": list(proc.correlation_s),
                "autocovariance_misfit": list(proc.misfit),
            }
            for name, proc in (("gust", fl.gust_process), ("course", fl.course_process))
        },
    }


def floors_only(args, fl, why: str) -> int:
    """``identify`` of a log that does not excite the attitude loop: its floors alone."""
    from ..report import json_text

    fields = fl.vehicle_fields()
    note = f"the attitude loop, thrust and drag not identified ({why.removeprefix('identify: ')}): the floors only"
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(
                f"# the verdict's floors identified by `gcs-regulator identify` from {os.path.basename(args.log)} "
                f"({fl.method}, {fl.samples} samples); {note}\n[vehicle]\n"
                + "".join(f"{k} = [{', '.join(f'{x:.4g}' for x in v)}]\n" for k, v in fields.items())
            )
    if args.json:
        print(
            json_text(
                {
                    "vehicle": fields,
                    "floors": floors_json(fl),
                    "notes": [note],
                }
            )
        )
        return 0
    print(f"identified from {args.log} ({fl.samples} samples): {note}")
    print(floors_line(fl))
    if args.out:
        print(
            f"vehicle file: {args.out} (its keys go with the rest of a vehicle file's, or with --vehicle as they are)"
        )
    return 0


def vehicle_toml(log: str, r, fields: dict, intervals: dict) -> str:
    from ..identify.floors import SUP_MARGIN

    lines = [
        f"# identified by `gcs-regulator identify` from {os.path.basename(log)} ({r.source}, {r.samples} samples)",
        f"# hover thrust {r.hover_thrust:.4f} ± {r.hover_thrust_hw:.4f} (normalised): set the stack's hover-thrust parameter to it,",
        "# or let the disturbance model absorb the difference.  95 % half-widths after each value.",
        "[vehicle]",
    ]
    for k, v in fields.items():
        if isinstance(v, list):
            how = f", the log's largest × {1 + SUP_MARGIN:g}" if k in ("gust_m_s2", "drift_m_s3") else ""
            lines.append(
                f"{k} = [{', '.join(f'{x:.4g}' for x in v)}]  # the verdict's floor (docs/theory.md §7f{how})"
            )
            continue
        lines.append(f"{k} = {v:.6g}  # " + (f"± {intervals[k]:.3g}" if k in intervals else "no interval"))
    return "\n".join(lines) + "\n"
