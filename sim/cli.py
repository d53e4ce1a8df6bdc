"""``gcs-regulator sim`` / ``python -m sim``: run the built-in vehicle."""

from __future__ import annotations

import argparse
import math
import signal
import sys

from gcs_regulator.errors import GcsRegulatorError, InputError
from gcs_regulator.validate import check_url, join_negative_values, parse_floats, pymavlink_url

# the vehicle itself (physics, wire, the stack's faces) is imported when it runs: every
# `gcs-regulator` command builds this parser


def add_arguments(p: argparse.ArgumentParser) -> None:
    # long: one add_argument per flag of sim, in --help order
    g = p.add_mutually_exclusive_group()
    g.add_argument(
        "--connect", metavar="URL", help="send to a ground station, e.g. udpout:127.0.0.1:14550 (the default)"
    )
    g.add_argument(
        "--listen",
        metavar="URL",
        help="bind and answer whoever speaks, e.g. udpin:0.0.0.0:14560, or a serial port: serial:/dev/pts/3:57600",
    )
    p.add_argument(
        "--time-factor", type=float, default=1.0, metavar="X", help="times faster than real time (default 1)"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the noise and fault injection")
    p.add_argument(
        "--start",
        default="0,0,0,0",
        help="start x,y,z[,yaw] in the model frame (NWU m, rad); z < 0 lowers the ground",
    )
    p.add_argument(
        "--ground-z",
        type=float,
        help="ground plane height (model frame z, m); default min(0, start z); a start above it stands on a pad",
    )
    p.add_argument("--signing-key", metavar="FILE", help="require MAVLink 2 signing with this 32-byte key")
    p.add_argument("--loss", type=float, default=0.0, help="packet drop probability, both ways")
    p.add_argument(
        "--delay-ms", type=float, default=0.0, help="one-way delay (ms of vehicle time), both ways"
    )
    p.add_argument(
        "--cut-uplink-at",
        type=float,
        metavar="T",
        help="fault injection: ignore everything received after T s of vehicle time",
    )
    p.add_argument(
        "--autopilot",
        choices=("builtin", "ardupilot", "px4"),
        default="builtin",
        help="which stack's face to show",
    )
    p.add_argument(
        "--wind-force",
        default="0,0,0",
        metavar="FX,FY,FZ",
        help="a constant wind force on the vehicle, N (model frame NWU)",
    )
    p.add_argument(
        "--hover-param-error",
        type=float,
        default=0.0,
        metavar="F",
        help="the hover-thrust parameter (MOT_THST_HOVER, MPC_THR_HOVER, HOVER_THR) reports (1+F) x the truth (default 0)",
    )
    p.add_argument(
        "--home",
        metavar="LAT,LON,ALT",
        help="home (deg, deg, m AMSL) of GLOBAL_POSITION_INT and HOME_POSITION "
        "(default the ArduPilot SITL's, -35.363261,149.165230,584)",
    )
    p.add_argument(
        "--noise", type=float, default=0.0, help="position noise std (m); attitude noise is noise/10 rad"
    )
    p.add_argument(
        "--velocity-bias",
        default="0,0,0",
        metavar="X,Y,Z",
        help="the reported velocity's bias against the position's rate, x,y,z in m/s (model frame; default 0; "
        "a real ArduCopter SITL: -0.015,-0.012,0)",
    )
    p.add_argument(
        "--velocity-wander",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="std (m/s) of that bias's slow wander (correlation 2 s; default 0; a real ArduCopter SITL: 0.003)",
    )
    p.add_argument("--vehicle", help="vehicle TOML file with a [vehicle] table")
    p.add_argument(
        "--gcs-timeout",
        type=float,
        metavar="S",
        help="GCS-loss failsafe: after S s without a ground-station HEARTBEAT while armed, the stack's failsafe mode "
        "(sets FS_GCS_ENABLE/FS_GCS_TIMEOUT, NAV_DLL_ACT/COM_DL_LOSS_T or GCS_TIMEOUT; default off, as the stacks)",
    )
    p.add_argument(
        "--fail",
        nargs=2,
        action="append",
        default=[],
        metavar=("KIND", "T"),
        help="inject a fault at vehicle time T (s): gps-at (the GPS loses its fix) or estimator-at (the "
        "estimator reports itself degraded); the face reacts as its stack does (docs/safety.md)",
    )
    p.add_argument(
        "--wind-gust",
        metavar="T,DURATION,FX,FY,FZ",
        help="a gust: extra wind force FX,FY,FZ (N, model frame) from vehicle time T for DURATION s",
    )
    p.add_argument(
        "--turbulence",
        metavar="FX,FY,FZ",
        help="turbulence: a random wind force bounded by |F_i| <= FX,FY,FZ (N, model frame; correlation 0.5 s, "
        "sim/turbulence.py) — gusts of FX/mass m/s^2, what check --gust bounds",
    )
    p.add_argument(
        "--velocity-noise",
        type=float,
        default=0.0,
        metavar="SIGMA",
        help="white noise on the reported velocities, std (m/s)",
    )
    p.add_argument("--duration", type=float, help="stop after this many simulated seconds")
    p.add_argument("--quiet", action="store_true")


def config_from_args(args):
    # long: one validation per flag, then SimConfig field by field
    from gcs_regulator.link.mavlink import load_signing_key
    from gcs_regulator.mission.toml_file import load_vehicle_file
    from gcs_regulator.theory.vehicle import Vehicle

    from .config import SimConfig

    url = pymavlink_url(args.connect or args.listen or "udpout:127.0.0.1:14550")
    if not url.startswith(("udpin:", "udpout:", "udp:", "serial:")):
        raise InputError(
            "--connect/--listen: the built-in vehicle speaks UDP (udpin:H:P or udpout:H:P) or a serial "
            f"port (serial:DEVICE:BAUD, e.g. a pty behind `python -m sim.radio`), got {url!r}"
        )
    check_url(url, "--connect/--listen")
    if not (args.time_factor > 0):
        raise InputError(f"--time-factor: must be > 0, got {args.time_factor}")
    if not (0.0 <= args.loss < 1.0):
        raise InputError(f"--loss: must be in [0, 1), got {args.loss}")
    if not (args.delay_ms >= 0):
        raise InputError(f"--delay-ms: must be >= 0, got {args.delay_ms}")
    if not (-0.5 < args.hover_param_error < 0.5):
        raise InputError(f"--hover-param-error: must be within (-0.5, 0.5), got {args.hover_param_error:g}")
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InputError(f"--duration: must be a finite time > 0 s, got {args.duration:g}")
    if not 0 <= args.seed < 2**63:
        raise InputError(f"--seed: must be within 0..2**63-1, got {args.seed}")
    if args.gcs_timeout is not None and not (args.gcs_timeout > 0):
        raise InputError(f"--gcs-timeout: must be > 0 s, got {args.gcs_timeout:g}")
    start = parse_floats(args.start, "--start", (3, 4))
    wind = parse_floats(args.wind_force, "--wind-force", (3,))
    velocity_bias = parse_floats(args.velocity_bias, "--velocity-bias", (3,))
    if not (math.isfinite(args.velocity_wander) and args.velocity_wander >= 0):
        raise InputError(f"--velocity-wander: must be a finite std >= 0 m/s, got {args.velocity_wander:g}")
    home = {}
    if args.home:
        lat, lon, alt = parse_floats(args.home, "--home", (3,))
        if not (-90 <= lat <= 90 and -180 <= lon <= 180):
            raise InputError(
                f"--home: latitude within [-90, 90] and longitude within [-180, 180], got {args.home!r}"
            )
        home = {"home_lat_deg": lat, "home_lon_deg": lon, "home_alt_m": alt}
    faults = []
    for kind, t in args.fail:
        if kind not in ("gps-at", "estimator-at"):
            raise InputError(f"--fail: KIND must be gps-at or estimator-at, got {kind!r}")
        try:
            t_s = float(t)
        except ValueError:
            raise InputError(f"--fail {kind}: T must be a time in s, got {t!r}") from None
        if not (math.isfinite(t_s) and t_s >= 0):
            raise InputError(f"--fail {kind}: T must be a finite time >= 0 s, got {t!r}")
        faults.append((kind[: -len("-at")], t_s))
    gust = None
    if args.wind_gust:
        gust = tuple(parse_floats(args.wind_gust, "--wind-gust", (5,)))
        if not (gust[0] >= 0 and gust[1] > 0):
            raise InputError(f"--wind-gust: T >= 0 s and DURATION > 0 s, got {args.wind_gust!r}")
    turbulence = None
    if args.turbulence:
        turbulence = tuple(parse_floats(args.turbulence, "--turbulence", (3,)))
        if any(v < 0 for v in turbulence):
            raise InputError(f"--turbulence: bounds must be >= 0 N, got {args.turbulence!r}")
    if not (math.isfinite(args.velocity_noise) and args.velocity_noise >= 0):
        raise InputError(f"--velocity-noise: must be a finite std >= 0 m/s, got {args.velocity_noise:g}")
    return SimConfig(
        **home,
        faults=tuple(faults),
        gust=gust,
        turbulence_n=turbulence,
        velocity_noise_m_s=args.velocity_noise,
        url=url,
        speed=args.time_factor,
        seed=args.seed,
        start_nwu=tuple(start + [0.0] * (4 - len(start))),
        ground_z_m=args.ground_z,
        uplink_cut_s=args.cut_uplink_at,
        signing_key=load_signing_key(args.signing_key) if args.signing_key else None,
        loss=args.loss,
        delay_ms=args.delay_ms,
        autopilot=args.autopilot,
        wind_force_n=tuple(wind),
        hover_param_error=args.hover_param_error,
        position_noise_m=args.noise,
        attitude_noise_rad=args.noise / 10.0,
        velocity_bias_m_s=tuple(velocity_bias),
        velocity_wander_m_s=args.velocity_wander,
        vehicle=load_vehicle_file(args.vehicle) if args.vehicle else Vehicle(),
        gcs_timeout_s=args.gcs_timeout,
    )


def run(args) -> int:
    from .vehicle import SimVehicle

    cfg = config_from_args(args)
    veh = SimVehicle(cfg)
    signal.signal(signal.SIGTERM, lambda *_: veh.stop())
    if not args.quiet:
        print(
            f"sim: {cfg.autopilot} quadrotor, system {cfg.system_id}, on {cfg.url}, speed {cfg.speed:g}x"
            f"{', signing required' if cfg.signing_key else ''}",
            file=sys.stderr,
            flush=True,
        )
    try:
        veh.run(duration_s=args.duration)
    except KeyboardInterrupt:
        pass
    if not args.quiet:
        c = veh.counters
        print(
            f"sim: stopped at t = {veh.t:.2f} s; received {c['received']}, sent {c['sent']}, bad {c['bad_data']}; "
            f"longest loop gap {c['max_loop_gap_ms']} ms ({c['loop_gaps_over_20ms']} over 20 ms)",
            file=sys.stderr,
        )
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m sim", description="The built-in MAVLink quadrotor.")
    add_arguments(p)
    args = p.parse_args(join_negative_values(list(sys.argv[1:] if argv is None else argv)))
    try:
        return run(args)
    except GcsRegulatorError as exc:
        print(f"sim: error: {exc}", file=sys.stderr)
        return 2
