"""One flight from connect to close: link, log, profile, check gate, arm, loop, hold/land, summary.

Sequence (each step with a timeout and a clear message): heartbeat → profile → telemetry
at the loop rate → start state → pre-flight check (refuse unless ``--force``) → arm →
the loop (:mod:`.loop`, phases in :mod:`.phases`) on the *vehicle's* clock → hold or land.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import sys
import time
from dataclasses import asdict

import numpy as np

from ..verdict.check import finite_or_none
from ..verdict.flown import gust_of
from ..theory.design import flight_design
from ..theory.disturbance import disturbance_model
from ..errors import InputError, LinkError, LinkTimeout
from ..identify.fit import IDENT_BOX_M, identification_mission
from ..link import profiles
from ..link.budget import HEALTH_DOWN_HZ
from ..link.failsafes import fence_box
from ..link.gcs import RESULT_NAMES, GroundLink
from ..link.mavlink import local_port, mavlink
from ..log import schemas
from ..log.live import start_live
from ..log.provenance import provenance
from ..log.writer import FlightLogWriter
from ..verdict.metrics import TickArrays, flight_metrics, new_columns
from ..mission.toml_file import mission_to_toml
from .guards import Fence, Guards, default_abort_error_m
from .options import FlyOptions
from .handover import Interrupted, Watchdog, hand_over, signals_raise
from .loop import run_loop
from .state import vehicle_state
from .phases import PhaseLimits
from . import airborne, gate, linkplan
from .summary import FlightSummary
from .whereabouts import landed_state, place_geodetic
from .simproc import child_failure, start_sim, stop_process


#: a stack not yet ready (PX4 right after boot: its preflight checks) answers an arm with
#: TEMPORARILY_REJECTED: asked again once a second for this long (wall s) before giving up
ARM_RETRY_S = 20.0
#: the vehicle's health reports the guards read (fly.guards): (message id, Hz), the streams and
#: rates the link budget counts (link.budget.HEALTH_DOWN_HZ, their one owner)
HEALTH_STREAMS = tuple((getattr(mavlink, f"MAVLINK_MSG_ID_{name}"), hz) for name, hz in HEALTH_DOWN_HZ)


def default_log_path(mission_name: str) -> str:
    stamp = time.strftime("%Y%m%dT%H%M%SZ", time.gmtime())
    safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in mission_name)
    os.makedirs("flights", exist_ok=True)
    return os.path.join("flights", f"{stamp}_{safe}.mcap")


class Flight:
    """One flight: owns the link, the log and (with ``--sim``) the vehicle process."""

    def __init__(self, mission, opts: FlyOptions, say=None) -> None:
        if opts.max_error_m is None:
            opts = dataclasses.replace(opts, max_error_m=default_abort_error_m(mission.permissible_error_m))
        if (
            opts.identify
        ):  # the manoeuvre in hover at the first waypoint, inside a 1 m box, instead of the mission
            mission = identification_mission(mission)
            opts = dataclasses.replace(opts, max_error_m=min(opts.max_error_m, IDENT_BOX_M), plan=False)
        self.mission = (
            mission.in_vehicle_frame()
        )  # flown in the vehicle's local frame: [mission] origin_m applied
        self.opts = opts
        self.say = say or (lambda s: print(s, file=sys.stderr, flush=True))
        self.design = flight_design(mission.vehicle, mission.design.gain, mission.design.poles)
        if mission.design.plant != "attitude" or mission.design.gain == "paper":
            self.say(
                f"fly: designing for the attitude plant (what SET_ATTITUDE_TARGET commands), not {mission.design.plant}/{mission.design.gain}"
            )
        self.dm = (
            disturbance_model(self.design, mission.design.estimator_bandwidth_rad_s)
            if opts.disturbance_model
            else None
        )
        self.d_hat = np.zeros(3)
        self.exo = self.mission.exosystem()
        self.proc = None
        self.log = None
        self.live = None
        self.link = None
        self.profile = None
        self.phases = None
        self.speed = 1.0
        self.cols = new_columns()  # the mission/hover ticks, as columns (metrics.COLUMNS)
        self.last_tick: dict | None = None
        self.clipped_ticks = (
            0  # mission/hover ticks with a setpoint clipped to the tilt limit or the thrust range
        )
        self.events: list[str] = []
        self.check = None
        self.budget = None  # link.budget.Budget: the loop rate the link carries (linkplan.plan)
        self.stream_keeper = None  # link.streams.StreamKeeper while the loop runs
        self.watchdog = Watchdog()  # the GCS heartbeat goes out while the loop ticks (handover)
        self.failsafe: dict | None = None  # the stack's failsafe parameters as flown
        self.exit_action: dict | None = None  # the safe mode handed over to on the way out
        self.aborted: str | None = None  # the guard (or ground failsafe) that ended the flight
        self.guards: Guards | None = None
        self.refusal = "refused: infeasible"  # why connect_and_check said no
        self.signals = None  # handover._Signals while fly() runs: the loop reads its flag
        self.start_landed_state: int | None = (
            None  # EXTENDED_SYS_STATE landed_state at connect (None: not reported)
        )
        self.takeoff = None  # the regulator's take-off climb (a Mission) for a ground start
        self.armed_ms: int | None = None
        self.lead_in_s: float | None = None
        self.takeoff_plan = (
            None  # (measured hover state, worker thread, its result) while the lead-in is checked
        )
        # the loop delay predicted over (predictor.LoopPredictor; 0: none, always for position setpoints)
        delay = (
            opts.loop_delay_ms / 1000.0
            if opts.loop_delay_ms is not None
            else self.mission.vehicle.loop_delay_s
        )
        self.loop_delay_s = delay if opts.setpoints == "attitude" else 0.0

    # ------------------------------------------------------------------ setup
    def open(self) -> None:
        """Open the log and the link; with ``--sim`` start the built-in vehicle."""
        path = self.opts.log_path or default_log_path(self.mission.name)
        if self.opts.live is not None:
            self.live = start_live(*self.opts.live)
            self.say(
                f"fly: live view on {self.live.url} (Foxglove: Open connection -> Foxglove WebSocket; layout docs/foxglove/layout.json)"
            )
        try:
            self.log = FlightLogWriter(path, live=self.live)
        except OSError as exc:
            raise InputError(f"--log {path}: cannot write it ({exc.strerror})") from None
        url = "udpin:127.0.0.1:0" if self.opts.sim else self.opts.connect
        self.link = GroundLink(
            url, source_system=self.opts.sysid, signing_key=self.opts.signing_key, on_message=self.log.mavlink
        )
        self.link.alive = self.watchdog.alive
        self.link.start_heartbeat()  # 2 Hz from connect to close, whatever the flight is doing
        if self.opts.sim:
            # on the ground at home, as a real flight; --sim-start air: the mission's start state
            s = self.mission.start_or_first_waypoint() if self.opts.sim_start == "air" else np.zeros(12)
            if self.opts.sim_start != "air" and self.mission.start_state is not None:
                s[10] = self.mission.start_state[10]
            # the ground is at home (z = 0), as for a real flight; only a path or start below it
            # (flown with --force) moves the built-in vehicle's ground below them
            low = min(min(seg.lowest_point()[1] for seg in self.mission.segments()), s[4])
            ground = 0.0 if low >= 0.0 else low - 1.0
            o = self.opts
            extra = o.sim_extra
            if (
                self.mission.geo is not None and "--home" not in extra
            ):  # the built-in vehicle stands where the plan's home is
                extra = (
                    *extra,
                    "--home",
                    ",".join(repr(float(v)) for v in self.mission.geo.home_lat_lon_alt),
                )
            self.proc = start_sim(
                local_port(self.link.conn),
                (s[0], s[2], s[4], s[10]),
                speed=o.sim_speed,
                loss=o.sim_loss,
                delay_ms=o.sim_delay_ms,
                autopilot=o.autopilot or "builtin",
                ground_z_m=ground,
                signing_key_path=o.signing_key_path,
                extra=extra,
            )
            self.say(f"fly: started the built-in vehicle (pid {self.proc.pid}) at speed {o.sim_speed:g}x")
        self._log_static()

    def _log_static(self) -> None:
        d = self.design
        self.log.metadata("run", provenance(self.opts.command))
        self.log.metadata(
            "mission",
            {
                "name": self.mission.name,
                "source": self.mission.source,
                "n_segments": self.mission.n_segments,
                "permissible_error_m": self.mission.permissible_error_m,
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
            "disturbance_model": self.dm is not None,
        }
        if self.dm is not None:
            meta.update(
                L_d=json.dumps(self.dm.L_d.tolist()),
                estimator_bandwidth_rad_s=json.dumps(self.dm.bandwidth_rad_s.tolist()),
                velocity_bias_bandwidth_rad_s=repr(self.mission.design.velocity_bias_bandwidth_rad_s),
            )
        self.log.metadata("design", meta)
        self.log.metadata("vehicle", {k: repr(v) for k, v in asdict(self.mission.vehicle).items()})
        try:
            with open(self.mission.source, "rb") as fh:
                text = fh.read()
        except OSError:
            text = mission_to_toml(self.mission).encode()
        self.log.attachment("mission.toml", "application/toml", text)
        self.log.attachment(
            "mission_model_frame.toml",
            "application/toml",
            mission_to_toml(self.mission, explicit_construction=False).encode(),
        )
        pts = np.vstack(
            [s.position(np.linspace(s.t_start_s, s.t_end_s, 60)) for s in self.mission.segments()]
        )
        self.log.path_poses(pts)

    def event(self, kind: str, text: str, t_m: float = float("nan")) -> None:
        self.events.append(f"{kind}: {text}")
        self.log.event(kind, text, t_m)
        if not self.opts.quiet and sys.stderr.isatty():
            print(
                "\r\033[K", end="", file=sys.stderr
            )  # the progress line (\r-updated on a terminal) ends first
        self.say(f"fly: {text}")

    # ------------------------------------------------------------------ steps
    def connect_and_check(self) -> bool:
        """Heartbeat, profile, telemetry, start state, check; False when the check refuses."""
        # long: the flight's set-up steps in the order they must happen, each with its own failure message
        link = self.link
        self.say(f"fly: waiting for a vehicle heartbeat on {self.opts.connect or 'the built-in vehicle'} ...")
        hb = self._wait_heartbeat()
        if self.opts.autopilot:
            self.profile = profiles.PROFILES[self.opts.autopilot]()
        else:
            self.profile = profiles.detect(hb)
            self.say(
                f"fly: heartbeat from system {link.target_system}: autopilot id {hb.autopilot} -> profile '{self.profile.name}'"
            )
        self.event(
            "connected",
            f"vehicle system {link.target_system}/{link.target_component}, autopilot {hb.autopilot}, profile {self.profile.name}",
        )
        if not linkplan.plan(self):
            return False
        self.profile.prepare(link, self.mission.vehicle, self.opts.set_params, self.say)
        if self.opts.vehicle_file is None and not self.opts.identify and not self.opts.sim:  # (a real stack)
            assumed = self.mission.assuming_unidentified(self.profile.name)
            if assumed is not self.mission:
                self.mission = assumed
                name = "".join(c if c.isalnum() else "_" for c in self.mission.name)
                self.say(
                    f"fly: no vehicle file: the check assumes an unidentified {self.profile.name} vehicle (its SITL's calm-air "
                    f"estimate noise and gusts). Identify yours: `gcs-regulator fly {self.mission.source} --identify ...`, then "
                    f"`gcs-regulator identify LOG -o vehicles/{name}_{self.profile.name}.toml`, and fly with --vehicle"
                )
        if self.mission.geo is not None:
            self._wait_for_position()  # (a stack has its home once its EKF has an origin)
            self.mission = place_geodetic(self.mission, link, self.opts.max_home_distance_m, self.event)
            self.exo = self.mission.exosystem()
        if not self._failsafes():
            return False
        airborne.compare_inner_loop(self)
        for mid in (mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, mavlink.MAVLINK_MSG_ID_ATTITUDE):
            link.set_message_interval(mid, self.opts.rate_hz)
        # what the estimator guard reads, faster than the stacks' defaults (the built-in vehicle's
        # generic face streams them at 1 Hz of its own time already; a stack without one says no)
        for mid, hz in HEALTH_STREAMS if self.profile.name != "builtin" else ():
            try:
                link.command(mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, mid, 1e6 / hz, timeout=1.0)
            except LinkTimeout:
                pass
        link.wait_for(("ATTITUDE",), timeout=10.0)
        self._wait_for_position()
        self.speed = self._measure_speed()
        x0 = vehicle_state(link)
        self.start_state = x0
        # the certified box: the constant disturbances and the gusts on top of them
        self.guards = Guards(
            self._fence(x0),
            np.asarray(self.mission.design.disturbance_m_s2, float)
            + np.asarray(gust_of(self.mission), float),
        )
        self.start_landed_state = landed_state(link)
        self.say(
            f"fly: start state x={x0[0]:.2f} y={x0[2]:.2f} z={x0[4]:.2f} (NWU m), yaw {math.degrees(x0[10]):.1f} deg; vehicle clock {self.speed:.2f}x wall"
        )
        return gate.preflight(self, x0)

    def _failsafes(self) -> bool:
        """The stack's own failsafes for ``--on-loss`` (set with ``--set-params`` or on the
        built-in vehicle fly starts, read back; docs/safety.md); False when they would leave the
        vehicle flying with no ground station and ``--accept-unsafe-failsafe`` is not given."""
        o = self.opts
        fs = self.profile.configure_failsafes(self.link, o.on_loss, o.set_params or o.sim, self.say)
        fs["policy"] = o.on_loss
        fs["accepted_unsafe"] = bool(fs["unsafe"] and o.accept_unsafe_failsafe)
        self.failsafe = fs
        self.log.metadata("failsafe", {k: json.dumps(v) for k, v in fs.items()})
        if fs["unsafe"] is None:
            listed = ", ".join(f"{k} {v:g}" for k, v in fs["parameters"].items())
            self.say(f"fly: failsafes for --on-loss {o.on_loss}: {listed}")
            return True
        if o.accept_unsafe_failsafe:
            self.event(
                "warning", f"{self.profile.name} {fs['unsafe']}; flown because of --accept-unsafe-failsafe"
            )
            return True
        self.event(
            "refused",
            f"{self.profile.name} {fs['unsafe']}: not arming (--set-params sets the failsafes for --on-loss "
            f"{o.on_loss}; --accept-unsafe-failsafe flies anyway)",
        )
        self.refusal = f"refused: unsafe failsafe ({fs['unsafe']})"
        return False

    def _fence(self, x0) -> Fence:
        """The box the guards keep the vehicle in: the mission's path, its start and home, grown
        by ``--fence-margin-m``; with ``--set-params`` the stack's own fence is set around it."""
        pts = [s.position(np.linspace(s.t_start_s, s.t_end_s, 60)) for s in self.mission.segments()]
        pts.append(np.array([[x0[0], x0[2], x0[4]], [0.0, 0.0, 0.0]]))
        fence = Fence.around(np.vstack(pts), self.opts.fence_margin_m, self.mission.min_clearance_m)
        if self.opts.set_params:
            settings = self.profile.fence_settings(self.opts.on_loss, *fence_box(fence.lo_m, fence.hi_m))
            self.failsafe["parameters"].update(
                self.profile.apply_settings(self.link, settings, True, self.say)
            )
            if settings:
                listed = ", ".join(f"{st.name} {self.failsafe['parameters'][st.name]:g}" for st in settings)
                self.say(f"fly: the {self.profile.name} fence: {listed}")
                self.log.metadata("failsafe", {k: json.dumps(v) for k, v in self.failsafe.items()})
        box = {"lo_m": json.dumps(fence.lo_m), "hi_m": json.dumps(fence.hi_m), "floor_m": repr(fence.floor_m)}
        self.log.metadata("fence", box)
        return fence

    def checked_lead_in(self, x0, rate_hz: float | None = None):
        """See :func:`.gate.checked_lead_in`."""
        return gate.checked_lead_in(self, x0, rate_hz)

    def phase_limits(self) -> PhaseLimits:
        """The phases' limits for the exosystem flown now (the mission's: its end and first dwell)."""
        tau1, climb = (
            (self.check.segments[0].dwell_time_exact_s if self.check else 0.0),
            (self.takeoff.duration_s if self.takeoff is not None else 0.0),
        )
        exo = self.mission.exosystem()  # the hover lasts at least its turn-back to the final waypoint
        return PhaseLimits(
            float(exo.t_jumps_s[-1]),
            max(self.opts.hover_s, exo.back_s),
            tau1,
            self.opts.max_error_m,
            takeoff_climb_s=climb,
        )

    def begin_mission(self, ms: int) -> bool | None:
        """At the take-off's steady hover: see :func:`.airborne.begin_mission`."""
        return airborne.begin_mission(self, ms)

    def _wait_heartbeat(self):
        """The vehicle's first HEARTBEAT; with ``--sim`` the child is watched meanwhile, so its
        own error (a bad ``--sim-args``) is reported at once, not after the timeout."""
        deadline = time.monotonic() + self.opts.heartbeat_timeout_s
        while True:
            why = child_failure(self.proc)
            if why is not None:
                raise LinkError(why)
            try:
                return self.link.wait_heartbeat(min(0.5, max(deadline - time.monotonic(), 0.01)))
            except LinkTimeout:
                if time.monotonic() >= deadline:
                    raise LinkTimeout(
                        f"no vehicle heartbeat on {self.opts.connect or 'the built-in vehicle'} within "
                        f"{self.opts.heartbeat_timeout_s:g} s (--heartbeat-timeout)"
                    ) from None

    def _wait_for_position(self) -> None:
        if "LOCAL_POSITION_NED" not in self.link.latest:
            self.link.set_message_interval(mavlink.MAVLINK_MSG_ID_LOCAL_POSITION_NED, self.opts.rate_hz)
            self.say(
                f"fly: waiting for a position (LOCAL_POSITION_NED; the {self.profile.name} EKF needs an origin) ..."
            )
        self.link.wait_for(("LOCAL_POSITION_NED",), timeout=self.profile.position_timeout_s)

    def _measure_speed(self) -> float:
        """The vehicle clock's rate against the wall clock (1 for a real vehicle)."""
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

    def arm(self) -> None:
        hb = self.link.heartbeat
        if hb is not None and hb.custom_mode in self.profile.not_armable_modes:
            self.say(
                f"fly: the vehicle is in {self.profile.mode_name(hb)}, which does not arm: switching mode first"
            )
            self.link.command_ok(
                mavlink.MAV_CMD_DO_SET_MODE, *self.profile.armable_mode, what="the mode to arm in"
            )
        deadline, told = time.monotonic() + ARM_RETRY_S, False
        while (res := self.link.command(mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1, timeout=3.0)) != (
            mavlink.MAV_RESULT_ACCEPTED
        ):
            says = f" (vehicle says: {self.link.last_statustext()})" if self.link.statustexts else ""
            if res != mavlink.MAV_RESULT_TEMPORARILY_REJECTED or time.monotonic() > deadline:
                raise LinkError(f"arming refused: {RESULT_NAMES.get(res, res)}{says}")
            if not told:
                self.say(f"fly: arming temporarily rejected{says}; asking again for up to {ARM_RETRY_S:g} s")
                told = True
            self.link.poll(1.0)
        pos = self.link.latest.get("LOCAL_POSITION_NED")
        self.armed_ms = pos.time_boot_ms if pos is not None else None
        self.event("armed", "vehicle armed")

    def recent_rate_hz(self) -> float:
        """Loop rate so far (vehicle time), over the last 100 flying ticks."""
        recent = self.cols["time_boot_ms"][-100:]
        span = (recent[-1] - recent[0]) / 1000.0 if len(recent) > 1 else 0.0
        return (len(recent) - 1) / span if span > 0 else float("nan")

    def ground_failsafe(self, why: str, t_m: float = float("nan")) -> None:
        """A guard ended the flight: recorded; the handover (:func:`fly`) puts the vehicle in the
        policy's safe mode."""
        self.aborted = why
        self.event("failsafe", f"{why}; handing the vehicle over to --on-loss {self.opts.on_loss}", t_m)

    def end(self, reason: str, signals=None) -> None:
        """Hand the vehicle over (nothing when it is not armed): at a completed mission to LAND
        with ``--land``, ``land_at_end`` or ``--on-loss land`` (then wait for the touch-down), else
        to the policy's mode."""
        land = reason == "completed" and (self.opts.land or self.mission.land_at_end)
        self.exit_action = hand_over(self, reason, signals, policy="land" if land else None)
        if (
            reason == "completed"
            and self.exit_action is not None
            and self.exit_action.get("confirmed")
            and self.exit_action.get("policy") == "land"
        ):
            self.wait_disarmed()

    def wait_disarmed(self, timeout_s: float = 60.0) -> None:
        """Wait (the heartbeat kept going) until the vehicle disarms after a landing."""
        deadline = time.monotonic() + timeout_s / max(self.speed, 0.1)
        while time.monotonic() < deadline:
            self.watchdog.feed()
            self.link.poll(0.1)
            hb = self.link.heartbeat
            if hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
                self.event("disarmed", "landed and disarmed")
                return
        self.event("land", f"not disarmed within {timeout_s:g} s of landing")

    # ------------------------------------------------------------------ summary
    def summary(self, reason: str, refused: bool = False) -> FlightSummary:
        tau1 = self.check.segments[0].dwell_time_exact_s if self.check else 0.0
        m = flight_metrics(
            TickArrays.from_columns(self.cols),
            self.exo.t_jumps_s,
            tau1,
            self.mission.permissible_error_m,
            self.opts.rate_hz,
        )
        return FlightSummary(
            completed=reason == "completed",
            reason=reason,
            **asdict(m),
            log=self.log.path if self.log else "",
            autopilot=self.profile.name if self.profile else "?",
            check_feasible=bool(self.check.feasible) if self.check else False,
            dwell_exact_s=[s.dwell_time_exact_s for s in self.check.segments] if self.check else [],
            refused=refused,
            dwell_robust_s=[finite_or_none(s.verdict_dwell_s) for s in self.check.segments]
            if self.check
            else [],
            setpoints=self.opts.setpoints,
            clipped_ticks=self.clipped_ticks,
            disturbance_model=self.dm is not None and self.opts.setpoints == "attitude",
            d_hat_final_m_s2=[float(v) for v in self.d_hat],
            started_on_ground=bool(self.phases.on_ground) if self.phases else False,
            takeoff_s=self.phases.takeoff_s if self.phases else None,
            lead_in_s=self.lead_in_s,
            loop_delay_s=self.loop_delay_s,
            live_url=self.live.url if self.live else None,
            live_error=self.log.live_error if self.log else None,
            foreign_datagrams=self.link.peer_lock.foreign_datagrams if self.link else 0,
            foreign_peers=self.link.peer_lock.foreign_peers if self.link else 0,
            failsafe=self.failsafe,
            exit_action=self.exit_action,
            aborted=self.aborted,
            heartbeats_withheld=self.link.heartbeats_withheld if self.link else 0,
            disturbance_outside_box_s=self.guards.outside_box_s if self.guards else 0.0,
            **self._link_fields(),
        )

    def _link_fields(self) -> dict:
        b = self.budget
        return dict(
            link_capacity_bps=b.capacity_bps if b else None,
            link_needed_bps=round(b.needed_bps, 1) if b else None,
            loop_rate_planned_hz=b.planned_hz if b else None,
            link=b.link.what if b else None,
            sysid=self.opts.sysid,
            stray_replies=self.link.stray_replies if self.link else 0,
            stream_reasserts=(self.stream_keeper.reasserts + self.stream_keeper.late_requests)
            if self.stream_keeper
            else 0,
            sysid_clash=self.link.sysid_clash if self.link else None,
        )

    def close(self, summary: FlightSummary | None = None) -> None:
        """Write the summary into the log, close log and link, stop the built-in vehicle.

        The log's own failure (a write that failed mid-flight) lands in ``summary.log_error``."""
        try:
            if self.log is not None:
                if summary is not None:
                    self.log.json("/flight/summary", schemas.SUMMARY, summary.to_json())
                self.log.close()
                if summary is not None:
                    summary.log_error = self.log.log_error
        finally:
            if self.link is not None:
                self.link.close()
            if self.live is not None:
                self.live.close()
            stop_process(self.proc)


def fly(mission, opts: FlyOptions, say=None) -> FlightSummary:
    """Fly ``mission``; the summary says whether it completed.  Every way out once armed — the
    end, a guard, Ctrl-C, SIGTERM, SIGHUP, a link error, an exception — hands the vehicle over
    to the ``--on-loss`` policy's safe mode (:func:`.handover.hand_over`) before the error, if
    any, propagates (link errors carry the summary as ``exc.summary``)."""
    f = Flight(mission, opts, say)
    summary = None
    with signals_raise() as signals:
        f.signals = signals
        try:
            failure = None
            try:
                f.open()
                if not f.connect_and_check() or not linkplan.alone(f):
                    summary = f.summary(f.refusal, refused=True)
                    return summary
                f.arm()
                reason = run_loop(f)
            except Interrupted as exc:
                reason = f"interrupted ({exc.signame})"
            except KeyboardInterrupt:
                reason = "interrupted (SIGINT)"
            except (LinkError, LinkTimeout) as exc:
                reason, failure = f"link error: {exc}", exc
            except Exception as exc:  # a bug, or bad input found late: hand over, then let it out
                reason, failure = f"error: {type(exc).__name__}: {exc}", exc
            f.end(reason, signals)
            summary = f.summary(reason)
            if failure is not None:
                failure.summary = summary  # what was flown until it failed (fly --json prints it)
                raise failure
            return summary
        finally:
            f.close(summary)
