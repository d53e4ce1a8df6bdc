"""How fast the CLI answers (issue targets: `gcs-regulator --help` ≤ 0.3 s, `check
missions/short_hop.toml` ≤ 0.6 s wall, on an unloaded 2-core machine).  Measures only:

    python tests/benchmarks/bench_start.py [--runs 10]

prints the median and the minimum wall time of each command over the runs (a fresh
interpreter each time, as a user's shell starts it).  Measured on the project's 2-core VM,
unloaded, 10 runs: ``--help`` median 0.098 s (min 0.080); ``check short_hop`` median 0.394 s
(min 0.364); ``check paper_example`` median 1.219 s (min 1.090: its limits are confirmed by
the nonlinear simulation).
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
COMMANDS = {
    "--help": ["--help"],
    "check short_hop": ["check", "missions/short_hop.toml"],
    "check paper_example": ["check", "missions/paper_example.toml"],
}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10)
    args = p.parse_args(argv)
    for name, cmd in COMMANDS.items():
        walls = []
        for _ in range(args.runs):
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "gcs_regulator.cli", *cmd], cwd=ROOT, capture_output=True)
            walls.append(time.perf_counter() - t0)
        print(
            f"{name:22s} median {statistics.median(walls):.3f} s, min {min(walls):.3f} s over {args.runs} runs"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
