"""``gcs-regulator fly``: the regulator loop over MAVLink, with every byte logged to MCAP.

Sequence (each step with a timeout and a clear message): heartbeat → profile → telemetry
at the loop rate → start state → pre-flight check (refuse unless ``--force``) → arm →
stream setpoints, then switch to offboard/guided → play the hybrid exosystem on the
*vehicle's* clock (time_boot_ms) → hover at the final waypoint → hold or land.

The loop is telemetry-driven: each fresh LOCAL_POSITION_NED (with the freshest ATTITUDE)
is one tick: x (model frame, :mod:`frames`), w(t) (closed form), u = u0 − K x + L w on the
attitude-plant design, SET_ATTITUDE_TARGET out.  Nothing re-sends a stale setpoint.
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from dataclasses import dataclass, field

import numpy as np

import gc

from . import frames
from .errors import LinkError, LinkTimeout


@dataclass
class FlyOptions:
    connect: str | None = None
    sim: bool = False
    autopilot: str | None = None
    rate_hz: float = 50.0
    log_path: str | None = None
    force: bool = False
    land: bool = False
    signing_key: bytes | None = None
    signing_key_path: str | None = None
    set_params: bool = False
    hover_s: float = 5.0
    telemetry_timeout_s: float = 0.3
    max_error_m: float = 3.0
    sim_speed: float = 1.0
    sim_loss: float = 0.0
    sim_delay_ms: float = 0.0
    sim_extra: tuple = ()
    heartbeat_timeout_s: float = 15.0
    quiet: bool = False
    plan: bool = False
    lead_in: bool = False


@dataclass
class FlightSummary:
    """What ``fly`` prints at the end (``--json``: these keys); the metrics are
    :class:`~gcs_regulator.metrics.FlightMetrics`, shared with ``replay``."""

    completed: bool
    reason: str
    waypoint_errors_m: list
    max_error_after_dwell_m: float
    rms_error_after_dwell_m: float
    loop_rate_hz: float
    deadline_misses: int
    telemetry_gaps: int
    ticks: int
    latency_p50_ms: float
    latency_p99_ms: float
    jitter_ms: float
    arrival_s: float
    log: str
    autopilot: str
    check_feasible: bool
    dwell_exact_s: list = field(default_factory=list)
    refused: bool = False

    def to_json(self) -> dict:
        from dataclasses import asdict

        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float) and not math.isfinite(v):
                d[k] = None
        return d


def default_log_path(mission_name: str) -> str:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in mission_name)
    os.makedirs("flights", exist_ok=True)
    return os.path.join("flights", f"{stamp}_{safe}.mcap")


def start_sim(port: int, opts: FlyOptions, start_nwu, ground_z: float = 0.0) -> subprocess.Popen:
    """The built-in vehicle as a child process, sending to our loopback port."""
    cmd = [sys.executable, "-m", "sim", "--connect", f"udpout:127.0.0.1:{port}", "--speed", repr(opts.sim_speed),
           "--loss", repr(opts.sim_loss), "--delay-ms", repr(opts.sim_delay_ms), "--quiet",
           "--start", ",".join(repr(float(v)) for v in start_nwu), "--autopilot", opts.autopilot or "builtin", "--ground-z", repr(float(ground_z)), *opts.sim_extra]
    if opts.signing_key_path:
        cmd += ["--signing-key", opts.signing_key_path]
    return subprocess.Popen(cmd, stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)


def stop_process(proc: subprocess.Popen | None, timeout: float = 3.0) -> None:
    if proc is None or proc.poll() is not None:
        return
    proc.terminate()
    try:
        proc.wait(timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout)


class Flight:
    """One flight: owns the link, the log and (with ``--sim``) the vehicle process."""

    def __init__(self, mission, opts: FlyOptions, say=None) -> None:
        from .design import design
        from .plants import make_plant

        self.mission = mission
        self.opts = opts
        self.say = say or (lambda s: print(s, file=sys.stderr, flush=True))
        self.design = design(make_plant("attitude", mission.vehicle), mission.design.gain if mission.design.gain != "paper" else "lqr",
                             poles=mission.design.poles if mission.design.gain == "place" else None)
        if mission.design.plant != "attitude" or mission.design.gain == "paper":
            self.say(f"fly: designing for the attitude plant (what SET_ATTITUDE_TARGET commands), not {mission.design.plant}/{mission.design.gain}")
        self.exo = mission.exosystem()
        self.proc = None
        self.log = None
        self.link = None
        self.profile = None
        from .metrics import new_columns

        self.cols = new_columns()  # the mission/hover ticks, as columns (metrics.COLUMNS)
        self.last_tick: dict | None = None
        self.events: list[str] = []
        self.check = None

    # ------------------------------------------------------------------ setup
    def _open(self):
        from .link.gcs import GroundLink
        from .link.mavlink import local_port
        from .log.writer import FlightLogWriter

        path = self.opts.log_path or default_log_path(self.mission.name)
        self.log = FlightLogWriter(path)
        url = self.opts.connect
        if self.opts.sim:
            url = "udpin:127.0.0.1:0"
        self.link = GroundLink(url, signing_key=self.opts.signing_key, on_message=self._on_message)
        if self.opts.sim:
            s = self.mission.start_or_first_waypoint() if self.mission.start_state is not None else np.zeros(12)
            # the ground goes below both the start and the lowest point of the path
            low = min(min(float(np.min(seg.position(np.linspace(seg.t_start_s, seg.t_end_s, 200))[:, 2])) for seg in self.mission.segments()), s[4], 0.0)
            self.proc = start_sim(local_port(self.link.conn), self.opts, (s[0], s[2], s[4], s[10]), ground_z=low - 1.0)
            self.say(f"fly: started the built-in vehicle (pid {self.proc.pid}) at speed {self.opts.sim_speed:g}x")
        self._log_static()

    def _on_message(self, direction, msg):
        self.log.mavlink(direction, msg)

    def _log_static(self):
        import json

        from .mission_file import mission_to_toml

        d = self.design
        self.log.metadata("mission", {"name": self.mission.name, "source": self.mission.source, "n_segments": self.mission.n_segments,
                                      "permissible_error_m": self.mission.permissible_error_m})
        self.log.metadata("design", {"plant": d.plant.name, "gain": d.gain, "alpha": d.alpha, "K": json.dumps(d.K.tolist()), "Pi": json.dumps(d.Pi.tolist()),
                                     "Gamma": json.dumps(d.Gamma.tolist()), "L": json.dumps(d.L.tolist())})
        from dataclasses import asdict

        self.log.metadata("vehicle", {k: repr(v) for k, v in asdict(self.mission.vehicle).items()})
        try:
            text = open(self.mission.source, "rb").read()
        except OSError:
            text = mission_to_toml(self.mission).encode()
        self.log.attachment("mission.toml", "application/toml", text)
        self.log.attachment("mission_model_frame.toml", "application/toml", mission_to_toml(self.mission, explicit_construction=False).encode())
        pts = np.vstack([s.position(np.linspace(s.t_start_s, s.t_end_s, 60)) for s in self.mission.segments()])
        self.log.path_poses(pts)

    def event(self, kind: str, text: str, t_m: float = float("nan")) -> None:
        self.events.append(f"{kind}: {text}")
        self.log.event(kind, text, t_m)
        self.say(f"fly: {text}")

    # ------------------------------------------------------------------ steps
    def connect_and_check(self):
        from .check import run_check
        from .link import profiles
        from .link.mavlink import mavlink

        link = self.link
        self.say(f"fly: waiting for a vehicle heartbeat on {self.opts.connect or 'the built-in vehicle'} ...")
        hb = link.wait_heartbeat(self.opts.heartbeat_timeout_s)
        if self.opts.autopilot:
            self.profile = profiles.PROFILES[self.opts.autopilot]()
        else:
            self.profile = profiles.detect(hb)
            self.say(f"fly: heartbeat from system {link.target_system}: autopilot id {hb.autopilot} -> profile '{self.profile.name}'")
        self.event("connected", f"vehicle system {link.target_system}/{link.target_component}, autopilot {hb.autopilot}, profile {self.profile.name}")
        self.profile.prepare(link, self.mission.vehicle, self.opts.set_params, self.say)
        for mid in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            link.set_message_interval(mid, self.opts.rate_hz)
        link.wait_for(("ATTITUDE",), timeout=10.0)
        if "LOCAL_POSITION_NED" not in link.latest:
            self.say(f"fly: waiting for a position (LOCAL_POSITION_NED; the {self.profile.name} EKF needs an origin) ...")
        link.wait_for(("LOCAL_POSITION_NED",), timeout=self.profile.position_timeout_s)
        self.speed = self._measure_speed()
        x0 = self.state()
        self.start_state = x0
        self.say(f"fly: start state x={x0[0]:.2f} y={x0[2]:.2f} z={x0[4]:.2f} (NWU m), yaw {math.degrees(x0[10]):.1f} deg; vehicle clock {self.speed:.2f}x wall")
        if self.opts.plan and not self._replan(x0):
            return False
        self.check = run_check(self.mission, self.design, x0)
        from .cli import format_check

        if not self.opts.quiet:
            print(format_check(self.check), file=sys.stderr)
        import json

        self.log.attachment("check.json", "application/json", json.dumps(self.check.to_json()).encode())
        if not self.check.feasible:
            if not self.opts.force:
                self.event("refused", "the pre-flight check says this mission is infeasible from here; not arming (use --force to fly anyway)")
                return False
            self.event("forced", "infeasible mission flown because of --force")
        return True

    def _replan(self, x0) -> bool:
        """``--plan``: retime the mission from the live start state and fly the result."""
        import dataclasses

        from .cli_more import format_plan, plan_comments
        from .mission_file import mission_to_toml
        from .retime import retime

        self.say("fly: planning the fastest feasible timing from the live start state ...")
        r = retime(self.mission, self.design, x0, lead_in=self.opts.lead_in, rate_hz=self.opts.rate_hz)
        if not self.opts.quiet:
            print(format_plan(r, self.mission.source), file=sys.stderr)
        if not r.feasible:
            self.event("refused", f"no feasible timing from here: {r.reason}")
            return False
        src = self.mission.source
        self.mission = dataclasses.replace(r.mission, start_state=x0, source=src)
        self.exo = self.mission.exosystem()
        self.log.attachment("plan.toml", "application/toml", mission_to_toml(self.mission, plan_comments(r, src, 0.10)).encode())
        self.log.attachment("mission_model_frame.toml", "application/toml", mission_to_toml(self.mission).encode())
        self.event("planned", f"flying the retimed mission: {r.total_old_s:.2f} s -> {r.total_new_s:.2f} s")
        return True

    def _measure_speed(self) -> float:
        pos = self.link.latest["LOCAL_POSITION_NED"]
        w0, b0 = self.link.latest_wall["LOCAL_POSITION_NED"], pos.time_boot_ms
        deadline = time.monotonic() + 2.0
        while time.monotonic() < deadline:
            self.link.poll(0.05)
            p = self.link.latest["LOCAL_POSITION_NED"]
            dw = self.link.latest_wall["LOCAL_POSITION_NED"] - w0
            if dw > 0.25 and p.time_boot_ms > b0:
                return (p.time_boot_ms - b0) / 1000.0 / dw
        return 1.0

    def state(self) -> np.ndarray:
        pos = self.link.latest["LOCAL_POSITION_NED"]
        att = self.link.latest["ATTITUDE"]
        return frames.state_from_mavlink((pos.x, pos.y, pos.z), (pos.vx, pos.vy, pos.vz), (att.roll, att.pitch, att.yaw),
                                         (att.rollspeed, att.pitchspeed, att.yawspeed))

    def arm(self):
        from .link.mavlink import mavlink

        self.link.command_ok(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, what="arming")
        self.event("armed", "vehicle armed")

    # ------------------------------------------------------------------ the loop
    def loop(self) -> str:
        """Run the regulator until the mission and the hover are done; returns the end reason.

        The garbage collector is kept out of the ticks: start-up objects are frozen, automatic
        collection is off, and the young generation is collected by hand right after a
        setpoint went out (a full pass mid-flight measured 25–45 ms).
        """
        gc.collect()
        gc.freeze()
        gc.disable()
        try:
            return self._loop()
        finally:
            gc.enable()
            gc.unfreeze()

    def _loop(self) -> str:
        from .link.mavlink import mavlink
        from .metrics import append_tick

        last_gc = time.monotonic()
        link, opts, d, prof = self.link, self.opts, self.design, self.profile
        veh = self.mission.vehicle
        period_ms = 1000.0 / opts.rate_hz
        t_end = float(self.exo.t_jumps_s[-1])
        phase = "prestream"
        phase_t0_ms = None
        t0_ms = None  # vehicle time of mission t = t_1
        last_ms = None
        tick = 0
        last_progress = time.monotonic()
        tau1 = self.check.segments[0].dwell_time_exact_s if self.check else 0.0
        mode_cmd_sent = None
        mode_cmd_first = 0.0
        tries = 0
        hb_at_ack = 1 << 60
        while True:
            link.poll(0.05)
            pos_wall = link.latest_wall.get("LOCAL_POSITION_NED", 0.0)
            pos = link.latest.get("LOCAL_POSITION_NED")
            now = time.monotonic()
            age_s = (now - pos_wall) * self.speed
            if phase == "mission" and age_s > opts.telemetry_timeout_s:
                self._ground_failsafe(f"telemetry lost: position is {age_s:.2f} s old (limit {opts.telemetry_timeout_s:g} s)")
                return "telemetry lost"
            hb = link.heartbeat
            if phase in ("mission", "hover") and link.counts.get("HEARTBEAT", 0) > hb_at_ack and not prof.is_offboard(hb):
                self._ground_failsafe(f"the vehicle left offboard (mode {prof.mode_name(hb)}: its own failsafe?)", command_hold=False)
                return "vehicle left offboard"
            if pos is None or pos.time_boot_ms == last_ms:
                continue
            # ---- one tick
            ms = pos.time_boot_ms
            x = self.state()
            if phase_t0_ms is None:
                phase_t0_ms = ms
            if phase in ("prestream", "switching"):
                t_m = 0.0
            else:
                t_m = (ms - t0_ms) / 1000.0
            w = self.exo(np.array([t_m]))[0]
            j = int(self.exo.segment_index(np.array([t_m]))[0])
            tau = float(self.exo.timer(np.array([t_m]))[0])
            u = d.control(x, w)
            thrust = prof.thrust(float(u[0]), veh)
            q = frames.attitude_setpoint_to_mavlink(float(u[1]), float(u[2]), float(u[3]))
            msg = link.conn.mav.set_attitude_target_encode(ms, link.target_system, link.target_component, 0b00000111, q.tolist(), 0.0, 0.0, 0.0, thrust)
            link.send(msg)
            sent = time.monotonic()
            err = d.plant.C @ x - d.Q @ w
            period = (ms - last_ms) if last_ms is not None else period_ms
            flying = phase in ("mission", "hover")
            latency_ms = (sent - pos_wall) * 1e3
            # a deadline miss: the loop took longer than a period (wall time at the vehicle's
            # clock rate) to answer a sample; a telemetry gap: a sample lost or superseded
            # (vehicle-time interval above 1.5 periods: the link, not the loop)
            miss = flying and latency_ms * self.speed > period_ms
            gap = flying and period > 1.5 * period_ms
            rec = {"tick": tick, "time_boot_ms": ms, "t_mission_s": t_m, "segment": j, "tau": tau, "x": x.tolist(), "w": w.tolist(),
                   "error": err.tolist(), "error_norm_m": float(np.linalg.norm(err)), "position_error_m": float(np.linalg.norm(err[:3])),
                   "u": u.tolist(), "q_wxyz_ned_frd": q.tolist(), "thrust": thrust, "latency_ms": latency_ms,
                   "period_ms": float(period), "deadline_miss": bool(miss), "telemetry_gap": bool(gap), "telemetry_age_ms": age_s * 1e3, "phase": phase}
            self.log.tick(rec)
            self.log.pose(x)
            if phase in ("mission", "hover"):
                append_tick(self.cols, rec)
                self.last_tick = rec
            last_ms = ms
            tick += 1
            if sent - last_gc > 0.5:  # the young generation only, in the slack after a send
                gc.collect(0)
                last_gc = time.monotonic()
            # ---- phase machine
            if phase == "prestream" and (ms - phase_t0_ms) / 1000.0 >= prof.pre_stream_s:
                phase = "switching"
                mode_cmd_first = now
            if phase == "switching" and (mode_cmd_sent is None or now - mode_cmd_sent > 0.5):
                # (re)send the mode switch while streaming; a lost command or ack is retried
                p1, p2, p3 = prof.offboard
                tries = 0 if mode_cmd_sent is None else tries + 1
                link.send(link.conn.mav.command_long_encode(link.target_system, link.target_component, mavlink.MAV_CMD_DO_SET_MODE, tries, p1, p2, p3, 0, 0, 0, 0))
                mode_cmd_sent = now
            elif phase == "switching":
                for a in list(link._acks):
                    if a.command == mavlink.MAV_CMD_DO_SET_MODE:
                        link._acks.remove(a)
                        if a.result != mavlink.MAV_RESULT_ACCEPTED:
                            from .link.gcs import RESULT_NAMES

                            why = f" ({link.statustexts[-1]})" if link.statustexts else ""
                            raise LinkError(f"switch to {prof.name} offboard mode refused: {RESULT_NAMES.get(a.result, a.result)}{why}")
                        hb_at_ack = link.counts.get("HEARTBEAT", 0)
                        t0_ms = ms
                        phase = "mission"
                        self.event("offboard", f"offboard mode accepted; mission clock starts at vehicle time {ms / 1000:.3f} s", 0.0)
                if phase == "switching" and now - mode_cmd_first > 3.0:
                    raise LinkTimeout(f"no COMMAND_ACK for the offboard mode switch within 3 s ({tries + 1} tries)")
            elif phase == "mission":
                if t_m > tau1 + 1.0 and rec["position_error_m"] > opts.max_error_m:
                    self._ground_failsafe(f"tracking error {rec['position_error_m']:.2f} m beyond the limit {opts.max_error_m:g} m", t_m)
                    return "tracking error"
                if t_m >= t_end:
                    phase = "hover"
                    self.event("hover", f"mission complete at t = {t_m:.2f} s; hovering at the final waypoint for {opts.hover_s:g} s", t_m)
            elif phase == "hover" and t_m >= t_end + opts.hover_s:
                return "completed"
            if not opts.quiet and now - last_progress >= 1.0:
                last_progress = now
                rate = self._rate()
                line = f"fly: {phase:9s} seg {min(j + 1, self.mission.n_segments)}/{self.mission.n_segments} t={t_m:7.2f} s |e|={rec['position_error_m']:.4f} m rate {rate:5.1f} Hz"
                if sys.stderr.isatty():
                    print("\r" + line, end="", file=sys.stderr, flush=True)
                else:
                    print(line, file=sys.stderr, flush=True)

    def _rate(self) -> float:
        """Loop rate so far (vehicle time), over the last 100 ticks."""
        recent = self.cols["time_boot_ms"][-100:]
        span = (recent[-1] - recent[0]) / 1000.0 if len(recent) > 1 else 0.0
        return (len(recent) - 1) / span if span > 0 else float("nan")

    def _ground_failsafe(self, why: str, t_m: float = float("nan"), command_hold: bool = True) -> None:
        self.event("failsafe", why + ("; commanding the vehicle's hold mode" if command_hold else ""), t_m)
        if command_hold:
            self.hold()

    def hold(self) -> None:
        from .link.mavlink import mavlink

        p1, p2, p3 = self.profile.hold
        try:
            res = self.link.command(mavlink.MAV_CMD_DO_SET_MODE, p1, p2, p3, timeout=2.0)
            self.event("hold", f"hold mode command: result {res}")
        except LinkTimeout as exc:
            self.event("hold", f"hold mode command not acknowledged: {exc}")

    def land(self) -> None:
        from .link.mavlink import mavlink

        self.link.command_ok(mavlink.MAV_CMD_NAV_LAND, what="landing")
        self.event("land", "landing")
        deadline = time.monotonic() + 60.0 / max(self.speed, 0.1)
        while time.monotonic() < deadline:
            self.link.poll(0.1)
            hb = self.link.heartbeat
            if hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                self.event("disarmed", "landed and disarmed")
                return
        self.event("land", "not disarmed within 60 s of landing")

    # ------------------------------------------------------------------ summary
    def summary(self, reason: str, refused: bool = False) -> FlightSummary:
        from dataclasses import asdict

        from .metrics import TickArrays, flight_metrics

        tau1 = self.check.segments[0].dwell_time_exact_s if self.check else 0.0
        m = flight_metrics(TickArrays.from_columns(self.cols), self.exo.t_jumps_s, tau1, self.mission.permissible_error_m, self.opts.rate_hz)
        return FlightSummary(
            completed=reason == "completed", reason=reason, **asdict(m),
            log=self.log.path if self.log else "", autopilot=self.profile.name if self.profile else "?",
            check_feasible=bool(self.check.feasible) if self.check else False,
            dwell_exact_s=[s.dwell_time_exact_s for s in self.check.segments] if self.check else [], refused=refused)

    def close(self, summary: FlightSummary | None = None) -> None:
        if self.log is not None:
            if summary is not None:
                from .log import schemas

                self.log.json("/flight/summary", schemas.SUMMARY, summary.to_json())
            self.log.close()
        if self.link is not None:
            self.link.close()
        stop_process(self.proc)


def fly(mission, opts: FlyOptions, say=None) -> FlightSummary:
    """Fly ``mission``; the summary says whether it completed.  Link errors propagate."""
    f = Flight(mission, opts, say)
    summary = None
    try:
        f._open()
        if not f.connect_and_check():
            summary = f.summary("refused: infeasible", refused=True)
            return summary
        f.arm()
        try:
            reason = f.loop()
        except KeyboardInterrupt:
            f._ground_failsafe("interrupted (Ctrl-C)")
            reason = "interrupted"
        if reason == "completed":
            if opts.land:
                f.land()
            else:
                f.hold()
        summary = f.summary(reason)
        return summary
    finally:
        if summary is None and f.profile is not None and f.link is not None and f.last_tick is not None:
            try:
                f.hold()
            except Exception:  # noqa: BLE001 - best effort while already failing
                pass
        f.close(summary)
