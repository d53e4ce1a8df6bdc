"""The pre-flight check's own cost, both answers (the probable one and the worst case), in process:
the question ``check`` asks by default (from the ground, through the survey hover and the lead-in
ladder) of a mission with a vehicle file that states its processes, fresh memo each run.

    python tests/benchmarks/bench_check.py [--mission missions/paper_example.toml] [--runs 9]

Figures: the median and the fastest run (ms), the lead-in ladder's checks, the probable answer's
share; kept in tests/benchmarks/results/check.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))


def _clear_memos() -> None:
    """Every memoised computation of the package forgotten: each run pays what a fresh process's
    check pays (its imports aside)."""
    for name, module in list(sys.modules.items()):
        if name.startswith("gcs_regulator."):
            for obj in vars(module).values():
                if callable(obj) and callable(getattr(obj, "cache_clear", None)):
                    obj.cache_clear()


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--mission", default="missions/paper_example.toml")
    ap.add_argument("--vehicle", default="missions/vehicles/arducopter_sitl.toml")
    ap.add_argument("--runs", type=int, default=9)
    args = ap.parse_args()
    from gcs_regulator.mission.toml_file import load_mission, load_vehicle_file
    from gcs_regulator.theory.design import flight_design
    from gcs_regulator.verdict import probable
    from gcs_regulator.verdict.retime import from_ground, ground_under_first_waypoint
    from results import keep

    mission = load_mission(str(ROOT / args.mission))
    mission = dataclasses.replace(mission, vehicle=load_vehicle_file(str(ROOT / args.vehicle)))
    spent = {"probable": 0.0, "calls": 0}
    inner = probable.probable_answer

    def timed(*a, **k):
        t = time.perf_counter()
        try:
            return inner(*a, **k)
        finally:
            spent["probable"] += time.perf_counter() - t
            spent["calls"] += 1

    times, shares = [], []
    for _ in range(args.runs):
        _clear_memos()
        spent.update(probable=0.0, calls=0)
        probable.probable_answer = timed
        t = time.perf_counter()
        d = flight_design(mission.vehicle, mission.design.gain, mission.design.poles)
        _, _, _, lead_s, rep = from_ground(mission, d, ground_under_first_waypoint(mission))
        times.append(time.perf_counter() - t)
        probable.probable_answer = inner
        shares.append(spent["probable"] / times[-1])
    figures = {
        "mission": args.mission,
        "vehicle": args.vehicle,
        "basis": rep.verdict_basis,
        "runs": args.runs,
        "median_ms": 1e3 * statistics.median(times),
        "fastest_ms": 1e3 * min(times),
        "probable_share": statistics.median(shares),
        "probable_answers_per_check": spent["calls"],
        "lead_in_s": lead_s,
    }
    print(
        f"check of {args.mission} with {args.vehicle} ({rep.verdict_basis}, both answers): median {figures['median_ms']:.0f} ms, "
        f"fastest {figures['fastest_ms']:.0f} ms over {args.runs} runs; the probable answer {figures['probable_share']:.0%} "
        f"of it ({spent['calls']} per check: the lead-in ladder's tries)"
    )
    keep("check", figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
