"""``gcs-regulator check``: the pre-flight dwell-time check (exit 0 feasible, 1 infeasible)."""

from __future__ import annotations

import dataclasses

from ..errors import InputError
from ..validate import check_output_file
from ..validate import parse_floats
from .common import (
    add_design_args,
    add_disturbance_args,
    add_from_vehicle_args,
    add_flown_args,
    add_mission_args,
    flown_kwargs,
    load_mission_args,
    mission_design,
    parse_start,
)


def add_parser(sub) -> None:
    p = sub.add_parser(
        "check", help="pre-flight dwell-time check of a mission (exit 0 feasible, 1 infeasible, 2 bad input)"
    )
    add_mission_args(p, "start state x,y,z[,yaw] in the model frame (NWU, m, rad), or all 12 states")
    add_from_vehicle_args(p, connect=True)
    add_design_args(p, defaults=False)
    add_disturbance_args(p, "check", box=True)
    add_flown_args(p)
    p.add_argument(
        "--autopilot",
        choices=("builtin", "ardupilot", "px4"),
        default="builtin",
        help="the stack the vehicle runs: without --vehicle (nothing identified) the verdict assumes its SITL's calm-air "
        "estimate noise and gusts (docs/verdict.md) and says so",
    )
    p.add_argument(
        "--at-first-waypoint",
        action="store_true",
        help="check the mission from its own start (its start state, else its first waypoint) instead of fly's question: "
        "from the ground under the first waypoint, through the take-off and the lead-in from its hover",
    )
    p.add_argument(
        "--nonlinear",
        action="store_true",
        help="run the nonlinear simulation with the limits applied (sample-and-hold at the loop rate, as fly) even where "
        "the linear prediction stays within the vehicle's limits (where it leaves them, the check runs it anyway)",
    )
    p.add_argument(
        "--linear-only",
        action="store_true",
        help="never run the nonlinear confirmation: a prediction beyond the limits is INFEASIBLE",
    )
    p.add_argument(
        "--sweep",
        type=int,
        metavar="N",
        help="add the success probability of N robustness samples (see `sweep`, default spec)",
    )
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--plot", metavar="PNG", help="write the path and the predicted error norm to a PNG")
    p.set_defaults(func=run)


def run(args) -> int:
    from ..report import format_check, json_text
    from ..verdict.retime import confirm_nonlinear

    if args.plot:
        if not args.plot.lower().endswith((".png", ".svg", ".pdf")):
            raise InputError(f"--plot: a .png, .svg or .pdf file, got {args.plot!r}")
        check_output_file(args.plot, "--plot")  # before the work, not after
    mission = load_mission_args(args)
    if not args.vehicle:
        mission = mission.assuming_unidentified(args.autopilot)
    start = parse_start(args.start) if args.start else None
    if getattr(args, "connect", None) and not args.from_vehicle:
        if start is not None:
            raise InputError(
                "--start and --connect: choose one (--connect starts from the vehicle's own state)"
            )
        start = state_from_vehicle(args.connect, getattr(args, "signing_key", None))
        mission = mission.in_vehicle_frame()  # as fly flies it: the vehicle's local frame
    box = None
    if args.disturbance:
        box = parse_floats(args.disturbance, "--disturbance", (3,))
        if any(v < 0 for v in box):
            raise InputError(f"--disturbance: bounds must be >= 0, got {args.disturbance!r}")
    if args.nonlinear and args.linear_only:
        raise InputError("--nonlinear and --linear-only: choose one")
    d = mission_design(mission, args)
    kw = dict(disturbance_m_s2=box, disturbance_model=not args.no_disturbance_model, **flown_kwargs(args))
    report, question = _the_question(args, mission, d, start, kw)
    if args.vehicle:
        report = dataclasses.replace(report, vehicle_source=args.vehicle)
    if args.nonlinear or (not report.within_limits and not args.linear_only):
        report = confirm_nonlinear(report, rate_hz=args.rate)
    swept = None
    if args.sweep is not None:
        if not 1 <= args.sweep <= 1_000_000:
            raise InputError(f"--sweep: must be within 1..1000000, got {args.sweep}")
        from ..scale.sweep import run_sweep, sweep_job
        from .sweep import load_spec

        swept = run_sweep(
            sweep_job(mission, load_spec(None), args.no_disturbance_model, 0), args.sweep
        ).summary(worst=1)
    if args.plot:
        from ..plots import check_figure

        check_figure(report, args.plot)
    if args.json:
        out = report.to_json()
        out["question"] = (
            "from the ground"
            if question
            else ("from the start given" if start is not None else "at the first waypoint")
        )
        if swept is not None:
            out["sweep"] = swept
        print(json_text(out))
    else:
        if question:
            print(question)
        print(format_check(report))
        if swept is not None:
            lo, hi = swept["wilson95"]
            print(
                f"robustness sweep ({swept['samples']} samples, default spec): P(success) = {swept['p_success']:.3f} "
                f"(Wilson 95 % [{lo:.3f}, {hi:.3f}])"
            )
        if args.plot:
            print(f"plot: {args.plot}")
    return 0 if report.feasible else 1


#: how long ``check --connect`` waits for the vehicle's position and attitude (s)
STATE_TIMEOUT_S = 10.0


def state_from_vehicle(url: str, signing_key: str | None):
    """``check --connect URL``: the vehicle's own state (model frame, the 12 states) from one
    short connection — its LOCAL_POSITION_NED and ATTITUDE, asked for at 10 Hz — the start of
    the question fly's gate asks of it (on the ground: from the ground; in the air: from there).
    Today's air is not measured here: fly measures it in its survey hover."""
    from ..errors import LinkError, LinkTimeout
    from ..fly.state import vehicle_state
    from ..link.mavlink import mavlink
    from ..validate import check_url
    from .mission import connect_vehicle

    check_url(url, "--connect")
    try:
        link = connect_vehicle(url, signing_key)
    except (LinkError, LinkTimeout) as exc:
        raise LinkError(f"--connect: {exc}") from None
    try:
        for msg_id in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            try:
                link.set_message_interval(msg_id, 10.0)
            except (LinkError, LinkTimeout):
                pass  # a stack that refuses streams at its own rates: waited for below
        link.wait_for(("LOCAL_POSITION_NED", "ATTITUDE"), STATE_TIMEOUT_S)
        return vehicle_state(link)
    except LinkTimeout as exc:
        raise LinkTimeout(f"--connect {url}: {exc}") from None
    finally:
        link.close()


def on_the_ground(mission, start) -> bool:
    """A ``--start`` at rest on the ground — within 0.2 m of home's height, as fly tells a ground
    start (``fly.state.started_on_ground``), or of the mission's own ground: checked through the
    take-off."""
    import numpy as np

    x = np.asarray(start, float)
    z = float(x[4])
    return min(abs(z), abs(z - mission.ground_z_m)) < 0.2 and float(np.linalg.norm(x[[1, 3, 5]])) < 0.1


def _the_question(args, mission, d, start, kw) -> tuple:
    """(report, the question in words or None): fly's question from the ground by default (its
    gate calls the same function), else the mission from its own start or the start given."""
    from ..verdict.check import run_check
    from ..verdict.retime import from_ground, ground_under_first_waypoint

    if start is not None and args.at_first_waypoint:
        raise InputError("--start and --at-first-waypoint: choose one")
    if args.at_first_waypoint or not (start is None or on_the_ground(mission, start)):
        return run_check(mission, d, start, **kw), None
    ground = ground_under_first_waypoint(mission) if start is None else start
    rate = kw.pop("rate_hz") or 50.0
    dm = kw.pop("disturbance_model")
    takeoff, hover, _, lead_s, report = from_ground(
        mission, d, ground, disturbance_model=dm, rate_hz=rate, settled_s=args.survey_s or None, **kw
    )
    question = (
        f"from the ground at ({ground[0]:.2f}, {ground[2]:.2f}, {ground[4]:.2f}) m (NWU), as fly asks before arming: "
        f"take-off to {hover[4]:.2f} m in {takeoff.duration_s:.1f} s, a {args.survey_s:g} s survey hover, then a {lead_s:.2f} s lead-in to the first "
        "waypoint (segment 1 below); --at-first-waypoint checks the mission from its first waypoint"
    )
    return report, question
