"""``gcs-regulator plan``: retime a mission to the fastest feasible timing (exit 0 feasible, 1 not)."""

from __future__ import annotations

import dataclasses

from ..errors import InputError
from ..validate import check_output_file
from .common import add_design_args, add_mission_args, load_mission_args, mission_design, parse_start


def add_parser(sub) -> None:
    p = sub.add_parser(
        "plan",
        help="retime a mission to the fastest feasible timing (optionally with a lead-in from the start state)",
    )
    add_mission_args(p, "start state x,y,z[,yaw] (model frame) or 12 states; default: the mission's")
    p.add_argument(
        "--lead-in", action="store_true", help="prepend a segment from the start state to the first waypoint"
    )
    p.add_argument("--margin", type=float, default=0.10, help="dwell-time margin (default 0.10 = 10 %%)")
    p.add_argument(
        "-o",
        "--output",
        metavar="OUT.toml|OUT.plan|OUT.waypoints",
        help="write the retimed mission: a mission file, or (for a .plan mission) a QGroundControl plan keeping every item",
    )
    add_design_args(p, defaults=False)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..mission.toml_file import mission_to_toml
    from ..mission.qgc_plan import write_plan
    from ..report import format_plan, json_text, plan_comments
    from ..verdict.retime import retime

    mission = load_mission_args(args)
    as_plan = bool(args.output) and args.output.lower().endswith((".plan", ".waypoints"))
    if args.output:
        check_output_file(args.output, "--output")  # before the seconds of work, not after
    if as_plan and (mission.geo is None or mission.geo.kind != "qgc-plan"):
        raise InputError(
            f"--output {args.output}: a .plan is written only for a mission read from a .plan (write a .toml)"
        )
    if as_plan and args.lead_in:
        raise InputError(
            f"--output {args.output}: --lead-in adds a waypoint no item of the plan holds; write a .toml"
        )
    if not (0.0 <= args.margin < 10.0):
        raise InputError(f"--margin: must be in [0, 10), got {args.margin:g}")
    start = parse_start(args.start) if args.start else mission.start_or_first_waypoint()
    r = retime(
        mission, mission_design(mission, args), start, margin=args.margin, lead_in=args.lead_in, rate_hz=50.0
    )
    if r.feasible and args.output:
        m = dataclasses.replace(r.mission, start_state=start)
        if as_plan:
            write_plan(m, args.output)
        else:
            with open(args.output, "w") as fh:
                fh.write(mission_to_toml(m, plan_comments(r, args.mission, args.margin)))
    if args.json:
        out = r.to_json()
        out["output"] = args.output if r.feasible else None
        print(json_text(out))
    else:
        print(format_plan(r, args.mission))
        if r.feasible and args.output:
            print(f"written: {args.output}")
    return 0 if r.feasible else 1
