"""What several subcommands share: the design flags, the start state, the mission's design."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from ..design import design
from ..mission import start_state_from
from ..mission_file import load_mission, load_vehicle_file
from ..errors import InputError
from ..plants import make_plant
from ..qgc_plan import load_plan
from ..validate import parse_floats


def parse_start(text: str) -> np.ndarray:
    """``--start x,y,z[,yaw]`` (model frame) or all 12 states."""
    v = parse_floats(text, "--start", (3, 4, 12))
    if len(v) == 12:
        return np.array(v)
    return start_state_from(v[:3], v[3] if len(v) == 4 else 0.0)


def add_design_args(p: argparse.ArgumentParser, defaults: bool) -> None:
    """``--plant``, ``--gain``, ``--poles`` (with defaults for ``design``, overrides elsewhere)."""
    p.add_argument("--plant", choices=("rotor", "attitude"), default="attitude" if defaults else None, help="plant the regulator is designed for")
    p.add_argument("--gain", choices=("lqr", "place", "paper"), default="lqr" if defaults else None, help="how K is obtained")
    p.add_argument("--poles", help="12 comma-separated closed-loop poles for --gain place")


def poles_arg(args):
    return parse_floats(args.poles, "--poles", (12,)) if args.poles else None


def build_design(plant_name: str, gain: str, poles, vehicle):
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
        p.add_argument("--disturbance", metavar="AX,AY,AZ",
                       help="box of constant disturbance accelerations |d_i| <= a_i (m/s^2, model frame) the verdict must hold for "
                            "(default: the mission's [design] disturbance_m_s2, else 0.5,0.5,0.6; 0,0,0 = the nominal check)")
    p.add_argument("--no-disturbance-model", action="store_true",
                   help=f"{what} the paper's plain regulator u = u0 - K x + L w (default: with the internal model of constant "
                        "disturbances and its estimator, docs/theory.md section 7)")


def add_vehicle_arg(p: argparse.ArgumentParser) -> None:
    p.add_argument("--vehicle", metavar="FILE", help="vehicle TOML file with a [vehicle] table (a mission's own [vehicle] keys still override it)")


def add_plan_args(p: argparse.ArgumentParser) -> None:
    """What a QGroundControl ``.plan`` mission needs beyond the file: its speed, and whether
    items the regulator cannot fly may be skipped."""
    p.add_argument("--speed", type=float, metavar="M/S",
                   help="a .plan mission: time its segments at this speed (default: the plan's hoverSpeed, else cruiseSpeed, else 5 m/s)")
    p.add_argument("--skip-unsupported", action="store_true",
                   help="a .plan mission: skip items the regulator cannot fly (surveys, other DO_ commands) with a warning instead of refusing")


def load_mission_args(args):
    """The mission of ``args.mission`` (TOML, or a QGroundControl ``.plan``) over the vehicle of ``--vehicle`` (when given)."""
    base = load_vehicle_file(args.vehicle) if getattr(args, "vehicle", None) else None
    if args.mission.lower().endswith(".plan"):
        speed = getattr(args, "speed", None)
        if speed is not None and not (speed > 0 and np.isfinite(speed)):
            raise InputError(f"--speed: must be > 0 m/s, got {speed:g}")
        return load_plan(args.mission, base, speed, getattr(args, "skip_unsupported", False),
                         warn=lambda s: print(f"gcs-regulator: warning: {s}", file=sys.stderr))
    return load_mission(args.mission, base)


def add_mission_args(p: argparse.ArgumentParser, start_help: str) -> None:
    """The mission file, ``--vehicle`` and ``--start`` of the commands that analyse a mission."""
    p.add_argument("mission", help="mission TOML file or QGroundControl .plan")
    add_vehicle_arg(p)
    add_plan_args(p)
    p.add_argument("--start", help=start_help)
