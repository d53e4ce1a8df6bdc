"""Subcommands beyond design/check (reproduce, sim, fly, replay, plan) — registered here
so :mod:`gcs_regulator.cli` stays short."""

from __future__ import annotations

import sys


def cmd_reproduce(args) -> int:
    import time

    from .mission_file import load_mission
    from .reproduce import write_report

    t0 = time.monotonic()
    mission = load_mission(args.mission)
    path = write_report(mission, args.out, dt=args.dt, progress=lambda s: print(s, file=sys.stderr))
    print(f"report: {path} ({time.monotonic() - t0:.1f} s)")
    return 0


def add_subcommands(sub) -> None:
    from pathlib import Path

    p = sub.add_parser("reproduce", help="regenerate the paper's results: Table 1, Fig. 3-8, dwell times -> DIR/report.md")
    p.add_argument("--out", default="reproduction", help="output directory (default: reproduction)")
    p.add_argument("--mission", default=str(Path(__file__).resolve().parent.parent / "missions" / "paper_example.toml"), help=argparse_help())
    p.add_argument("--dt", type=float, default=1e-3, help="RK4 step in s (default 1 ms)")
    p.set_defaults(func=cmd_reproduce)


def argparse_help() -> str:
    return "mission file (default: the paper's example)"
