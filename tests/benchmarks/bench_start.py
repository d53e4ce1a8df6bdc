"""How fast the CLI answers (issue targets: `gcs-regulator --help` ≤ 0.3 s, `check
missions/short_hop.toml` ≤ 0.6 s wall, on an unloaded 2-core machine).  Measures only:

    python tests/benchmarks/bench_start.py [--runs 10]

prints the median and the minimum wall time of each command over the runs (a fresh
interpreter each time, as a user's shell starts it: with the bytecode cache, after one
uncounted run that writes it — a shell with PYTHONDONTWRITEBYTECODE=1, as this VM's sets,
compiles the package from source at every start, about 80 ms of ``check``; ``--no-cache``
measures that).  Measured on the project's 2-core VM,
unloaded, 10 runs: ``--help`` median 0.107 s (min 0.082); ``check short_hop`` median 0.508 s
(min 0.467); ``check paper_example`` median 2.00 s (min 1.59: its limits are confirmed by the
nonlinear simulation).  With ``--no-cache`` (5 runs): ``check short_hop`` median 0.652 s.
Of ``check``'s start, importing scipy.linalg is about 0.28 s, 0.17 s of it SciPy 1.17's
array-API layer loading every lazy NumPy submodule (numpy.f2py, numpy.testing, numpy.ma, ...)
by ``hasattr`` over ``dir(numpy)``.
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
    p.add_argument("--no-cache", action="store_true", help="as PYTHONDONTWRITEBYTECODE=1 starts it")
    args = p.parse_args(argv)
    env = dict(os.environ)
    if args.no_cache:
        env["PYTHONDONTWRITEBYTECODE"] = "1"
    else:
        env.pop("PYTHONDONTWRITEBYTECODE", None)
    for name, cmd in COMMANDS.items():
        walls = []
        for i in range(args.runs + 1):  # the first writes the bytecode cache (with it) and is not counted
            t0 = time.perf_counter()
            run = [sys.executable, "-m", "gcs_regulator.cli", *cmd]
            subprocess.run(run, cwd=ROOT, capture_output=True, env=env)
            if i > 0:
                walls.append(time.perf_counter() - t0)
        print(
            f"{name:22s} median {statistics.median(walls):.3f} s, min {min(walls):.3f} s over {args.runs} runs"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
