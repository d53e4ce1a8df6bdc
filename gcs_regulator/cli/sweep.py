"""``gcs-regulator sweep``: how sure is the check?  A Monte-Carlo of the whole mission in the
nonlinear closed loop over vehicle and world uncertainty, locally or on a Dask cluster."""

from __future__ import annotations

from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from ..verdict.robustness import SweepSpec

import sys
import time

from ..errors import InputError
from ..validate import check_output_dir, check_output_file
from .common import add_disturbance_args, add_plan_args, add_vehicle_arg, load_mission_args


def add_parser(sub) -> None:
    p = sub.add_parser(
        "sweep",
        help="P(success) of a mission over vehicle and world uncertainty (Monte-Carlo, local or Dask)",
    )
    p.add_argument("mission", help="mission TOML file or QGroundControl .plan")
    add_vehicle_arg(p)
    add_plan_args(p)
    p.add_argument("--samples", type=int, default=200, help="number of samples")
    p.add_argument(
        "--seed", type=int, default=0, help="seed: sample i is a function of (seed, i) only, on every engine"
    )
    p.add_argument(
        "--spec",
        metavar="SPEC.toml",
        help="uncertainty spec ([parameters], [simulation]; default: robustness.DEFAULT_SPEC, README)",
    )
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="a Dask scheduler (tcp://HOST:8786), or local:K for a LocalCluster of K processes on loopback",
    )
    p.add_argument("--workers", type=int, help="local engine: threads (default: every core)")
    p.add_argument("--out", metavar="RESULTS", help="per-sample results: .csv or .parquet")
    p.add_argument("--plot", metavar="DIR", help="success and error against each parameter (PNGs)")
    p.add_argument("--json", action="store_true", help="one JSON object on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    add_disturbance_args(p, "sweep", box=False)
    p.set_defaults(func=run)


def load_spec(path: str | None) -> SweepSpec:
    from ..mission.toml_file import read_toml
    from ..verdict.robustness import SweepSpec

    return SweepSpec.from_dict(read_toml(path) if path else {}, path or "default spec")


def run(args) -> int:
    from ..report import format_sweep, json_text
    from ..scale.sweep import run_sweep, sweep_job, write_results

    mission = load_mission_args(args)
    if not 1 <= args.samples <= 10_000_000:
        raise InputError(f"--samples: must be within 1..10000000, got {args.samples}")
    if not 0 <= args.seed < 2**63:
        raise InputError(f"--seed: must be within 0..2**63-1 (numpy's SeedSequence), got {args.seed}")
    if args.workers is not None and not 1 <= args.workers <= 1024:
        raise InputError(f"--workers: must be within 1..1024, got {args.workers}")
    if args.out:
        check_output_file(args.out, "--out")
        if not args.out.endswith((".csv", ".parquet")):
            raise InputError(f"--out: {args.out}: the results are written as .csv or .parquet")
    if args.plot:
        check_output_dir(args.plot, "--plot")
    if args.scheduler:
        from ..scale.sweep import check_scheduler

        check_scheduler(args.scheduler)  # before the progress bar starts
    spec = load_spec(args.spec)
    job = sweep_job(mission, spec, args.no_disturbance_model, args.seed)
    bar = None
    if not args.quiet:
        from tqdm import tqdm

        bar = tqdm(total=args.samples, unit="sample", file=sys.stderr, desc="sweep", dynamic_ncols=True)

    def progress(done, n):
        if bar is not None:
            bar.update(done - bar.n)

    t0 = time.perf_counter()
    try:
        res = run_sweep(job, args.samples, scheduler=args.scheduler, workers=args.workers, progress=progress)
    finally:
        if bar is not None:
            bar.close()
    if args.out:
        write_results(args.out, res.records)
    files = []
    if args.plot:
        from ..plots import sweep_figures

        files = sweep_figures(res.records, args.plot, mission.name)
    out = res.summary()
    out["elapsed_s"] = time.perf_counter() - t0
    if args.json:
        print(json_text(out))
    else:
        print(format_sweep(out, mission.name, not args.no_disturbance_model))
        if args.out:
            print(f"results: {args.out}")
        if files:
            print(f"plots: {', '.join(files)}")
    return 0
