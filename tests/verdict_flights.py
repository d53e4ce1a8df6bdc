"""Does the verdict hold in gusts and estimate noise?  Fly a mission many times on the built-in
vehicle with turbulence (``sim --turbulence``) and a noisy estimate (``--noise``,
``--velocity-noise``), at the ε_s the check certifies for a vehicle file that states those
bounds, and count how often ``replay`` agrees with the verdict.

    python tests/verdict_flights.py missions/square.toml --seeds 20 --turbulence-n 0.05 \\
        --position-noise-m 0.002 --velocity-noise-m-s 0.01 --out docs/verdict/square.json

It also checks that an ε_s below the stated minimum is refused with that minimum.  Every flight
runs ``gcs-regulator fly … --sim`` on loopback (the built-in vehicle as a child process); a
flight that fails is a row with its reason, never a lost run.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
import tomllib

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def cli(*args: str, timeout: float = 600.0) -> tuple[int, dict | None, str]:
    """(exit code, the --json object or None, stderr) of one ``gcs-regulator`` command."""
    p = subprocess.run(
        [sys.executable, "-m", "gcs_regulator.cli", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=ROOT,
    )
    try:
        out = json.loads(p.stdout) if p.stdout.strip() else None
    except json.JSONDecodeError:
        out = None
    return p.returncode, out, p.stderr


def vehicle_file(folder: str, position_noise_m: float, velocity_noise_m_s: float, gust_m_s2: float) -> str:
    path = os.path.join(folder, "vehicle.toml")
    with open(path, "w") as fh:
        fh.write(
            "# the bounds the built-in vehicle's faults keep to (tests/verdict_flights.py)\n[vehicle]\n"
            f"position_noise_m = [{position_noise_m}, {position_noise_m}, {position_noise_m}]\n"
            f"velocity_noise_m_s = [{velocity_noise_m_s}, {velocity_noise_m_s}, {velocity_noise_m_s}]\n"
            f"gust_m_s2 = [{gust_m_s2}, {gust_m_s2}, {gust_m_s2}]\n"
        )
    return path


def with_eps(mission: str, folder: str, eps_m: float) -> str:
    """A copy of the mission with ε_s = ``eps_m`` (the only key changed)."""
    with open(mission, "rb") as fh:
        data = tomllib.load(fh)
    text = open(mission).read()
    old = data["mission"]["permissible_error_m"]
    lines = [
        (f"permissible_error_m = {eps_m!r}" if ln.strip().startswith("permissible_error_m") else ln)
        for ln in text.splitlines()
    ]
    path = os.path.join(folder, f"eps_{eps_m:g}_" + os.path.basename(mission))
    with open(path, "w") as fh:
        fh.write(
            f"# {os.path.basename(mission)} with permissible_error_m {old} -> {eps_m}\n"
            + "\n".join(lines)
            + "\n"
        )
    return path


def campaign(args) -> dict:
    folder = tempfile.mkdtemp(prefix="verdict-")
    gust = args.turbulence_n / 1.0  # N on the model's 1 kg: m/s²
    veh = vehicle_file(folder, args.position_noise_m, args.velocity_noise_m_s, gust)
    code, chk, err = cli("check", args.mission, "--vehicle", veh, "--json")
    if chk is None:
        raise SystemExit(f"check failed: {err.strip()}")
    minimum = chk["min_permissible_error_m"]
    eps = math.ceil(minimum * 1.1 * 1000.0) / 1000.0
    below = with_eps(args.mission, folder, round(minimum * 0.8, 6))
    code_below, chk_below, _ = cli("check", below, "--vehicle", veh, "--json")
    refused = code_below == 1 and chk_below is not None and not chk_below["feasible"]
    mission = with_eps(args.mission, folder, eps)
    rows = []
    t0 = time.monotonic()
    for seed in range(args.seeds):
        log = os.path.join(folder, f"seed{seed}.mcap")
        sim_args = (
            f"--turbulence {args.turbulence_n},{args.turbulence_n},{args.turbulence_n} "
            f"--noise {args.position_noise_m} --velocity-noise {args.velocity_noise_m_s} --seed {seed}"
        )
        code, fl, err = cli(
            "fly",
            mission,
            "--sim",
            "--sim-speed",
            str(args.sim_speed),
            "--vehicle",
            veh,
            "--log",
            log,
            "--quiet",
            "--json",
            f"--sim-args={sim_args}",
        )
        row = {"seed": seed, "completed": bool(fl and fl.get("completed"))}
        if fl is None:
            row["reason"] = err.strip().splitlines()[-1] if err.strip() else f"exit {code}"
        else:
            row["waypoint_errors_m"] = fl.get("waypoint_errors_m")
            row["check_feasible"] = fl.get("check_feasible")
            _, rp, err = cli("replay", log, "--json")
            row["agrees"] = bool(rp and rp.get("agrees"))
            row["flags"] = rp.get("flags") if rp else [err.strip()]
            row["prediction_error_s"] = [s.get("prediction_error_s") for s in rp["segments"]] if rp else None
        rows.append(row)
        print(
            f"seed {seed}: completed {row['completed']}, agrees {row.get('agrees')}, "
            f"waypoints {[round(e, 4) for e in row.get('waypoint_errors_m') or []]}",
            file=sys.stderr,
            flush=True,
        )
    agree = sum(1 for r in rows if r.get("agrees"))
    return {
        "mission": os.path.relpath(args.mission, ROOT),
        "command": " ".join(sys.argv),
        "turbulence_n": args.turbulence_n,
        "position_noise_m": args.position_noise_m,
        "velocity_noise_m_s": args.velocity_noise_m_s,
        "min_permissible_error_m": minimum,
        "eps_flown_m": eps,
        "refused_below_minimum": refused,
        "flights": rows,
        "agree": agree,
        "of": len(rows),
        "max_waypoint_error_m": max(
            (max(r["waypoint_errors_m"]) for r in rows if r.get("waypoint_errors_m")), default=None
        ),
        "minutes": (time.monotonic() - t0) / 60.0,
    }


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("mission")
    p.add_argument("--seeds", type=int, default=20)
    p.add_argument("--turbulence-n", type=float, default=0.05)
    p.add_argument("--position-noise-m", type=float, default=0.002)
    p.add_argument("--velocity-noise-m-s", type=float, default=0.01)
    p.add_argument("--sim-speed", type=float, default=4.0)
    p.add_argument("--out", help="write the result as JSON here")
    args = p.parse_args(argv)
    res = campaign(args)
    text = json.dumps(res, indent=1)
    if args.out:
        os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
        with open(args.out, "w") as fh:
            fh.write(text + "\n")
    print(
        f"{res['mission']}: minimum eps_s {res['min_permissible_error_m']:.4f} m (below it refused: "
        f"{res['refused_below_minimum']}); flown at {res['eps_flown_m']:g} m: replay agrees {res['agree']}/{res['of']}, "
        f"largest waypoint error {res['max_waypoint_error_m']}"
    )
    return 0 if res["agree"] == res["of"] and res["refused_below_minimum"] else 1


if __name__ == "__main__":
    sys.exit(main())
