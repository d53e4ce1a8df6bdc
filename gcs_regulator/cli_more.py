"""Subcommands beyond design/check (reproduce, sim, fly, replay, plan) — registered here
so :mod:`gcs_regulator.cli` stays short."""

from __future__ import annotations

import sys


def cmd_reproduce(args) -> int:
    import time

    from .mission_file import load_mission
    from .reproduce import write_report

    t0 = time.monotonic()
    mission = load_mission(args.mission)
    path = write_report(mission, args.out, dt=args.dt, progress=lambda s: print(s, file=sys.stderr))
    print(f"report: {path} ({time.monotonic() - t0:.1f} s)")
    return 0


def cmd_sim(args) -> int:
    from sim.cli import run

    return run(args)


def cmd_fly(args) -> int:
    import json
    import shlex

    from .errors import InputError, LinkError, LinkTimeout
    from .fly import FlyOptions, fly
    from .link.mavlink import load_signing_key
    from .mission_file import load_mission

    mission = load_mission(args.mission)
    if not args.sim and not args.connect:
        raise InputError("fly: say where the vehicle is: --connect URL (e.g. udpin:0.0.0.0:14550) or --sim")
    if not (1.0 <= args.rate <= 1000.0):
        raise InputError(f"--rate: must be within 1..1000 Hz, got {args.rate:g}")
    opts = FlyOptions(connect=args.connect, sim=args.sim, autopilot=args.autopilot, rate_hz=args.rate, log_path=args.log, force=args.force,
                      land=args.land, signing_key=load_signing_key(args.signing_key) if args.signing_key else None, signing_key_path=args.signing_key,
                      set_params=args.set_params, hover_s=args.hover, telemetry_timeout_s=args.telemetry_timeout, max_error_m=args.max_error,
                      sim_speed=args.sim_speed, sim_loss=args.sim_loss, sim_delay_ms=args.sim_delay_ms, quiet=args.quiet, plan=args.plan, lead_in=args.lead_in,
                      sim_extra=tuple(shlex.split(args.sim_args)))
    say = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        summary = fly(mission, opts, say)
    except (LinkError, LinkTimeout) as exc:
        print(f"gcs-regulator fly: error: {exc}", file=sys.stderr)
        return 3
    if args.json:
        print(json.dumps(summary.to_json()))
    else:
        print(format_summary(summary))
    if summary.refused:
        return 1
    return 0 if summary.completed else 3


def format_summary(s) -> str:
    wp = ", ".join(f"{e:.4f}" for e in s.waypoint_errors_m)
    return "\n".join([
        f"flight: {'COMPLETED' if s.completed else 'NOT COMPLETED'} ({s.reason}); autopilot profile {s.autopilot}",
        f"  waypoint position errors (m): [{wp}]",
        f"  after the first dwell time: max {s.max_error_after_dwell_m:.4f} m, RMS {s.rms_error_after_dwell_m:.4f} m; arrival at eps_s {s.arrival_s:.2f} s "
        f"(check predicted {s.dwell_exact_s[0] if s.dwell_exact_s else float('nan'):.2f} s)",
        f"  loop {s.loop_rate_hz:.1f} Hz (vehicle time), {s.ticks} ticks, {s.deadline_misses} deadline misses, {s.telemetry_gaps} telemetry gaps, latency p50 {s.latency_p50_ms:.2f} ms p99 {s.latency_p99_ms:.2f} ms, jitter {s.jitter_ms:.2f} ms",
        f"  log: {s.log}",
    ])


def cmd_replay(args) -> int:
    import json

    from . import replay
    from .errors import InputError

    if args.speed <= 0:
        raise InputError(f"--speed: must be > 0, got {args.speed:g}")
    log = replay.load(args.log, keep_ticks=bool(args.plot or args.reanalyse))
    warn = log.status.warning()
    if warn:
        print(f"gcs-regulator replay: warning: {warn}", file=sys.stderr)
    if log.status.messages == 0 and not log.status.complete:
        from .errors import LogError

        raise LogError(f"{args.log}: no readable MCAP records ({log.status.error})")
    report = replay.analyse(log)
    if args.json:
        print(json.dumps(report, default=str))
    else:
        print(replay.format_summary(report))
    re = None
    if args.reanalyse:
        if not report.get("ours"):
            raise InputError(f"{args.log}: --reanalyse needs a gcs_regulator flight log (mission and ticks)")
        poles = None
        if args.poles:
            from .cli import _floats

            poles = _floats(args.poles, "--poles", (12,))
        re = replay.reanalyse(log, args.plant, args.gain, poles)
        print(replay.format_reanalysis(re))
    if args.plot:
        if not report.get("ours"):
            raise InputError(f"{args.log}: --plot needs a gcs_regulator flight log")
        from .plots import replay_figures

        files = replay_figures(log.mission(), log.ticks, args.plot, log.mission().permissible_error_m, re)
        print(f"plots: {', '.join(files)}")
    if args.export:
        kind, out = args.export
        if kind == "csv":
            files = replay.export_csv(args.log, out)
            print(f"csv: {len(files)} files in {out}")
        elif kind == "tlog":
            print(f"tlog: {replay.export_tlog(args.log, out)}")
        else:
            raise InputError(f"--export: unknown format {kind!r} (csv or tlog)")
    if args.stream:
        replay.stream(args.log, args.stream, args.speed, say=lambda s: print(s, file=sys.stderr))
    return 0


def run_plan(mission, design, start, lead_in: bool, margin: float, rate_hz: float = 50.0):
    from .retime import retime

    return retime(mission, design, start, margin=margin, lead_in=lead_in, rate_hz=rate_hz)


def format_plan(r, source: str) -> str:
    import math

    if not r.feasible:
        return f"plan: INFEASIBLE — {r.reason}"
    old = list(r.durations_old_s)
    new = list(r.durations_new_s)
    lines = [f"plan for {source}: total {r.total_old_s:.2f} s -> {r.total_new_s:.2f} s "
             f"({'saves' if r.total_new_s < r.total_old_s else 'costs'} {abs(r.total_old_s - r.total_new_s):.2f} s)"]
    if r.lead_in_s is not None:
        lines.append(f"  lead-in from the start state: {r.lead_in_s:.2f} s (first dwell {r.dwell_exact_s[0]:.3f} s)")
        old = [float("nan")] + old
    lines.append(f"{'seg':>4} {'old (s)':>8} {'new (s)':>8} {'exact dwell':>11} {'peak tilt':>9} {'nonlinear wp err':>16}")
    for j, (o, n_) in enumerate(zip(old, new)):
        lab = "lead" if (r.lead_in_s is not None and j == 0) else str(j + (0 if r.lead_in_s is not None else 1))
        wp = r.waypoint_errors_m[j] if j < len(r.waypoint_errors_m) else float("nan")
        lines.append(f"{lab:>4} {o:>8.2f} {n_:>8.2f} {r.dwell_exact_s[j]:>11.3f} {math.degrees(r.peak_tilt_rad[j]):>8.1f}° {wp:>16.4f}")
    lines.append(f"  ({r.checks} linear checks, {r.simulations} nonlinear simulations; uniform scale {r.uniform_scale:.4f})")
    for n in r.notes:
        lines.append(f"  note: {n}")
    return "\n".join(lines)


def plan_comments(r, source: str, margin: float) -> list[str]:
    c = [f"Retimed by `gcs-regulator plan` from {source}: the fastest timing of the same mandatory waypoints",
         f"that passes the dwell-time check with a {margin:.0%} margin, the tilt and thrust limits, and the nonlinear simulation.",
         f"Segment durations (s): {', '.join(f'{t:.3f}' for t in r.durations_old_s)} -> {', '.join(f'{t:.3f}' for t in r.durations_new_s)}",
         f"Total {r.total_old_s:.2f} s -> {r.total_new_s:.2f} s."]
    if r.lead_in_s is not None:
        c.append(f"A {r.lead_in_s:.2f} s lead-in segment from the start state was prepended; all construction points are explicit (c1).")
    return c


def cmd_plan(args) -> int:
    import json

    from .cli import mission_design, parse_start
    from .errors import InputError
    from .mission_file import load_mission, mission_to_toml

    mission = load_mission(args.mission)
    if not (0.0 <= args.margin < 10.0):
        raise InputError(f"--margin: must be in [0, 10), got {args.margin:g}")
    start = parse_start(args.start) if args.start else mission.start_or_first_waypoint()
    d = mission_design(mission, args)
    r = run_plan(mission, d, start, args.lead_in, args.margin)
    if r.feasible and args.output:
        import dataclasses

        m = dataclasses.replace(r.mission, start_state=start)
        with open(args.output, "w") as fh:
            fh.write(mission_to_toml(m, plan_comments(r, args.mission, args.margin)))
    if args.json:
        out = r.to_json()
        out["output"] = args.output if r.feasible else None
        print(json.dumps(out))
    else:
        print(format_plan(r, args.mission))
        if r.feasible and args.output:
            print(f"written: {args.output}")
    return 0 if r.feasible else 1


def add_subcommands(sub) -> None:
    from pathlib import Path

    from .cli import _design_args

    from sim.cli import add_arguments

    p = sub.add_parser("sim", help="run the built-in MAVLink quadrotor (a SITL stand-in)")
    add_arguments(p)
    p.set_defaults(func=cmd_sim)

    p = sub.add_parser("fly", help="fly a mission over MAVLink under the regulator, logging everything to MCAP")
    p.add_argument("mission", help="mission TOML file")
    p.add_argument("--connect", metavar="URL", help="pymavlink connection string, e.g. udpin:0.0.0.0:14550 (SITL sends there)")
    p.add_argument("--sim", action="store_true", help="start the built-in vehicle on a free loopback port and fly it")
    p.add_argument("--autopilot", choices=("builtin", "ardupilot", "px4"), help="autopilot profile (default: from the heartbeat)")
    p.add_argument("--rate", type=float, default=50.0, help="loop rate in Hz of vehicle time (default 50)")
    p.add_argument("--log", metavar="FILE.mcap", help="flight log (default flights/<UTC>_<mission>.mcap)")
    p.add_argument("--force", action="store_true", help="fly even if the pre-flight check says infeasible")
    p.add_argument("--land", action="store_true", help="land and disarm after the final hover")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (32 bytes or 64 hex digits)")
    p.add_argument("--set-params", action="store_true", help="allow setting the parameters the profile needs (ArduPilot GUID_OPTIONS)")
    p.add_argument("--plan", action="store_true", help="retime the mission from the live start state before arming (see `plan`)")
    p.add_argument("--lead-in", action="store_true", help="with --plan: prepend a lead-in segment from the live start state")
    p.add_argument("--hover", type=float, default=5.0, help="seconds to hover at the final waypoint (default 5)")
    p.add_argument("--telemetry-timeout", type=float, default=0.3, help="ground failsafe: telemetry older than this (s, vehicle time)")
    p.add_argument("--max-error", type=float, default=3.0, help="ground failsafe: position error limit (m) after the first dwell time")
    p.add_argument("--sim-speed", type=float, default=1.0, help="with --sim: the vehicle's speed factor")
    p.add_argument("--sim-loss", type=float, default=0.0, help="with --sim: packet loss probability")
    p.add_argument("--sim-delay-ms", type=float, default=0.0, help="with --sim: one-way delay (ms of vehicle time)")
    p.add_argument("--sim-args", default="", help="with --sim: extra arguments for the built-in vehicle, e.g. \"--wind 0.5,0,0\"")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_fly)

    p = sub.add_parser("replay", help="summarise, plot, re-analyse, export or re-stream an MCAP flight log")
    p.add_argument("log", help="MCAP file")
    p.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    p.add_argument("--reanalyse", action="store_true", help="re-run check and simulation from the log's start state with another design")
    _design_args(p, defaults=False)
    p.add_argument("--stream", metavar="URL", help="re-send the vehicle's recorded packets to URL (e.g. udpout:127.0.0.1:14550)")
    p.add_argument("--speed", type=float, default=1.0, help="with --stream: replay speed factor")
    p.add_argument("--export", nargs=2, metavar=("FORMAT", "DIR"), help="csv DIR or tlog DIR")
    p.add_argument("--json", action="store_true", help="the summary as one JSON object")
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser("plan", help="retime a mission to the fastest feasible timing (optionally with a lead-in from the start state)")
    p.add_argument("mission", help="mission TOML file")
    p.add_argument("--start", help="start state x,y,z[,yaw] (model frame) or 12 states; default: the mission's")
    p.add_argument("--lead-in", action="store_true", help="prepend a segment from the start state to the first waypoint")
    p.add_argument("--margin", type=float, default=0.10, help="dwell-time margin (default 0.10 = 10 %%)")
    p.add_argument("-o", "--output", metavar="OUT.toml", help="write the retimed mission file")
    _design_args(p, defaults=False)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=cmd_plan)

    p = sub.add_parser("reproduce", help="regenerate the paper's results: Table 1, Fig. 3-8, dwell times -> DIR/report.md")
    p.add_argument("--out", default="reproduction", help="output directory (default: reproduction)")
    p.add_argument("--mission", default=str(Path(__file__).resolve().parent.parent / "missions" / "paper_example.toml"),
                   help="mission file (default: the paper's example)")
    p.add_argument("--dt", type=float, default=1e-3, help="RK4 step in s (default 1 ms)")
    p.set_defaults(func=cmd_reproduce)
