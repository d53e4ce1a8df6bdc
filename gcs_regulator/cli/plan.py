"""``gcs-regulator plan``: retime a mission to the fastest feasible timing (exit 0 feasible, 1 not)."""

from __future__ import annotations

import dataclasses

from ..errors import InputError
from ..mission_file import mission_to_toml
from ..report import format_plan, json_text, plan_comments
from ..retime import retime
from ..validate import check_output_file
from .common import add_design_args, add_mission_args, load_mission_args, mission_design, parse_start


def add_parser(sub) -> None:
    p = sub.add_parser("plan", help="retime a mission to the fastest feasible timing (optionally with a lead-in from the start state)")
    add_mission_args(p, "start state x,y,z[,yaw] (model frame) or 12 states; default: the mission's")
    p.add_argument("--lead-in", action="store_true", help="prepend a segment from the start state to the first waypoint")
    p.add_argument("--margin", type=float, default=0.10, help="dwell-time margin (default 0.10 = 10 %%)")
    p.add_argument("-o", "--output", metavar="OUT.toml", help="write the retimed mission file")
    add_design_args(p, defaults=False)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args) -> int:
    mission = load_mission_args(args)
    if args.output:
        check_output_file(args.output, "--output")  # before the seconds of work, not after
    if not (0.0 <= args.margin < 10.0):
        raise InputError(f"--margin: must be in [0, 10), got {args.margin:g}")
    start = parse_start(args.start) if args.start else mission.start_or_first_waypoint()
    r = retime(mission, mission_design(mission, args), start, margin=args.margin, lead_in=args.lead_in, rate_hz=50.0)
    if r.feasible and args.output:
        m = dataclasses.replace(r.mission, start_state=start)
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
