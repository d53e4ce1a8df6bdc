"""``gcs-regulator`` — one console script, one module per subcommand.

Every :class:`~gcs_regulator.errors.GcsRegulatorError` becomes one line on stderr and exit
code 2; a traceback reaching a user is a bug.
"""

from __future__ import annotations

import argparse
import sys

from ..errors import GcsRegulatorError
from . import check, design, fly, plan, replay, reproduce, sim

SUBCOMMANDS = (design, check, sim, fly, replay, plan, reproduce)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gcs-regulator", description="Output linear regulation with a hybrid Bezier exosystem, over MAVLink.",
                                     epilog="every subcommand: exit code 2 on bad input (one line on stderr naming what is wrong)")
    sub = parser.add_subparsers(dest="command", required=True)
    for cmd in SUBCOMMANDS:
        cmd.add_parser(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args))
    except GcsRegulatorError as exc:
        print(f"gcs-regulator {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gcs-regulator {args.command}: interrupted", file=sys.stderr)
        return 130

