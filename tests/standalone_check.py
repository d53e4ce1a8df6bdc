"""Does the stand-alone ``check`` — the question a pilot asks before take-off, from the ground
under the first waypoint with the vehicle file's floors — agree with how a campaign's flights
went?  Each row's random mission is drawn again from its seed and index (the campaign's
generator, the default box) with the ε_s it was flown at, checked as ``check --vehicle FILE``
asks, and its verdict set against the flight's outcome (``met_eps``: every waypoint within ε_s,
every segment settled in its time):

    python tests/standalone_check.py docs/campaign/arducopter_calm_60_eps_about_minimum.json \\
        --vehicle missions/vehicles/arducopter_sitl.toml \\
        --out docs/campaign/arducopter_calm_60_eps_about_minimum.standalone.json

The stand-alone check cannot know the flight's own air (fly measures it in its survey hover): in
calm air the two questions are the same but for the hover's measured start.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
sys.path.insert(0, os.path.join(ROOT, "tests"))


def standalone(summary: dict, vehicle_path: str) -> dict:
    from gcs_regulator.log.provenance import commit
    from gcs_regulator.mission.toml_file import load_vehicle_file, mission_from_dict
    from gcs_regulator.scale.campaign import draw_mission
    from gcs_regulator.theory.design import flight_design
    from gcs_regulator.verdict.retime import from_ground, ground_under_first_waypoint
    from gcs_regulator.verdict.robustness import wilson95

    vehicle = load_vehicle_file(os.path.join(ROOT, vehicle_path))
    out = []
    for row in summary["flights"]:
        if row.get("met_eps") is None:
            continue  # the flight did not say whether ε_s was met
        seed, index = row["seed"], int(row["mission"].rsplit("-", 1)[1])
        rm = draw_mission(seed, index)
        m = mission_from_dict(rm.as_dict(), rm.name)
        m = dataclasses.replace(m, vehicle=vehicle, permissible_error_m=row["permissible_error_m"])
        d = flight_design(m.vehicle, m.design.gain, m.design.poles)
        *_, rep = from_ground(m, d, ground_under_first_waypoint(m))
        out.append(
            {
                "mission": row["mission"],
                "permissible_error_m": row["permissible_error_m"],
                "verdict": "FEASIBLE" if rep.feasible else "INFEASIBLE",
                "p_meet": rep.p_meet,
                "min_permissible_error_m": rep.min_permissible_error_m,
                "flown_verdict": row["verdict"],
                "met_eps": row["met_eps"],
                "agrees": rep.feasible == bool(row["met_eps"]),
            }
        )
    from verdict_fingerprint import fingerprint

    k = sum(r["agrees"] for r in out)
    lo, hi = wilson95(k, len(out))
    return {
        "command": "python tests/standalone_check.py SUMMARY --vehicle " + vehicle_path,
        "commit": commit(),
        "verdict_fingerprint": fingerprint(),
        "vehicle": vehicle_path,
        "agreed": k,
        "judged": len(out),
        "wilson95": [lo, hi],
        "same_verdict_as_flown": sum(r["verdict"] == r["flown_verdict"] for r in out),
        "rows": out,
    }


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("summary", help="a campaign's summary (campaign --json, rows included)")
    ap.add_argument("--vehicle", required=True, help="the vehicle file the campaign flew with")
    ap.add_argument("--out", help="write the result there (JSON)")
    args = ap.parse_args()
    with open(args.summary) as fh:
        result = standalone(json.load(fh), args.vehicle)
    text = json.dumps(result, indent=1) + "\n"
    if args.out:
        with open(args.out, "w") as fh:
            fh.write(text)
    print(
        f"stand-alone check agrees with the flights: {result['agreed']} / {result['judged']} "
        f"(Wilson 95 % [{result['wilson95'][0]:.2f}, {result['wilson95'][1]:.2f}]); "
        f"the same verdict as the flight's gate: {result['same_verdict_as_flown']} / {result['judged']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
