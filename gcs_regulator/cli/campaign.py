"""``gcs-regulator campaign``: many flights on real SITLs (or the built-in vehicle standing in),
each from the ground, judged as ``replay`` judges one, the check scored against them.

Flights run in lanes: lane i owns SITL instance i (distinct ports) and flies its share of the
flights one after the other, reusing its booted instance where the stack allows a re-arm
(ArduCopter, the built-in vehicle; PX4 SIH gets a fresh one per flight).  Lanes run on local
threads (``--scheduler local:K``, the default with ``--instances K``) or as tasks on a Dask
cluster (``tcp://HOST:PORT``).  A failed SITL start or a crashed flight is a row with its
reason, never a lost campaign.
"""

from __future__ import annotations

import json
import math
import os
import subprocess
import sys
import time

from ..errors import InputError
from ..validate import check_output_dir, check_output_file, parse_floats

#: fly's own limit on one flight (s of wall time), beyond which it is a failed row
FLIGHT_TIMEOUT_S = 900.0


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
        "--scheduler", metavar="local:K|tcp://HOST:PORT", help="where the lanes run (default local:K)"
    )
    p.add_argument(
        "--wind",
        metavar="SPEED[,TURB]",
        help="ArduPilot: per flight a wind of 0..SPEED m/s from a random direction with turbulence TURB "
        "(SIM_WIND_SPD, SIM_WIND_DIR, SIM_WIND_TURB, SIM_WIND_T_ALT 1); PX4 SIH has none",
    )
    p.add_argument("--vehicle", metavar="FILE", help="the vehicle file every flight flies with")
    p.add_argument(
        "--setpoints",
        default="attitude",
        metavar="attitude[,position]",
        help="attitude: the regulator; position: the autopilot's own position control; both: side by side",
    )
    p.add_argument(
        "--out", required=True, metavar="RESULTS.csv|.parquet|.json", help="the rows, one per flight"
    )
    p.add_argument("--logs", metavar="DIR", help="keep the flight logs here (default: beside --out)")
    p.add_argument("--plot", metavar="DIR", help="draw the agreement and the RMS ratios into DIR")
    p.add_argument("--json", action="store_true", help="the summary as one JSON object on stdout")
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
    return stack, binary, modes, box, wind


def _plan(args) -> tuple[list[dict], dict]:
    """(jobs, the lanes' configuration), everything validated before any SITL starts."""
    from ..scale.campaign import draw_mission
    from ..mission.toml_file import mission_from_dict, mission_to_toml

    stack, binary, modes, box, wind = _validated(args)
    out_dir = os.path.dirname(os.path.abspath(args.out))
    logs = os.path.abspath(
        args.logs or os.path.join(out_dir, os.path.splitext(os.path.basename(args.out))[0] + "_logs")
    )
    os.makedirs(logs, exist_ok=True)
    missions = []
    if args.random:
        for i in range(args.random):
            rm = draw_mission(args.seed, i, box)
            path = os.path.join(logs, f"{rm.name}.toml")
            with open(path, "w") as fh:
                fh.write(
                    mission_to_toml(
                        mission_from_dict(rm.as_dict(), rm.name),
                        [f"a random mission of campaign --seed {args.seed}"],
                    )
                )
            missions.append((rm.name, path, rm.permissible_error_m, i))
    else:
        from ..mission.toml_file import load_mission

        for i, m in enumerate(args.missions):
            mm = load_mission(m)  # validated now
            missions.append(
                (os.path.splitext(os.path.basename(m))[0], os.path.abspath(m), mm.permissible_error_m, i)
            )
    jobs = []
    import numpy as np

    for name, path, eps, i in missions:
        params = {}
        if wind is not None and stack in ("ardupilot", "builtin"):
            rng = np.random.default_rng([int(args.seed), int(i), 0x57])
            spd = float(np.round(rng.uniform(0.0, wind[0]), 2))
            params = {
                "SIM_WIND_SPD": spd,
                "SIM_WIND_DIR": float(np.round(rng.uniform(0, 360), 1)),
                "SIM_WIND_T_ALT": 1,
            }
            if len(wind) > 1:
                params["SIM_WIND_TURB"] = wind[1]
        for mode in modes:
            jobs.append({"mission": name, "path": path, "eps": eps, "setpoints": mode, "params": params,
                         "log": os.path.join(logs, f"{name}_{mode}.mcap")})  # fmt: skip
    cfg = {
        "stack": stack,
        "binary": binary or None,
        "speedup": args.speedup,
        "instance_base": args.instance_base,
        "vehicle": os.path.abspath(args.vehicle) if args.vehicle else None,
        # PX4 SIH refuses a second arming after a landing; the built-in vehicle answers its first peer only
        "reuse": stack == "ardupilot",
    }
    return jobs, cfg


def fly_one(job: dict, inst, cfg: dict) -> tuple[dict | None, dict | None, str]:
    """One flight on a running instance: ``fly --json`` as a subprocess, then replay's analysis."""
    cmd = [
        sys.executable, "-m", "gcs_regulator.cli", "fly", job["path"], "--connect", inst.url,
        "--autopilot", inst.autopilot, "--set-params", "--force", "--quiet", "--json",
        "--log", job["log"], "--setpoints", job["setpoints"],
    ]  # fmt: skip
    if cfg["vehicle"]:
        cmd += ["--vehicle", cfg["vehicle"]]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=FLIGHT_TIMEOUT_S)
    except subprocess.TimeoutExpired:
        return None, None, f"fly did not finish in {FLIGHT_TIMEOUT_S:g} s"
    try:
        fl = json.loads(p.stdout)
    except json.JSONDecodeError:
        last = (p.stderr.strip().splitlines() or [f"exit {p.returncode}"])[-1]
        return None, None, f"fly failed: {last}"
    rp = None
    if os.path.exists(job["log"]):
        from .. import replay

        try:
            rp = replay.analyse(replay.load(job["log"]))
        except Exception as exc:  # a log too broken to read is a row's reason, not a lost campaign
            return fl, None, f"the log could not be analysed: {exc}"
    return fl, rp, ""


def run_lane(lane: int, jobs: list[dict], cfg: dict) -> list[dict]:
    """Lane ``lane``'s flights on its own SITL instance, in order; one row each."""
    from ..scale.campaign import flight_row
    from ..errors import LinkError
    from ..scale import sitl

    rows, inst, params = [], None, None
    for job in jobs:
        t0 = time.monotonic()
        fl = rp = None
        why = ""
        try:
            if inst is not None and (
                not cfg["reuse"] or job["params"] != params or inst.proc.poll() is not None
            ):
                inst.stop()
                inst = None
            if inst is None:
                inst = sitl.start(
                    cfg["stack"],
                    cfg["binary"],
                    cfg["instance_base"] + lane,
                    speedup=cfg["speedup"],
                    params=job["params"],
                )
                params = job["params"]
            fl, rp, why = fly_one(job, inst, cfg)
            if (
                not (fl and fl.get("completed")) and inst is not None
            ):  # a fresh instance after a failed flight
                inst.stop()
                inst = None
        except (LinkError, OSError) as exc:
            why = f"SITL start failed: {exc}"
            if inst is not None:
                inst.stop()
                inst = None
        rows.append(
            flight_row(
                job["mission"],
                cfg["stack"],
                job["setpoints"],
                job["eps"],
                fl,
                rp,
                why,
                job["log"],
                time.monotonic() - t0,
            )
        )
        print(
            f"campaign: lane {lane}: {job['mission']} ({job['setpoints']}): "
            + (
                f"completed, agrees {rows[-1]['agrees']}"
                if rows[-1]["completed"]
                else f"not completed ({rows[-1]['reason']})"
            ),
            file=sys.stderr,
            flush=True,
        )
    if inst is not None:
        inst.stop()
    return rows


def run_lanes(jobs: list[dict], cfg: dict, k: int, scheduler: str | None) -> tuple[list[dict], str, int]:
    """Every job, lane i taking missions i, i + k, … (both setpoints of a mission on one lane,
    one after the other); on threads or on Dask.  (rows, engine, workers)."""
    names = list(dict.fromkeys(j["mission"] for j in jobs))
    lane_of = {name: n % k for n, name in enumerate(names)}
    lanes = [[j for j in jobs if lane_of[j["mission"]] == i] for i in range(k)]
    if scheduler is None or scheduler.startswith("local:"):
        from concurrent.futures import ThreadPoolExecutor

        with ThreadPoolExecutor(max_workers=k) as pool:
            parts = list(pool.map(lambda i: run_lane(i, lanes[i], cfg), range(k)))
        return [r for part in parts for r in part], "local", k
    from dask.distributed import Client

    try:
        client = Client(scheduler, timeout="10s")
    except OSError as exc:
        raise InputError(f"--scheduler: cannot reach {scheduler}: {exc}") from None
    try:
        workers = len(client.scheduler_info()["workers"]) or 1
        futs = [client.submit(run_lane, i, lanes[i], cfg, pure=False) for i in range(k)]
        parts = client.gather(futs)
    finally:
        client.close()
    return [r for part in parts for r in part], "dask", workers


def run(args) -> int:
    from ..scale.campaign import summarise
    from ..report import json_text

    check_output_file(args.out, "--out")
    if not args.out.lower().endswith((".csv", ".parquet", ".json")):
        raise InputError(f"--out: a .csv, .parquet or .json file, got {args.out!r}")
    if args.plot:
        check_output_dir(args.plot, "--plot")
    jobs, cfg = _plan(args)
    k = min(args.instances, len(jobs))
    if not args.json:
        print(f"campaign: {len(jobs)} flights on {k} {cfg['stack']} instance(s)", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    rows, engine, workers = run_lanes(jobs, cfg, k, args.scheduler)
    order = {(j["mission"], j["setpoints"]): n for n, j in enumerate(jobs)}
    rows.sort(key=lambda r: order[(r["mission"], r["setpoints"])])
    summary = summarise(rows, time.monotonic() - t0, engine, workers)
    write_rows(rows, args.out)
    if args.plot:
        from ..plots import campaign_figure

        campaign_figure(summary, args.plot)
    if args.json:
        print(json_text(summary))
    else:
        print(format_summary(summary, args.out))
    return 0


def write_rows(rows: list[dict], path: str) -> None:
    """The rows as CSV (lists as JSON), Parquet (pandas) or JSON."""
    if path.lower().endswith(".json"):
        with open(path, "w") as fh:
            json.dump(rows, fh, indent=1)
        return
    flat = [{k: (json.dumps(v) if isinstance(v, (list, dict)) else v) for k, v in r.items()} for r in rows]
    if path.lower().endswith(".parquet"):
        try:
            import pandas as pd
        except ImportError:
            raise InputError(
                "--out: a .parquet file needs pandas and pyarrow (pip install pandas pyarrow)"
            ) from None
        pd.DataFrame(flat).to_parquet(path)
        return
    import csv

    from ..scale.campaign import COLUMNS

    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=list(COLUMNS))
        w.writeheader()
        w.writerows(flat)


def format_summary(s: dict, out: str) -> str:
    lines = [
        f"{'mission':24s} {'setpoints':9s} {'verdict':10s} {'done':5s} {'agrees':6s} {'max wp err':>10s} {'rms':>8s}  reason"
    ]
    for r in s["flights"]:
        mw = r["max_waypoint_error_m"]
        rms = r["rms_error_after_dwell_m"]
        lines.append(
            f"{r['mission']:24s} {r['setpoints']:9s} {str(r['verdict']):10s} {str(r['completed']):5s} {str(r['agrees']):6s} "
            f"{(f'{mw:.4f}' if mw is not None else '-'):>10s} {(f'{rms:.4f}' if rms is not None else '-'):>8s}  {r['reason']}"
        )
    if s["agreement_rate"] is not None:
        lo, hi = s["wilson95"]
        lines.append(
            f"the verdict held in {s['agreed']}/{s['judged']} flights ({s['agreement_rate']:.0%}, Wilson 95 % [{lo:.2f}, {hi:.2f}])"
        )
    if s["rms_ratio_median"] is not None:
        lines.append(
            f"regulator / autopilot RMS after the first dwell: median {s['rms_ratio_median']:.3f} over {len(s['rms_ratios'])} missions"
        )
    lines.append(
        f"{len(s['flights'])} flights in {s['elapsed_s'] / 60:.1f} min ({s['flights_per_min']:.2f} flights/min, {s['engine']}, "
        f"{s['workers']} workers); rows: {out}"
    )
    return "\n".join(lines)
