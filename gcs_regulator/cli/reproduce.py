"""``gcs-regulator reproduce``: regenerate the paper's results (Table 1, Fig. 3-8) into DIR/report.md."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

from ..errors import InputError
from ..validate import check_output_dir

PAPER_MISSION = Path(__file__).resolve().parents[2] / "missions" / "paper_example.toml"


def add_parser(sub) -> None:
    p = sub.add_parser(
        "reproduce", help="regenerate the paper's results: Table 1, Fig. 3-8, dwell times -> DIR/report.md"
    )
    p.add_argument("--out", default="reproduction", help="output directory (default: reproduction)")
    p.add_argument(
        "--mission", default=str(PAPER_MISSION), help="mission file (default: the paper's example)"
    )
    p.add_argument("--dt", type=float, default=1e-3, help="RK4 step in s (default 1 ms)")
    p.add_argument(
        "--docs",
        action="store_true",
        help="regenerate the documentation's figures (docs/reproduction, docs/flight) and stamp them "
        "with the code that made them (docs/figures.stamp.json; a test fails when they are older)",
    )
    p.set_defaults(func=run)


def run(args) -> int:
    from ..mission.toml_file import load_mission
    from ..scale.reproduce import write_report

    t0 = time.monotonic()
    if args.docs:
        from .docs_figures import regenerate

        return regenerate(lambda s: print(s, file=sys.stderr))
    if not (math.isfinite(args.dt) and 1e-5 <= args.dt <= 0.05):
        raise InputError(f"--dt: the RK4 step must be within [1e-05, 0.05] s, got {args.dt:g}")
    if args.out:
        check_output_dir(args.out, "--out")
    mission = load_mission(args.mission)
    path = write_report(mission, args.out, dt=args.dt, progress=lambda s: print(s, file=sys.stderr))
    print(f"report: {path} ({time.monotonic() - t0:.1f} s)")
    return 0
