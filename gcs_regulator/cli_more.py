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
                      sim_speed=args.sim_speed, sim_loss=args.sim_loss, sim_delay_ms=args.sim_delay_ms, quiet=args.quiet, plan=args.plan)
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
        f"  loop {s.loop_rate_hz:.1f} Hz (vehicle time), {s.ticks} ticks, {s.deadline_misses} deadline misses, latency p50 {s.latency_p50_ms:.2f} ms p99 {s.latency_p99_ms:.2f} ms, jitter {s.jitter_ms:.2f} ms",
        f"  log: {s.log}",
    ])


def add_subcommands(sub) -> None:
    from pathlib import Path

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
    p.add_argument("--hover", type=float, default=5.0, help="seconds to hover at the final waypoint (default 5)")
    p.add_argument("--telemetry-timeout", type=float, default=0.3, help="ground failsafe: telemetry older than this (s, vehicle time)")
    p.add_argument("--max-error", type=float, default=3.0, help="ground failsafe: position error limit (m) after the first dwell time")
    p.add_argument("--sim-speed", type=float, default=1.0, help="with --sim: the vehicle's speed factor")
    p.add_argument("--sim-loss", type=float, default=0.0, help="with --sim: packet loss probability")
    p.add_argument("--sim-delay-ms", type=float, default=0.0, help="with --sim: one-way delay (ms)")
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.set_defaults(func=cmd_fly)

    p = sub.add_parser("reproduce", help="regenerate the paper's results: Table 1, Fig. 3-8, dwell times -> DIR/report.md")
    p.add_argument("--out", default="reproduction", help="output directory (default: reproduction)")
    p.add_argument("--mission", default=str(Path(__file__).resolve().parent.parent / "missions" / "paper_example.toml"), help=argparse_help())
    p.add_argument("--dt", type=float, default=1e-3, help="RK4 step in s (default 1 ms)")
    p.set_defaults(func=cmd_reproduce)


def argparse_help() -> str:
    return "mission file (default: the paper's example)"
