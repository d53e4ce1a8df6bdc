"""Subcommands import what they need when they run: `--help` imports no numerical library, and
`check` none of fly's, identify's, the sweep engines' or the plotting ones (benchmark figures in
tests/benchmarks/bench_start.py)."""

from __future__ import annotations

import json
import subprocess
import sys

from conftest import ROOT

FORBIDDEN_FOR_CHECK = (
    "gcs_regulator.fly",
    "gcs_regulator.identify.fit",
    "gcs_regulator.scale.sweep",
    "gcs_regulator.link",
    "sim.vehicle",
    "dask",
    "foxglove",
    "matplotlib",
    "pymavlink",
    "scipy.signal",
    "scipy.interpolate",  # (with scipy.optimize: ≈ 0.2 s; bezier solves the spline's system itself)
    "scipy.optimize",
)
#: what check may import of those: fly's options (the flags' defaults: a dataclass, its package's
#: names imported on first use)
ALLOWED_FOR_CHECK = ("gcs_regulator.fly", "gcs_regulator.fly.options")


def _modules_after(code: str) -> list[str]:
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))"
    out = subprocess.run(
        [sys.executable, "-c", probe], capture_output=True, text=True, cwd=ROOT, timeout=120, check=True
    ).stdout
    return json.loads(out.strip().splitlines()[-1])


def test_help_imports_no_numerical_library():
    mods = _modules_after("from gcs_regulator.cli import build_parser\nbuild_parser().format_help()")
    assert not [m for m in mods if m.split(".")[0] in ("numpy", "scipy", "control", "pymavlink", "mcap")]


def test_check_imports_neither_fly_nor_identify_nor_the_engines():
    mods = _modules_after(
        "import contextlib, io\nfrom gcs_regulator.cli import main\n"
        "with contextlib.redirect_stdout(io.StringIO()):\n    main(['check', 'missions/short_hop.toml', '--json'])"
    )
    bad = [
        m
        for m in mods
        if any(m == f or m.startswith(f + ".") for f in FORBIDDEN_FOR_CHECK) and m not in ALLOWED_FOR_CHECK
    ]
    assert not bad, bad
