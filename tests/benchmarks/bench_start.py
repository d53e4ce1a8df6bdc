"""How fast the CLI answers (issue targets: `gcs-regulator --help` ≤ 0.3 s, `check
missions/short_hop.toml` ≤ 0.6 s wall, on an unloaded 2-core machine).  Measures only:

    python tests/benchmarks/bench_start.py [--runs 10]

prints the median and the minimum wall time of each command over the runs (a fresh
interpreter each time, as a user's shell starts it: with the package's bytecode cache, which
one uncounted run writes — a shell with PYTHONDONTWRITEBYTECODE=1, as this VM's sets, never
writes it and compiles the package from source at every start, about 80 ms of ``check``).  Measured on the project's 2-core VM,
unloaded, 9 runs: the floor (``import numpy, scipy.linalg``) median 0.195 s; ``--help`` median
0.045 s; ``check short_hop`` median 0.308 s (1.58x the floor: the issue's target of 1.3x is not
met); ``check paper_example`` median 0.522 s (its limits are confirmed by the nonlinear
simulation).  Without the package's bytecode cache (its ``.pyc`` removed, the shell's
PYTHONDONTWRITEBYTECODE=1 kept), ``check short_hop`` took 0.54 s in 4 of 5 runs (0.68 in one).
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

from results import keep

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
COMMANDS = {
    "--help": ["--help"],
    "check short_hop": ["check", "missions/short_hop.toml"],
    "check paper_example": ["check", "missions/paper_example.toml"],
}


#: the floor a check cannot go under: a fresh interpreter importing what every check needs
BASELINE = [sys.executable, "-c", "import numpy, scipy.linalg"]


def _walls(cmd, runs: int, env) -> list[float]:
    walls = []
    for i in range(runs + 1):  # the first writes the bytecode cache (with it) and is not counted
        t0 = time.perf_counter()
        subprocess.run(cmd, cwd=ROOT, capture_output=True, env=env)
        if i > 0:
            walls.append(time.perf_counter() - t0)
    return walls


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=10)
    args = p.parse_args(argv)
    env = dict(os.environ)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    base = statistics.median(_walls(BASELINE, args.runs, env))
    print(f"{'import numpy, scipy.linalg':26s} median {base:.3f} s over {args.runs} runs (the floor)")
    figures = {"runs": args.runs, "floor_median_s": base, "commands": {}}
    for name, cmd in COMMANDS.items():
        walls = _walls([sys.executable, "-m", "gcs_regulator.cli", *cmd], args.runs, env)
        med = statistics.median(walls)
        print(
            f"{name:26s} median {med:.3f} s, min {min(walls):.3f} s over {args.runs} runs; {med / base:.2f}x the floor"
        )
        figures["commands"][name] = {"median_s": med, "min_s": min(walls), "times_the_floor": med / base}
    keep("start", figures)
    return 0


if __name__ == "__main__":
    sys.exit(main())
