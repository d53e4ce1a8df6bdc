"""``gcs-regulator sim``: the built-in MAVLink quadrotor (the same as ``python -m sim``)."""

from __future__ import annotations

from sim.cli import add_arguments, run


def add_parser(sub) -> None:
    p = sub.add_parser("sim", help="run the built-in MAVLink quadrotor (a SITL stand-in)")
    add_arguments(p)
    p.set_defaults(func=run)
