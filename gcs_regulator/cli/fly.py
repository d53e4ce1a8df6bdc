"""``gcs-regulator fly``: fly a mission over MAVLink under the regulator, logged to MCAP.

Exit codes: 0 completed, 1 refused by the check, 2 bad input, 3 not completed (link error,
failsafe), 4 completed but the flight log is incomplete.
"""

from __future__ import annotations

import math
import shlex
import sys

from ..fly.options import DEFAULT_SYSID
from ..errors import InputError, LinkError, LinkTimeout
from ..log.live import DEFAULT_HOST, DEFAULT_PORT, parse_address
from ..validate import check_output_file, check_url, join_negative_values, serial_url
from .common import (
    add_disturbance_args,
    add_gate_args,
    add_from_vehicle_args,
    add_plan_args,
    add_vehicle_arg,
    load_mission_args,
)

EXIT_LOG_INCOMPLETE = 4


def add_parser(sub) -> None:
    # long: one add_argument per flag of fly, in --help order
    from ..verdict.question import SURVEY_S

    p = sub.add_parser(
        "fly",
        help="fly a mission over MAVLink under the regulator, logging everything to MCAP",
        epilog="exit codes: 0 completed, 1 refused by the check, 2 bad input, 3 not completed, 4 completed but the log is incomplete",
    )
    p.add_argument(
        "mission", nargs="?", help="mission TOML file or QGroundControl .plan (none with --from-vehicle)"
    )
    add_vehicle_arg(p)
    add_plan_args(p)
    add_from_vehicle_args(p, connect=False)
    p.add_argument(
        "--connect",
        metavar="URL",
        help="pymavlink connection string, e.g. udpin:0.0.0.0:14550 (SITL sends there), "
        "tcp:127.0.0.1:5760, serial:/dev/ttyACM0:921600 or a serial device path (with --baud)",
    )
    p.add_argument(
        "--baud",
        type=int,
        metavar="BAUD",
        help="a serial device's rate when --connect is its path (default 57600); sets the link budget",
    )
    p.add_argument(
        "--link-bps",
        type=float,
        metavar="BPS",
        help="the link's capacity in bit/s, shared by both directions (a telemetry radio's air rate "
        "after its error correction, a router's uplink): the loop rate is chosen to fit it",
    )
    p.add_argument(
        "--sysid",
        type=int,
        default=DEFAULT_SYSID,
        help=f"this ground station's MAVLink system id (default {DEFAULT_SYSID}: not QGroundControl's, MAVProxy's "
        "or Mission Planner's 255); fly refuses to arm when another station with the same id is heard",
    )
    p.add_argument(
        "--sim", action="store_true", help="start the built-in vehicle on a free loopback port and fly it"
    )
    p.add_argument(
        "--autopilot",
        choices=("builtin", "ardupilot", "px4"),
        help="autopilot profile (default: from the heartbeat)",
    )
    p.add_argument("--rate", type=float, default=50.0, help="loop rate in Hz of vehicle time (default 50)")
    p.add_argument("--log", metavar="FILE.mcap", help="flight log (default flights/<UTC>_<mission>.mcap)")
    p.add_argument("--force", action="store_true", help="fly even if the pre-flight check says infeasible")
    p.add_argument("--land", action="store_true", help="land and disarm after the final hover")
    p.add_argument("--signing-key", metavar="FILE", help="MAVLink 2 signing key (32 bytes or 64 hex digits)")
    p.add_argument(
        "--set-params",
        action="store_true",
        help="allow setting the parameters the profile needs (ArduPilot GUID_OPTIONS, ATC_ANGLE_BOOST), the failsafes for --on-loss and the fence",
    )
    p.add_argument(
        "--plan",
        action="store_true",
        help="retime the mission from the live start state before arming (see `plan`)",
    )
    p.add_argument(
        "--lead-in",
        action="store_true",
        help="with --plan: prepend a lead-in segment from the live start state",
    )
    p.add_argument(
        "--hover", type=float, default=5.0, help="seconds to hover at the final waypoint (default 5)"
    )
    p.add_argument(
        "--survey-s",
        type=float,
        default=SURVEY_S,
        metavar="S",
        help=f"seconds the take-off's hover lasts before the mission, at least {SURVEY_S:g}: the disturbance estimate "
        "converges in it, which the verdict counts on, and it measures today's air — the check from the hover "
        "judges with the larger of the vehicle file's floors and today's (default %(default)g)",
    )
    add_gate_args(p, "the answer the pre-flight check judges by")
    p.add_argument(
        "--heartbeat-timeout",
        type=float,
        default=15.0,
        metavar="S",
        help="wait this long (wall s) for the vehicle's first HEARTBEAT",
    )
    p.add_argument(
        "--telemetry-timeout",
        type=float,
        default=0.3,
        help="ground failsafe: telemetry older than this (s of vehicle time, and at least 0.25 s of wall time whatever --sim-speed)",
    )
    p.add_argument(
        "--abort-error-m",
        "--max-error",
        dest="max_error",
        type=float,
        default=None,
        metavar="M",
        help="guard: the tracking error (m) after the first dwell time that ends the flight in the --on-loss "
        "mode (default: the larger of 1 m and 20 x the mission's permissible error)",
    )
    p.add_argument(
        "--on-loss",
        choices=("land", "rtl", "hold"),
        default="land",
        help="what the vehicle does when fly ends, is interrupted or dies, or the link is lost: land (default), "
        "rtl, or hold (position hold / brake, landing after 30 s); with --set-params the stack's own failsafes "
        "are set to it (docs/safety.md)",
    )
    p.add_argument(
        "--accept-unsafe-failsafe",
        action="store_true",
        help="fly a vehicle whose failsafes would leave it flying with no ground station (refused otherwise)",
    )
    p.add_argument(
        "--fence-margin-m",
        type=float,
        default=3.0,
        metavar="M",
        help="guard: the fence is the mission's bounding box grown by this (m, default 3); with --set-params "
        "the stack's own fence is set around it",
    )
    p.add_argument("--sim-speed", type=float, default=1.0, help="with --sim: the vehicle's speed factor")
    p.add_argument("--sim-loss", type=float, default=0.0, help="with --sim: packet loss probability")
    p.add_argument(
        "--sim-delay-ms", type=float, default=0.0, help="with --sim: one-way delay (ms of vehicle time)"
    )
    p.add_argument(
        "--loop-delay-ms",
        type=float,
        default=None,
        metavar="MS",
        help="the loop delay the regulator predicts over (measurement to effect, ms; default the vehicle's loop_delay_s, "
        "which `identify` measures; 0 = no prediction, the paper's loop)",
    )
    p.add_argument(
        "--identify",
        action="store_true",
        help="instead of the mission, fly the identification manoeuvre in hover at its first waypoint (attitude and thrust "
        "doublets, tilt <= 10 deg, inside a 1 m box); `gcs-regulator identify LOG` then fits the vehicle from its log",
    )
    p.add_argument(
        "--sim-start",
        choices=("ground", "air"),
        default="ground",
        help="with --sim: start on the ground at home like a real flight (default: take-off, lead-in, mission, hold), "
        "or in the air at the mission's start state (reproduction runs)",
    )
    p.add_argument(
        "--sim-args",
        default="",
        help='with --sim: extra arguments for the built-in vehicle, e.g. "--wind-force 0.5,0,0"',
    )
    p.add_argument("--json", action="store_true", help="print the summary as one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress output")
    p.add_argument(
        "--setpoints",
        choices=("attitude", "position"),
        default="attitude",
        help="attitude: the regulator's SET_ATTITUDE_TARGET (default); position: the baseline, the autopilot's own position "
        "controller fed the exosystem's p, v, a as SET_POSITION_TARGET_LOCAL_NED",
    )
    p.add_argument(
        "--live",
        nargs="?",
        const=f"{DEFAULT_HOST}:{DEFAULT_PORT}",
        metavar="HOST:PORT",
        help=f"serve the flight live to Foxglove (WebSocket, default {DEFAULT_HOST}:{DEFAULT_PORT}; port 0: a free one): "
        "the log's topics plus the reference, the trail and the dwell countdown",
    )
    add_disturbance_args(p, "fly", box=False)
    p.set_defaults(func=run)


def split_sim_args(text: str) -> list[str]:
    """``--sim-args`` as the shell would split it; an unclosed quote is bad input."""
    try:
        return shlex.split(text or "")
    except ValueError as exc:  # shlex: "No closing quotation", "No escaped character"
        raise InputError(f"--sim-args {text!r}: {exc}") from None


def check_sim_args(extra: list[str]) -> None:
    """``--sim-args``: parsed and validated by the built-in vehicle's own parser before anything starts."""
    import argparse

    from sim.cli import add_arguments, config_from_args

    class Refuse(argparse.ArgumentParser):
        def error(self, message):
            raise InputError(f"--sim-args: {message}")

    p = Refuse(prog="--sim-args", add_help=False)
    add_arguments(p)
    ns = p.parse_args(join_negative_values(extra))
    try:
        config_from_args(ns)
    except InputError as exc:
        raise InputError(f"--sim-args: {exc}") from None


def run(args) -> int:
    # long: one validation per flag, then FlyOptions field by field
    from ..verdict.question import SURVEY_S
    from ..fly import FlyOptions, fly
    from ..link.mavlink import load_signing_key
    from ..log.provenance import cli_command
    from ..report import format_flight, json_text

    if args.from_vehicle and args.sim:
        raise InputError(
            "fly: --from-vehicle downloads the mission of the vehicle at --connect; the built-in vehicle of --sim has none yet"
        )
    if not (args.max_home_distance > 0 and math.isfinite(args.max_home_distance)):
        raise InputError(f"--max-home-distance: must be > 0 m, got {args.max_home_distance:g}")
    mission = load_mission_args(args)
    if args.log:
        check_output_file(args.log, "--log")
    if not args.sim and not args.connect:
        raise InputError("fly: say where the vehicle is: --connect URL (e.g. udpin:0.0.0.0:14550) or --sim")
    if args.sim and args.connect:
        raise InputError(
            "fly: --sim starts its own vehicle on a free loopback port; --connect names another one: give one of them"
        )
    if args.connect:
        args.connect = serial_url(args.connect, args.baud)
        check_url(args.connect, "--connect")
    elif args.baud is not None:
        raise InputError("--baud: names the rate of the serial device of --connect; --sim has none")
    if args.link_bps is not None and not (args.link_bps > 0 and math.isfinite(args.link_bps)):
        raise InputError(f"--link-bps: must be > 0 bit/s, got {args.link_bps:g}")
    if not 1 <= args.sysid <= 255:
        raise InputError(f"--sysid: must be a MAVLink system id in 1..255, got {args.sysid}")
    if not (1.0 <= args.rate <= 1000.0):
        raise InputError(f"--rate: must be within 1..1000 Hz, got {args.rate:g}")
    for flag, value, ok, want in (
        ("--telemetry-timeout", args.telemetry_timeout, args.telemetry_timeout > 0, "> 0 s"),
        (
            "--abort-error-m/--max-error",
            args.max_error if args.max_error is not None else 1.0,
            args.max_error is None or args.max_error > 0,
            "> 0 m",
        ),
        ("--fence-margin-m", args.fence_margin_m, args.fence_margin_m >= 0, ">= 0 m"),
        ("--hover", args.hover, args.hover >= 0, ">= 0 s"),
        ("--survey-s", args.survey_s, args.survey_s >= SURVEY_S, f">= {SURVEY_S:g} s"),
        ("--confidence", args.confidence, 0.5 <= args.confidence < 1, "within [0.5, 1)"),
        ("--heartbeat-timeout", args.heartbeat_timeout, args.heartbeat_timeout > 0, "> 0 s"),
        ("--sim-speed", args.sim_speed, 0 < args.sim_speed <= 50, "within (0, 50]"),
        ("--sim-loss", args.sim_loss, 0 <= args.sim_loss < 1, "within [0, 1)"),
        ("--sim-delay-ms", args.sim_delay_ms, args.sim_delay_ms >= 0, ">= 0 ms"),
        (
            "--loop-delay-ms",
            args.loop_delay_ms or 0.0,
            0 <= (args.loop_delay_ms or 0.0) <= 1000,
            "within [0, 1000] ms",
        ),
    ):
        if not (ok and math.isfinite(value)):
            raise InputError(f"{flag}: must be {want}, got {value:g}")
    sim_extra = split_sim_args(args.sim_args)
    if sim_extra:
        check_sim_args(sim_extra)
    opts = FlyOptions(
        connect=args.connect,
        sim=args.sim,
        autopilot=args.autopilot,
        vehicle_file=args.vehicle,
        rate_hz=args.rate,
        log_path=args.log,
        force=args.force,
        land=args.land,
        signing_key=load_signing_key(args.signing_key) if args.signing_key else None,
        signing_key_path=args.signing_key,
        set_params=args.set_params,
        hover_s=args.hover,
        survey_s=args.survey_s,
        gate=args.gate,
        confidence=args.confidence,
        telemetry_timeout_s=args.telemetry_timeout,
        max_error_m=args.max_error,
        on_loss=args.on_loss,
        accept_unsafe_failsafe=args.accept_unsafe_failsafe,
        fence_margin_m=args.fence_margin_m,
        sim_speed=args.sim_speed,
        sim_loss=args.sim_loss,
        sim_delay_ms=args.sim_delay_ms,
        quiet=args.quiet,
        plan=args.plan,
        lead_in=args.lead_in,
        sim_extra=tuple(sim_extra),
        disturbance_model=not args.no_disturbance_model,
        setpoints=args.setpoints,
        sim_start=args.sim_start,
        heartbeat_timeout_s=args.heartbeat_timeout,
        identify=args.identify,
        live=parse_address(args.live) if args.live else None,
        max_home_distance_m=args.max_home_distance,
        loop_delay_ms=args.loop_delay_ms,
        link_bps=args.link_bps,
        sysid=args.sysid,
        command=cli_command(args.argv) if getattr(args, "argv", None) else None,
    )
    say = (lambda s: None) if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    try:
        summary = fly(mission, opts, say)
    except (LinkError, LinkTimeout) as exc:
        print(f"gcs-regulator fly: error: {exc}", file=sys.stderr)
        if args.json and getattr(exc, "summary", None) is not None:
            print(json_text(exc.summary.to_json()))  # a failed flight still prints its JSON
        return 3
    if args.json:
        print(json_text(summary.to_json()))
    else:
        print(format_flight(summary))
    if summary.log_error:
        print(
            f"gcs-regulator fly: warning: the flight log is incomplete: {summary.log_error}", file=sys.stderr
        )
    if summary.refused:
        return 1
    if not summary.completed:
        return 3
    return EXIT_LOG_INCOMPLETE if summary.log_error else 0
