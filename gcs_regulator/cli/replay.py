"""``gcs-regulator replay``: summarise, plot, re-analyse, export or re-stream an MCAP flight log."""

from __future__ import annotations

import os
import sys
from dataclasses import asdict

from ..errors import InputError, LogError
from ..log.live import DEFAULT_HOST, DEFAULT_PORT, parse_address
from ..validate import check_output_dir, check_output_file, check_url
from .common import add_design_args, add_log_argument, log_path, poles_arg


def add_parser(sub) -> None:
    p = sub.add_parser(
        "replay",
        help="summarise, plot, re-analyse, export or re-stream an MCAP flight log (or summarise a .tlog)",
    )
    add_log_argument(p, "MCAP flight log, or a MAVLink .tlog")
    p.add_argument("--plot", metavar="DIR", help="write PNG figures into DIR")
    p.add_argument(
        "--reanalyse",
        action="store_true",
        help="re-run check and simulation from the log's start state with another design",
    )
    add_design_args(p, defaults=False)
    p.add_argument(
        "--stream",
        metavar="URL",
        help="re-send the vehicle's recorded packets to URL (e.g. udpout:127.0.0.1:14550)",
    )
    p.add_argument(
        "--live",
        nargs="?",
        const=f"{DEFAULT_HOST}:{DEFAULT_PORT}",
        metavar="HOST:PORT",
        help=f"serve the log to Foxglove (WebSocket, default {DEFAULT_HOST}:{DEFAULT_PORT}): it plays, at --time-factor, once a "
        "client subscribes; play, pause and seek from Foxglove's playback bar",
    )
    p.add_argument(
        "--time-factor",
        type=float,
        default=1.0,
        metavar="X",
        help="with --stream or --live: times faster than the flight was recorded (default 1)",
    )
    p.add_argument(
        "--export",
        nargs=2,
        metavar=("FORMAT", "OUT"),
        help="csv DIR or parquet DIR (one file per channel, named columns), or tlog DIR|FILE.tlog (both directions' packets)",
    )
    p.add_argument(
        "--repair",
        metavar="OUT",
        help="write every whole record of a log cut short (a killed fly) into OUT, a complete "
        "indexed MCAP every reader opens, and stop",
    )
    p.add_argument(
        "--truth",
        metavar="FILE.BIN",
        help="an ArduPilot SITL's dataflash log of the same flight: the tracking error in the "
        "simulator's truth (its SIM records) beside the estimate's, and how far the estimate was off",
    )
    p.add_argument("--json", action="store_true", help="the summary as one JSON object")
    p.set_defaults(func=run)


def _repair(args) -> int:
    from ..log.repair import repair
    from ..report import json_text

    if not os.path.isfile(args.log):
        raise InputError(f"{args.log}: no such file")
    check_output_file(args.repair, "--repair")
    r = repair(args.log, args.repair)
    if args.json:
        print(json_text(asdict(r)))
    else:
        state = "was complete" if r.source_complete else f"was cut short ({r.error})"
        print(
            f"repaired {args.log} ({state}) -> {args.repair}: {r.messages} messages on {r.channels} channels, "
            f"{r.attachments} attachments, {r.metadata} metadata records"
        )
    return 0


def _tlog(args) -> int:
    """A ground station's telemetry log: its summary (the MCAP-only actions refused by name)."""
    from ..replay.tlog import format_summary, read_tlog, summary
    from ..report import json_text

    asked = [f for f, on in (("--plot", args.plot), ("--reanalyse", args.reanalyse), ("--truth", args.truth),
                             ("--export", args.export), ("--stream", args.stream), ("--live", args.live),
                             ("--repair", args.repair)) if on]  # fmt: skip
    if asked:
        raise InputError(
            f"{args.log}: {asked[0]} needs an MCAP flight log; a .tlog gives its summary (and identify reads it)"
        )
    r = summary(read_tlog(args.log))
    print(json_text(r) if args.json else format_summary(r))
    return 0


def run(args) -> int:
    # long: one branch per replay action (repair, export, stream, live, truth, plots)
    from .. import replay
    from ..plots import replay_figures
    from ..replay.truth import read_sitl_truth, truth_errors
    from ..report import format_reanalysis, format_replay, json_text

    from ..replay.tlog import is_tlog

    args.log = log_path(args)
    if not (args.time_factor > 0):
        raise InputError(f"--time-factor: must be > 0, got {args.time_factor:g}")
    if args.export and args.export[0] not in ("csv", "parquet", "tlog"):
        raise InputError(f"--export: unknown format {args.export[0]!r} (csv, parquet or tlog)")
    poles = poles_arg(args)
    live = parse_address(args.live) if args.live else None
    if args.stream:
        check_url(args.stream, "--stream")
    if args.plot:
        check_output_dir(args.plot, "--plot")
    if args.export:
        out = args.export[1]
        to_file = args.export[0] == "tlog" and out.lower().endswith(".tlog")
        (check_output_file if to_file else check_output_dir)(out, "--export")
    if args.repair:
        return _repair(args)
    if live is not None:  # any complete MCAP, ours or not (foxglove-sdk is loaded only for this)
        from ..replay.live import serve

        serve(args.log, *live, speed=args.time_factor, say=lambda s: print(s, file=sys.stderr, flush=True))
        return 0
    if is_tlog(args.log):
        return _tlog(args)
    if args.export:  # first: any MCAP exports, whether or not it is a flight log the summary reads
        kind, out = args.export
        if kind in ("csv", "parquet"):
            files = (replay.export_csv if kind == "csv" else replay.export_parquet)(args.log, out)
            print(f"{kind}: {len(files)} files in {out}", file=sys.stderr)
        else:
            print(f"tlog: {replay.export_tlog(args.log, out)}", file=sys.stderr)
    log = replay.load(args.log, keep_ticks=bool(args.plot or args.reanalyse or args.truth))
    warn = log.status.warning()
    if warn:
        print(f"gcs-regulator replay: warning: {warn}", file=sys.stderr)
    if log.status.messages == 0 and not log.status.complete:
        raise LogError(f"{args.log}: no readable MCAP records ({log.status.error})")
    report = replay.analyse(log)
    if args.truth:
        if not report.get("segments"):
            raise InputError(f"{args.log}: --truth needs a gcs_regulator flight log with a mission flown")
        t_s, p_nwu = read_sitl_truth(args.truth)
        report["truth"] = truth_errors(
            log.ticks,
            log.mission().times_s,
            report["segments"][0]["predicted_exact_s"],
            t_s,
            p_nwu,
            report["metrics"]["loop_rate_hz"] or 50.0,
        )
    re = None
    if args.reanalyse:
        if not report.get("ours"):
            raise InputError(f"{args.log}: --reanalyse needs a gcs_regulator flight log (mission and ticks)")
        re = replay.reanalyse(log, args.plant, args.gain, poles)
        if args.json:  # what the text table shows, as numbers (not the arrays behind the plots)
            report["reanalysis"] = {
                "design": re["design"],
                "check": re["check"].to_json(),
                "segments": re["segments"],
            }
    # with --json stdout holds the one JSON object; what else is said goes to stderr
    say = (lambda line: print(line, file=sys.stderr)) if args.json else print
    if args.json:
        print(json_text(report))
    else:
        print(format_replay(report))
        if re is not None:
            print(format_reanalysis(re))
    if args.plot:
        if not report.get("ours"):
            raise InputError(f"{args.log}: --plot needs a gcs_regulator flight log")
        files = replay_figures(log.mission(), log.ticks, args.plot, log.mission().permissible_error_m, re)
        say(f"plots: {', '.join(files)}")
    if args.stream:
        replay.stream(args.log, args.stream, args.time_factor, say=lambda s: print(s, file=sys.stderr))
    return 0
