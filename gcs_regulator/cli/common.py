"""What several subcommands share: the design flags, the start state, the mission's design."""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading

from ..errors import InputError
from ..validate import check_url, parse_floats

# The parsers' helpers here are imported by every subcommand for --help: the numerical modules
# are imported inside the functions that run a command (`gcs-regulator --help` stays fast).


def parse_start(text: str):
    """``--start x,y,z[,yaw]`` (model frame) or all 12 states."""
    import numpy as np

    from ..mission.core import start_state_from

    v = parse_floats(text, "--start", (3, 4, 12))
    if len(v) == 12:
        return np.array(v)
    return start_state_from(v[:3], v[3] if len(v) == 4 else 0.0)


def add_design_args(p: argparse.ArgumentParser, defaults: bool) -> None:
    """``--plant``, ``--gain``, ``--poles`` (with defaults for ``design``, overrides elsewhere)."""
    p.add_argument(
        "--plant",
        choices=("rotor", "attitude"),
        default="attitude" if defaults else None,
        help="plant the regulator is designed for",
    )
    p.add_argument(
        "--gain",
        choices=("lqr", "place", "paper"),
        default="lqr" if defaults else None,
        help="how K is obtained",
    )
    p.add_argument("--poles", help="12 comma-separated closed-loop poles for --gain place")


def poles_arg(args):
    return parse_floats(args.poles, "--poles", (12,)) if args.poles else None


def build_design(plant_name: str, gain: str, poles, vehicle):
    from ..theory.design import design
    from ..theory.plants import make_plant

    return design(make_plant(plant_name, vehicle), gain, poles=poles)


def mission_design(mission, args):
    """The design a mission asks for, with CLI overrides (--plant/--gain/--poles)."""
    plant = args.plant or mission.design.plant
    gain = args.gain or mission.design.gain
    poles = poles_arg(args) or mission.design.poles
    return build_design(plant, gain, poles, mission.vehicle)


def add_disturbance_args(p: argparse.ArgumentParser, what: str, box: bool) -> None:
    """``--no-disturbance-model`` (the paper's plain regulator instead) and, with ``box``,
    ``--disturbance`` (the box of constant disturbances the check's verdict holds for)."""
    if box:
        p.add_argument(
            "--disturbance",
            metavar="AX,AY,AZ",
            help="box of constant disturbance accelerations |d_i| <= a_i (m/s^2, model frame) the verdict must hold for "
            "(default: the mission's [design] disturbance_m_s2, else 0.5,0.5,0.6; 0,0,0 = the nominal check)",
        )
    p.add_argument(
        "--no-disturbance-model",
        action="store_true",
        help=f"{what} the paper's plain regulator u = u0 - K x + L w (default: with the internal model of constant "
        "disturbances and its estimator, docs/theory.md section 7)",
    )


def add_flown_args(p: argparse.ArgumentParser) -> None:
    """The loop as flown that the check's verdict is for (docs/theory.md §7f)."""
    p.add_argument(
        "--rate",
        type=float,
        default=50.0,
        help="the loop rate (Hz) the verdict is for: fly's --rate (default 50)",
    )
    p.add_argument(
        "--gust",
        metavar="GX,GY,GZ",
        help="bounds on the gusts |d_i(t) - d_i| (m/s^2, model frame) the verdict must hold for "
        "(default: the mission's [design] gust_m_s2, else the vehicle's gust_m_s2, else 0)",
    )
    p.add_argument(
        "--drift",
        metavar="RX,RY,RZ",
        help="bounds on the rate of the disturbance's slow course |d_i'(t)| (m/s^3, model frame) the verdict "
        "must hold for (default: the vehicle's drift_m_s3, else 0)",
    )
    p.add_argument(
        "--noise-sigma",
        type=float,
        default=3.0,
        metavar="K",
        help="the estimate's noise floor is K sigma of its stationary error (the vehicle's position_noise_m and "
        "velocity_noise_m_s taken as white-noise sigma; default 3)",
    )
    p.add_argument(
        "--noise-worst-case",
        action="store_true",
        help="take the vehicle's noise values as per-sample bounds and the floor as their worst case instead",
    )
    from ..verdict.question import SURVEY_S

    add_gate_args(p, "the answer the verdict is", " (both are in --json)")
    p.add_argument(
        "--survey-s",
        type=float,
        default=SURVEY_S,
        metavar="S",
        help="from the ground: the take-off's hover before the mission, in which the disturbance estimate converges "
        "(fly's --survey-s; default %(default)g)",
    )


def add_gate_args(p: argparse.ArgumentParser, what: str, more: str = "") -> None:
    """``--gate`` and ``--confidence``: the answer a verdict is given by (check's and fly's)."""
    from ..verdict.question import DEFAULT_CONFIDENCE, GATES

    p.add_argument(
        "--gate",
        choices=GATES,
        default="probable",
        help=f"{what}: the probable one at --confidence (where the vehicle file states its gusts as processes; else "
        f"the worst case, said so) or the worst case (default probable{more})",
    )
    p.add_argument(
        "--confidence",
        type=float,
        default=DEFAULT_CONFIDENCE,
        metavar="P",
        help="the probable answer's confidence (default %(default)g)",
    )


def flown_kwargs(args) -> dict:
    """run_check's keywords for the loop as flown, validated."""
    from ..validate import parse_floats

    if not (isinstance(args.rate, float) and 1.0 <= args.rate <= 1000.0):
        raise InputError(f"--rate: must be within 1..1000 Hz, got {args.rate:g}")
    if not (0.0 < args.noise_sigma <= 10.0):
        raise InputError(f"--noise-sigma: must be within (0, 10], got {args.noise_sigma:g}")

    def bounds(text, flag: str):
        if not text:
            return None
        v = parse_floats(text, flag, (3,))
        if any(x < 0 for x in v):
            raise InputError(f"{flag}: bounds must be >= 0, got {text!r}")
        return v

    if not (0.5 <= args.confidence < 1.0):
        raise InputError(f"--confidence: must be within [0.5, 1), got {args.confidence:g}")
    if not (args.survey_s >= 0 and args.survey_s < 600):
        raise InputError(f"--survey-s: must be within [0, 600) s, got {args.survey_s:g}")
    return {
        "rate_hz": args.rate,
        "gate": args.gate,
        "confidence": args.confidence,
        "gust_m_s2": bounds(args.gust, "--gust"),
        "drift_m_s3": bounds(getattr(args, "drift", None), "--drift"),
        "noise_sigma": None if args.noise_worst_case else args.noise_sigma,
    }


def add_vehicle_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--vehicle",
        metavar="FILE",
        help="vehicle TOML file with a [vehicle] table (a mission's own [vehicle] keys still override it)",
    )


def add_plan_args(p: argparse.ArgumentParser) -> None:
    """What a QGroundControl ``.plan`` mission needs beyond the file: its speed, and whether
    items the regulator cannot fly may be skipped."""
    p.add_argument(
        "--speed",
        type=float,
        metavar="M/S",
        help="a .plan mission: time its segments at this speed (default: the plan's hoverSpeed, else cruiseSpeed, else 5 m/s)",
    )
    p.add_argument(
        "--skip-unsupported",
        action="store_true",
        help="a .plan mission: skip items the regulator cannot fly (surveys, other DO_ commands) with a warning instead of refusing",
    )


def load_mission_args(args):
    """The mission of ``args.mission`` (TOML, or a QGroundControl ``.plan``), or with
    ``--from-vehicle`` the one stored on the vehicle at ``--connect``, over the vehicle of
    ``--vehicle`` (when given)."""
    import math

    from ..mission.toml_file import load_mission, load_vehicle_file
    from ..mission.qgc_plan import load_plan

    base = load_vehicle_file(args.vehicle) if getattr(args, "vehicle", None) else None
    speed = getattr(args, "speed", None)
    if speed is not None and not (speed > 0 and math.isfinite(speed)):
        raise InputError(f"--speed: must be > 0 m/s, got {speed:g}")
    if getattr(args, "from_vehicle", False):
        return mission_from_vehicle(args, base, speed)
    if not args.mission:
        raise InputError(
            "name the mission: a mission TOML file or a QGroundControl .plan (or --from-vehicle --connect URL)"
        )
    from ..mission.qgc_plan import is_plan_path

    if is_plan_path(args.mission):
        return load_plan(
            args.mission,
            base,
            speed,
            getattr(args, "skip_unsupported", False),
            warn=lambda s: print(f"gcs-regulator: warning: {s}", file=sys.stderr),
        )
    return load_mission(args.mission, base)


def add_from_vehicle_args(p: argparse.ArgumentParser, connect: bool) -> None:
    p.add_argument(
        "--from-vehicle",
        action="store_true",
        help="the mission stored on the vehicle (downloaded with the MAVLink mission protocol from --connect), placed about its home",
    )
    if connect:
        p.add_argument(
            "--connect",
            metavar="URL",
            help="the vehicle's pymavlink connection string: with --from-vehicle the mission stored on it; "
            "without, the check starts from the vehicle's own state (on the ground: from the ground; in the air: "
            "from there), as fly's gate does",
        )
    p.add_argument(
        "--max-home-distance",
        type=float,
        default=100.0,
        metavar="M",
        help="a geodetic mission (.plan, lat_lon_alt): refuse it when its home is farther than this from the vehicle's (default 100 m)",
    )


def mission_from_vehicle(args, base, speed):
    """``--from-vehicle``: download the vehicle's mission (one short connection) as a mission about its home."""
    from ..mission import qgc_plan
    from ..errors import LinkError, LinkTimeout
    from ..link import missions
    from .mission import connect_vehicle

    if args.mission:
        raise InputError(f"--from-vehicle: the mission comes from the vehicle; drop {args.mission!r}")
    if not getattr(args, "connect", None):
        raise InputError("--from-vehicle: say where the vehicle is: --connect URL")
    check_url(args.connect, "--connect")
    try:
        link = connect_vehicle(args.connect, getattr(args, "signing_key", None))
    except (LinkError, LinkTimeout) as exc:
        raise LinkError(f"--from-vehicle: {exc}") from None
    try:
        m = missions.vehicle_mission(
            link,
            speed or qgc_plan.DEFAULT_SPEED_M_S,
            getattr(args, "skip_unsupported", False),
            base,
            say=lambda s: print(s, file=sys.stderr),
            warn=lambda s: print(f"gcs-regulator: warning: {s}", file=sys.stderr),
        )
    finally:
        link.close()
    return m


def add_mission_args(p: argparse.ArgumentParser, start_help: str) -> None:
    """The mission file, ``--vehicle`` and ``--start`` of the commands that analyse a mission."""
    p.add_argument(
        "mission", nargs="?", help="mission TOML file, QGroundControl .plan, or QGC WPL 110 file (.waypoints)"
    )
    add_vehicle_arg(p)
    add_plan_args(p)
    p.add_argument("--start", help=start_help)


#: where fly keeps its logs by default (fly.opening.default_log_path), relative to the working folder
FLIGHTS_DIR = "flights"


def add_log_argument(p, help_text: str) -> None:
    """A log file, or ``--last`` for the newest flight log in ``flights/``."""
    p.add_argument("log", nargs="?", help=help_text + " (or --last)")
    p.add_argument(
        "--last", action="store_true", help=f"the newest .mcap in {FLIGHTS_DIR}/ (fly's default place)"
    )


def log_path(args) -> str:
    """The log ``args`` name: the positional one, or with ``--last`` the newest ``flights/*.mcap``."""
    import glob
    import os

    from ..errors import InputError

    if bool(args.log) == bool(args.last):
        raise InputError("give a log file or --last (one of them)")
    if args.log:
        return args.log
    logs = glob.glob(os.path.join(FLIGHTS_DIR, "*.mcap"))
    if not logs:
        raise InputError(f"--last: no .mcap flight log in {os.path.abspath(FLIGHTS_DIR)}")
    return max(logs, key=os.path.getmtime)


@contextlib.contextmanager
def busy(what: str | None, stream=None):
    """While the block runs, a line on a terminal saying ``what`` is running and for how long
    (tqdm, refreshed twice a second, cleared at the end); nothing when ``what`` is None or the
    stream is not a terminal (a pipe, a log, a test)."""
    stream = sys.stderr if stream is None else stream
    if what is None or not getattr(stream, "isatty", lambda: False)():
        yield
        return
    from tqdm import tqdm

    bar = tqdm(desc=f"gcs-regulator {what}", bar_format="{desc}: {elapsed}", file=stream, leave=False)
    stop = threading.Event()

    def tick() -> None:
        while not stop.wait(0.5):
            bar.refresh()

    th = threading.Thread(target=tick, name="progress", daemon=True)
    th.start()
    try:
        yield
    finally:
        stop.set()
        th.join()
        bar.close()
