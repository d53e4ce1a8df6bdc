"""``gcs-regulator campaign``: many flights on real SITLs (or the built-in vehicle standing in),
each from the ground, judged as ``replay`` judges one, the check scored against them.

Every flight is one Dask task needing one SITL slot (:mod:`gcs_regulator.scale.engine`): on a
LocalCluster of ``--instances K`` one-slot workers (``--scheduler local:K``, the default) or on
a running scheduler's workers (``tcp://HOST:PORT``).  A task carries its mission's and vehicle
file's contents and brings back its row and its log (:mod:`gcs_regulator.scale.flights`); each
row is appended to ``--out`` as its flight ends, ``--resume`` flies only the missions not
there yet.  A failed SITL start, a crashed flight or a lost worker is a row with its reason,
never a lost campaign.
"""

from __future__ import annotations

import math
import os
import sys
import time

from ..errors import InputError
from ..validate import check_output_dir, check_output_file, parse_floats


def add_parser(sub) -> None:
    p = sub.add_parser(
        "campaign",
        help="fly many missions on real SITLs (or the built-in vehicle), locally or on Dask, and score the check",
    )
    p.add_argument("missions", nargs="*", metavar="MISSION", help="mission files to fly (or --random N)")
    p.add_argument("--random", type=int, metavar="N", help="fly N random missions drawn from --seed in --box")
    p.add_argument("--seed", type=int, default=0, help="the random missions' seed (default 0)")
    p.add_argument(
        "--box", metavar="X,Y,Z", help="random waypoints within ±X, ±Y and up to Z m (default 6,6,4)"
    )
    p.add_argument(
        "--sitl",
        required=True,
        metavar="STACK:BIN",
        help="ardupilot:PATH_TO_ARDUCOPTER, px4:PATH_TO_PX4, or builtin (the built-in vehicle standing in for a SITL)",
    )
    p.add_argument(
        "--instances", type=int, default=1, metavar="K", help="SITL instances flying at once (default 1)"
    )
    p.add_argument(
        "--instance-base", type=int, default=0, metavar="I", help="the first instance number (default 0)"
    )
    p.add_argument(
        "--speedup", type=float, default=1.0, help="SITL speed-up where the stack supports it (default 1)"
    )
    p.add_argument(
        "--scheduler",
        metavar="local:K|tcp://HOST:PORT",
        help="where the flights run: a LocalCluster of K one-slot workers (default local:INSTANCES) or a "
        'scheduler whose workers declare their slots (dask worker ... --resources "SITL=K")',
    )
    p.add_argument(
        "--resume", action="store_true", help="fly only the missions that have no row in --out yet"
    )
    p.add_argument(
        "--eps-relative",
        metavar="LO,HI",
        help="with --random: each mission's eps_s drawn as LO..HI times its own stated minimum (check's, "
        "with --vehicle), so that both sides of the verdict are flown",
    )
    p.add_argument(
        "--wind",
        metavar="SPEED[,TURB]",
        help="ArduPilot: per flight a wind of 0..SPEED m/s from a random direction with turbulence TURB "
        "(SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB, SIM_WIND_T_ALT 1); PX4 SIH has none",
    )
    p.add_argument(
        "--fault",
        metavar="KIND[@SEGMENT]",
        help="inject one fault a flight once segment SEGMENT (default 2) runs: sigkill, sigint, sigstop "
        "(fly killed, interrupted, frozen), link-cut (fly's link cut), gps-loss, wind (beyond authority, "
        "ArduPilot); rows: time to the safe mode, drift in the truth, touch-down, final state (docs/safety.md)",
    )
    p.add_argument(
        "--station",
        action="store_true",
        help="with --fault: a QGroundControl-like station (system 255) heartbeating beside fly throughout",
    )
    p.add_argument("--vehicle", metavar="FILE", help="the vehicle file every flight flies with")
    p.add_argument(
        "--setpoints",
        default="attitude",
        metavar="attitude[,position]",
        help="attitude: the regulator; position: the autopilot's own position control; both: side by side",
    )
    p.add_argument(
        "--out",
        required=True,
        metavar="RESULTS.jsonl|.csv|.parquet",
        help="the rows, one per flight, appended as each ends (.parquet: a folder of parts)",
    )
    p.add_argument("--logs", metavar="DIR", help="keep the flight logs here (default: beside --out)")
    p.add_argument("--plot", metavar="DIR", help="draw the agreement and the RMS ratios into DIR")
    p.add_argument("--json", action="store_true", help="the summary as one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def _validated(args) -> tuple:
    """(stack, binary, setpoint modes, box, wind) from the flags, one clear line for a bad one."""
    from ..scale.campaign import DEFAULT_BOX_M
    from ..scale.sitl import STACKS

    stack, _, binary = args.sitl.partition(":")
    if stack not in STACKS:
        raise InputError(f"--sitl: expected ardupilot:BIN, px4:BIN or builtin, got {args.sitl!r}")
    if stack != "builtin" and not (binary and os.path.isfile(binary) and os.access(binary, os.X_OK)):
        raise InputError(f"--sitl: {binary or '(no path)'!r} is not an executable {stack} SITL binary")
    if not 1 <= args.instances <= 16:
        raise InputError(f"--instances: must be within 1..16, got {args.instances}")
    if not 0 <= args.instance_base <= 200:
        raise InputError(f"--instance-base: must be within 0..200, got {args.instance_base}")
    if not (0 < args.speedup <= 20 and math.isfinite(args.speedup)):
        raise InputError(f"--speedup: must be within (0, 20], got {args.speedup:g}")
    modes = args.setpoints.split(",")
    if not modes or any(m not in ("attitude", "position") for m in modes) or len(set(modes)) != len(modes):
        raise InputError(f"--setpoints: attitude, position or attitude,position, got {args.setpoints!r}")
    if bool(args.random) == bool(args.missions):
        raise InputError("campaign: give mission files or --random N (one of them)")
    if args.random is not None and not 1 <= args.random <= 10000:
        raise InputError(f"--random: must be within 1..10000, got {args.random}")
    if args.seed < 0:
        raise InputError(f"--seed: must be >= 0, got {args.seed}")
    box = DEFAULT_BOX_M
    if args.box:
        box = parse_floats(args.box, "--box", (3,))
        if any(v <= 0 for v in box) or box[2] < 2.0:
            raise InputError(f"--box: X, Y > 0 and Z >= 2 m, got {args.box!r}")
    wind = None
    if args.wind:
        if stack == "px4":
            raise InputError(
                "--wind: PX4 SIH has no wind of its own (ArduPilot's SITL and the built-in vehicle do)"
            )
        wind = parse_floats(args.wind, "--wind", (1, 2))
        if any(v < 0 for v in wind) or wind[0] > 30:
            raise InputError(f"--wind: SPEED within 0..30 m/s and TURB >= 0, got {args.wind!r}")
    if args.vehicle:
        from ..mission.toml_file import load_vehicle_file

        load_vehicle_file(args.vehicle)  # one clear line now, not per flight
    if args.scheduler:
        from ..scale.sweep import check_scheduler

        check_scheduler(args.scheduler)
    rel = None
    if args.eps_relative:
        if not args.random:
            raise InputError("--eps-relative: only with --random (a mission file states its own eps_s)")
        rel = parse_floats(args.eps_relative, "--eps-relative", (2,))
        if not 0 < rel[0] <= rel[1] <= 100:
            raise InputError(f"--eps-relative: 0 < LO <= HI <= 100, got {args.eps_relative!r}")
    return stack, binary, modes, box, wind, rel, _fault(args, stack, modes, wind)


def _fault(args, stack: str, modes: list[str], wind) -> dict | None:
    """``--fault`` and ``--station`` as the flights' fault, or None; one clear line for a bad one."""
    from ..scale.faults import UNSUPPORTED, parse_fault

    if args.fault is None:
        if args.station:
            raise InputError("--station: only with --fault (the station stands beside a fault flight)")
        return None
    try:
        kind, segment = parse_fault(args.fault)
    except ValueError as exc:
        raise InputError(f"--fault: {exc}") from None
    if stack == "builtin":
        raise InputError("--fault: needs a real SITL (ardupilot:BIN or px4:BIN), watched on its second link")
    if kind in UNSUPPORTED.get(stack, ()):
        raise InputError(f"--fault: {stack} cannot inject {kind}")
    if modes != ["attitude"]:
        raise InputError("--fault: flies the regulator only (--setpoints attitude)")
    if wind is not None:
        raise InputError("--fault: flies in calm air (the wind fault brings its own)")
    if args.plot:
        raise InputError("--plot: not drawn for a fault campaign (docs/safety.md tabulates its rows)")
    return {"kind": kind, "segment": segment, "station": bool(args.station)}


def _plan(args) -> tuple[list[dict], dict]:
    """(jobs, what every flight shares), everything validated before any SITL starts."""
    stack, binary, modes, box, wind, rel, fault = _validated(args)
    vehicle_toml = open(args.vehicle).read() if args.vehicle else None
    jobs = []
    for name, text, eps, i in _missions(args, box, rel):
        params = _wind_params(args.seed, i, wind) if wind is not None else {}
        for mode in modes:
            jobs.append({"mission": name, "mission_toml": text, "eps": eps, "setpoints": mode,
                         "params": params, "seed": args.seed if args.random else None})  # fmt: skip
    from ..log.provenance import commit, version
    from ..scale.flights import sha256_file

    if fault is not None:
        _check_segment(jobs, fault["segment"])
    cfg = {
        "fault": fault,
        "stack": stack,
        "binary": os.path.abspath(binary) if binary else None,
        "speedup": args.speedup,
        "instance_base": args.instance_base,
        "vehicle_toml": vehicle_toml,
        # PX4 SIH refuses a second arming after a landing, the built-in vehicle answers its
        # first peer only: a fresh instance per flight on both
        "reuse": stack == "ardupilot" and fault is None,
        "version": version(),
        "commit": commit(),
        "vehicle_sha256": sha256_file(args.vehicle),
        "sitl_sha256": sha256_file(binary) if binary else None,
    }
    return jobs, cfg


def _check_segment(jobs: list[dict], segment: int) -> None:
    """Every mission has the fault's segment."""
    import tomllib

    from ..mission.toml_file import mission_from_dict

    for j in jobs:
        n = mission_from_dict(tomllib.loads(j["mission_toml"]), j["mission"]).n_segments
        if segment > n:
            raise InputError(f"--fault: {j['mission']} has {n} segments, no segment {segment}")


def _missions(args, box, rel) -> list[tuple[str, str, float, int]]:
    """(name, the mission file's text, eps_s, index) of every mission to fly."""
    from ..mission.toml_file import load_mission, mission_from_dict, mission_to_toml
    from ..scale.campaign import draw_mission

    out = []
    if not args.random:
        for i, m in enumerate(args.missions):
            mm = load_mission(m)  # validated now
            with open(m) as fh:
                out.append((os.path.splitext(os.path.basename(m))[0], fh.read(), mm.permissible_error_m, i))
        return out
    for i in range(args.random):
        rm = draw_mission(args.seed, i, box)
        mission = mission_from_dict(rm.as_dict(), rm.name)
        if rel is not None:
            mission, rm = _eps_about_minimum(mission, rm, args, rel, i)
        text = mission_to_toml(mission, [f"a random mission of campaign --seed {args.seed}"])
        out.append((rm.name, text, rm.permissible_error_m, i))
    return out


def _eps_about_minimum(mission, rm, args, rel, i):
    """The mission with ε_s drawn as LO..HI times its own stated minimum — what ``check`` and
    fly's gate state from the ground under the first waypoint, with the campaign's vehicle file
    — from the generator of (seed, index, 0xE5)."""
    import dataclasses

    import numpy as np

    from ..mission.toml_file import load_vehicle_file
    from ..theory.design import flight_design
    from ..verdict.retime import from_ground, ground_under_first_waypoint

    if args.vehicle:
        mission = dataclasses.replace(mission, vehicle=load_vehicle_file(args.vehicle))
    # the design fly's gate checks (fly.session.Flight): the attitude plant, the mission's gain
    d = flight_design(mission.vehicle, mission.design.gain, mission.design.poles)
    *_, report = from_ground(mission, d, ground_under_first_waypoint(mission))
    minimum = float(report.min_permissible_error_m)
    if not (math.isfinite(minimum) and minimum > 0):
        return mission, rm
    f = np.random.default_rng([int(args.seed), int(i), 0xE5]).uniform(*rel)
    eps = float(np.round(minimum * f, 4))
    return dataclasses.replace(mission, permissible_error_m=eps), dataclasses.replace(
        rm, permissible_error_m=eps
    )


def _wind_params(seed: int, i: int, wind) -> dict:
    """Flight ``i``'s wind: 0..SPEED m/s from a random direction (ArduPilot's SIM_WIND_*; the
    built-in vehicle flies the same as forces), with turbulence TURB when given."""
    import numpy as np

    rng = np.random.default_rng([int(seed), int(i), 0x57])
    params = {
        "SIM_WIND_SPD": float(np.round(rng.uniform(0.0, wind[0]), 2)),
        "SIM_WIND_DIR": float(np.round(rng.uniform(0, 360), 1)),
        "SIM_WIND_T_ALT": 1,
    }
    if len(wind) > 1:
        params["SIM_WIND_TURB"] = wind[1]
    return params


def run(args) -> int:
    from ..report import json_text
    from ..scale import engine
    from ..scale import faults
    from ..scale.campaign import summarise

    out = engine.RowsFile(args.out, faults.COLUMNS if args.fault else engine.COLUMNS)
    if out.kind == ".parquet":
        check_output_dir(args.out, "--out")
    else:
        check_output_file(args.out, "--out")
    if args.plot:
        check_output_dir(args.plot, "--plot")
    jobs, cfg = _plan(args)
    have = out.read()
    if have and not args.resume:
        raise InputError(
            f"--out {args.out}: already holds {len(have)} rows (--resume flies the rest; or another file)"
        )
    done = {(r["mission"], r["setpoints"]) for r in have}
    todo = [j for j in jobs if (j["mission"], j["setpoints"]) not in done]
    logs = _logs_dir(args)
    k = max(1, min(args.instances, len(todo)))
    if not args.json:
        skipped = f", {len(jobs) - len(todo)} already in {args.out}" if have else ""
        print(
            f"campaign: {len(todo)} flights on {k} {cfg['stack']} slot(s){skipped}",
            file=sys.stderr,
            flush=True,
        )

    def on_result(res):
        if res.get("log_bytes"):
            path = os.path.join(logs, res["log_name"])
            with open(path, "wb") as fh:
                fh.write(res["log_bytes"])
            res["row"]["log"] = path
        out.append(res["row"])

    t0 = time.monotonic()
    engine_name, slots = ("local", k)
    if todo:
        engine_name, slots = engine.run(
            todo, cfg, args.scheduler, k, on_result, progress=not (args.quiet or args.json)
        )
    elapsed = time.monotonic() - t0
    order = {(j["mission"], j["setpoints"]): n for n, j in enumerate(jobs)}
    rows = sorted(out.read(), key=lambda r: order.get((r["mission"], r["setpoints"]), len(order)))
    summary = (faults.summarise if cfg["fault"] else summarise)(rows, elapsed, engine_name, slots)
    summary["flown_now"] = len(todo)
    summary["flights_per_min"] = len(todo) / (elapsed / 60.0) if todo and elapsed > 0 else None
    if args.plot:
        from ..plots import campaign_figure

        campaign_figure(summary, args.plot)
    if args.json:
        print(json_text(summary))
    else:
        print((format_fault_summary if cfg["fault"] else format_summary)(summary, args.out))
    return 0


def _logs_dir(args) -> str:
    out_dir = os.path.dirname(os.path.abspath(args.out))
    stem = os.path.splitext(os.path.basename(args.out.rstrip("/")))[0]
    logs = os.path.abspath(args.logs or os.path.join(out_dir, stem + "_logs"))
    os.makedirs(logs, exist_ok=True)
    return logs


def format_summary(s: dict, out: str) -> str:
    lines = [
        f"{'mission':24s} {'setpoints':9s} {'verdict':10s} {'done':5s} {'score':12s} {'max wp err':>10s} {'rms':>8s}  reason"
    ]
    for r in s["flights"]:
        mw = r["max_waypoint_error_m"]
        rms = r["rms_error_after_dwell_m"]
        lines.append(
            f"{r['mission']:24s} {r['setpoints']:9s} {str(r['verdict']):10s} {str(r['completed']):5s} {r['score'][:12]:12s} "
            f"{(f'{mw:.4f}' if mw is not None else '-'):>10s} {(f'{rms:.4f}' if rms is not None else '-'):>8s}  {r['reason']}"
        )
    counts = ", ".join(f"{n} {k}" for k, n in s["scores"].items())
    lines.append(f"{s['flown']} flights, {s['completed']} completed; scored: {counts or 'none'}")
    if s["agreement_rate"] is not None:
        lo, hi = s["wilson95"]
        lines.append(
            f"the verdict held in {s['agreed']}/{s['judged']} flights ({s['agreement_rate']:.0%}, Wilson 95 % [{lo:.2f}, {hi:.2f}])"
        )
    if s["rms_ratio_median"] is not None:
        lines.append(
            f"regulator / autopilot RMS after the first dwell: median {s['rms_ratio_median']:.3f} over {len(s['rms_ratios'])} missions"
        )
    rate = f"{s['flights_per_min']:.2f} flights/min" if s["flights_per_min"] else "none flown now"
    lines.append(
        f"{s['flown_now']} flights flown now in {s['elapsed_s'] / 60:.1f} min ({rate}, {s['engine']}, "
        f"{s['workers']} SITL slots); rows: {out}"
    )
    return "\n".join(lines)


def format_fault_summary(s: dict, out: str) -> str:
    """A fault campaign's rows and, per stack and fault, the worst and median of each figure."""
    lines = [
        f"{'mission':20s} {'fault':9s} {'safe mode':12s} {'after s':>7s} {'drift m':>7s} {'touch m/s':>9s}  final       limits"
    ]
    for r in s["flights"]:
        t, d, v = r["time_to_safe_mode_s"], r["drift_truth_m"], r["touchdown_m_s"]
        final = "disarmed" if r["final_armed"] is False else f"armed {r['final_mode']}"
        lines.append(
            f"{r['mission']:20s} {r['fault']:9s} {str(r['safe_mode']):12s} {('-' if t is None else f'{t:.2f}'):>7s} "
            f"{('-' if d is None else f'{d:.2f}'):>7s} {('-' if v is None else f'{v:.2f}'):>9s}  {final:11s} "
            + (
                "kept"
                if r["within_limits"]
                else "; ".join(r["outside"]) + (f" ({r['reason']})" if r["reason"] else "")
            )
        )
    lim = s["limits"]
    for g in s["groups"]:

        def w(key, unit):
            v = g[key]
            return "-" if v is None else f"median {v['median']:.2f} / worst {v['worst']:.2f} {unit}"

        beside = " beside a station" if g["station"] else ""
        lines.append(
            f"{g['stack']} {g['fault']}{beside}: {g['within_limits']}/{g['flights']} within the limits; "
            f"safe mode {w('time_to_safe_mode_s', 's')}; drift {w('drift_truth_m', 'm')}; "
            f"touch-down {w('touchdown_m_s', 'm/s')}; disarmed {g['disarmed']}/{g['flights']}"
        )
    lines.append(
        f"limits: safe mode within {lim['safe_mode_s']:g} s, drift in the truth < {lim['drift_m']:g} m "
        f"(wind excepted), touch-down < {lim['touchdown_m_s']:g} m/s, disarmed at the end"
    )
    rate = f"{s['flights_per_min']:.2f} flights/min" if s.get("flights_per_min") else "none flown now"
    lines.append(
        f"{s['flown']} flights in {s['elapsed_s'] / 60:.1f} min ({rate}, {s['workers']} SITL slots); rows: {out}"
    )
    return "\n".join(lines)
