"""Opening a flight: the log (and the live view), the link with its heartbeat, the built-in
vehicle with ``--sim``, and what the log records before anything flies (the run, the mission,
the design, the vehicle, the planned path)."""

from __future__ import annotations

import json
import os
import time
from dataclasses import asdict

import numpy as np

from ..errors import InputError
from ..link.gcs import GroundLink
from ..link.mavlink import local_port
from ..log.live import start_live
from ..log.provenance import provenance
from ..log.writer import FlightLogWriter
from ..mission.toml_file import mission_to_toml
from .simproc import start_sim


def default_log_path(mission_name: str) -> str:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in mission_name)
    os.makedirs("flights", exist_ok=True)
    return os.path.join("flights", f"{stamp}_{safe}.mcap")


def open_flight(f) -> None:
    """Open the log and the link; with ``--sim`` start the built-in vehicle."""
    path = f.opts.log_path or default_log_path(f.mission.name)
    if f.opts.live is not None:
        f.live = start_live(*f.opts.live)
        f.say(
            f"fly: live view on {f.live.url} (Foxglove: Open connection -> Foxglove WebSocket; layout docs/foxglove/layout.json)"
        )
    try:
        f.log = FlightLogWriter(path, live=f.live)
    except OSError as exc:
        raise InputError(f"--log {path}: cannot write it ({exc.strerror})") from None
    url = "udpin:127.0.0.1:0" if f.opts.sim else f.opts.connect
    f.link = GroundLink(
        url, source_system=f.opts.sysid, signing_key=f.opts.signing_key, on_message=f.log.mavlink
    )
    f.link.alive = f.watchdog.alive
    f.link.start_heartbeat()  # 2 Hz from connect to close, whatever the flight is doing
    if f.opts.sim:
        # on the ground at home, as a real flight; --sim-start air: the mission's start state
        s = f.mission.start_or_first_waypoint() if f.opts.sim_start == "air" else np.zeros(12)
        if f.opts.sim_start != "air" and f.mission.start_state is not None:
            s[10] = f.mission.start_state[10]
        # the ground is at home (z = 0), as for a real flight; only a path or start below it
        # (flown with --force) moves the built-in vehicle's ground below them
        low = min(min(seg.lowest_point()[1] for seg in f.mission.segments()), s[4])
        ground = 0.0 if low >= 0.0 else low - 1.0
        o = f.opts
        extra = o.sim_extra
        if (
            f.mission.geo is not None and "--home" not in extra
        ):  # the built-in vehicle stands where the plan's home is
            extra = (
                *extra,
                "--home",
                ",".join(repr(float(v)) for v in f.mission.geo.home_lat_lon_alt),
            )
        f.proc = start_sim(
            local_port(f.link.conn),
            (s[0], s[2], s[4], s[10]),
            speed=o.sim_speed,
            loss=o.sim_loss,
            delay_ms=o.sim_delay_ms,
            autopilot=o.autopilot or "builtin",
            ground_z_m=ground,
            signing_key_path=o.signing_key_path,
            extra=extra,
        )
        f.say(f"fly: started the built-in vehicle (pid {f.proc.pid}) at speed {o.sim_speed:g}x")
    log_static(f)


def log_static(f) -> None:
    d = f.design
    f.log.metadata("run", provenance(f.opts.command))
    f.log.metadata(
        "mission",
        {
            "name": f.mission.name,
            "source": f.mission.source,
            "n_segments": f.mission.n_segments,
            "permissible_error_m": f.mission.permissible_error_m,
        },
    )
    meta = {
        "plant": d.plant.name,
        "gain": d.gain,
        "alpha": d.alpha,
        "K": json.dumps(d.K.tolist()),
        "Pi": json.dumps(d.Pi.tolist()),
        "Gamma": json.dumps(d.Gamma.tolist()),
        "L": json.dumps(d.L.tolist()),
        "disturbance_model": f.dm is not None,
    }
    if f.dm is not None:
        meta.update(
            L_d=json.dumps(f.dm.L_d.tolist()),
            estimator_bandwidth_rad_s=json.dumps(f.dm.bandwidth_rad_s.tolist()),
            velocity_bias_bandwidth_rad_s=repr(f.mission.design.velocity_bias_bandwidth_rad_s),
        )
    f.log.metadata("design", meta)
    f.log.metadata("vehicle", {k: repr(v) for k, v in asdict(f.mission.vehicle).items()})
    try:
        with open(f.mission.source, "rb") as fh:
            text = fh.read()
    except OSError:
        text = mission_to_toml(f.mission).encode()
    f.log.attachment("mission.toml", "application/toml", text)
    f.log.attachment(
        "mission_model_frame.toml",
        "application/toml",
        mission_to_toml(f.mission, explicit_construction=False).encode(),
    )
    pts = np.vstack([s.position(np.linspace(s.t_start_s, s.t_end_s, 60)) for s in f.mission.segments()])
    f.log.path_poses(pts)
