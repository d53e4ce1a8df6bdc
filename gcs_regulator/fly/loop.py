"""The regulator loop: one tick per fresh LOCAL_POSITION_NED — drain, estimate, control, send, log.

Each tick: the state x in the model frame (:mod:`gcs_regulator.theory.frames`), the exosystem's
w(t) in closed form, the disturbance estimate d̂ (:class:`~gcs_regulator.theory.disturbance.DisturbanceObserver`,
held while not flying or at an input limit), u = u0 − K x + L w + L_d d̂ (eq. (16)–(18) with
L = Γ + K Π; docs/theory.md §7), the attitude setpoint and thrust in the stack's meaning,
one SET_ATTITUDE_TARGET out.  With a loop delay τ the regulator answers the state predicted
at t + τ (:class:`~gcs_regulator.verdict.predictor.LoopPredictor`) with w(t + τ) — when its setpoint
acts (docs/theory.md §7c); the log keeps the measured x and the error at t.  Nothing re-sends a
stale setpoint.  The phases (:mod:`.phases`) decide when the mission clock runs and ends.
"""

from __future__ import annotations

import gc
import sys
import time
from contextlib import contextmanager

import numpy as np

from ..theory import frames
from ..theory.disturbance import DisturbanceObserver, VelocityBiasEstimator, control, model_acceleration
from ..theory.known_drag import known_drag
from ..link.mavlink import mavlink
from ..link.budget import HEALTH_DOWN_HZ
from ..link.streams import StreamKeeper
from ..verdict.metrics import append_tick
from ..identify.manoeuvre import excitation
from ..theory.model import lift_factor, tilt_angle
from ..verdict.predictor import LoopPredictor
from .brake import Brake, TickHistory, gps_velocity
from .guards import HEALTH_REPORTS, HEALTH_STALE_S
from .phases import Phases
from .state import measured_state, started_on_ground

#: the young generation is collected by hand this often (s of wall time), after a send
GC_PERIOD_S = 0.5
#: SET_POSITION_TARGET_LOCAL_NED: position, velocity, acceleration and yaw used; yaw rate ignored
POSITION_TYPE_MASK = 2048


#: beyond this tilt (rad) the linear model the observer predicts with is off by more than
#: the disturbances it should see (1 − cos 15° = 3.4 % of the thrust): the estimate is held
LINEAR_TILT_RAD = float(np.radians(15.0))
#: the vehicle has left the ground (or pad) it started on once it is this far (m) from its
#: start height or moves vertically this fast (m/s): until then the estimate is held
LIFTOFF_M = 0.1
LIFTOFF_M_S = 0.1


def clip_tilt(u, tilt_limit_rad: float) -> tuple[np.ndarray, bool]:
    """The attitude setpoint with its tilt (roll and pitch together) scaled back to the limit,
    and whether it had to be."""
    tilt = float(np.hypot(u[1], u[2]))
    if tilt <= tilt_limit_rad:
        return u, False
    out = np.array(u, float)
    out[1:3] *= tilt_limit_rad / tilt
    return out, True


@contextmanager
def garbage_held():
    """The garbage collector kept out of a flight: one full pass on entry — before arming, while
    no failsafe counts the ground station's heartbeat: a pass over a large heap (a notebook's, a
    test session's) takes a good part of a second and holds the interpreter the heartbeat thread
    needs, and after arming that silence is a GCS loss to the stack — then the survivors frozen
    and automatic collection off until the flight ends; the loop collects the young generation
    by hand right after a setpoint went out (a full pass mid-flight measured 25–45 ms)."""
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.enable()
        gc.unfreeze()


def run_loop(flight) -> str:
    """Run the regulator until the mission and the hover are done; returns the end reason (inside
    :func:`garbage_held`)."""
    signals = flight.signals
    if signals is not None:
        signals.raise_ok = False  # a signal sets a flag the loop reads (fly.handover)
    try:
        return _loop(flight)
    finally:
        if signals is not None:
            signals.raise_ok = True


#: the telemetry-loss limit is vehicle time (``--telemetry-timeout``), but never shorter than this
#: much wall time (s): at ``--sim-speed 4`` 0.3 s of vehicle time is 75 ms of wall time, within
#: the scheduling hiccups of a loaded 2-core machine
STALE_WALL_FLOOR_S = 0.25
#: the regulator's take-off hover is steady once the position error is below the mission's ε_s
#: (and this, m) and the speed below STEADY_M_S (m/s), for a second: the disturbance estimate
#: has converged by then, so the lead-in starts clean
STEADY_M = 0.05
STEADY_M_S = 0.1
#: the phases the telemetry guard watches: from the spool-up on, every phase the regulator flies
AIRBORNE_PHASES = ("spool-up", "takeoff", "mission", "hover")


def guard(flight, x, d_hat, phase: str, airborne: bool) -> str | None:
    """The flight's guards (:mod:`.guards`) and the flight log's health: the fault that ends it."""
    if flight.log.log_error:
        return f"the flight log failed: {flight.log.log_error}"
    if flight.guards is None or phase in ("prestream", "switching"):
        return None
    link, now = flight.link, time.monotonic()
    ages = {k: now - link.latest_wall[k] for k in HEALTH_REPORTS if k in link.latest_wall}
    fault = flight.guards.check(
        link.latest, (x[0], x[2], x[4]), d_hat, phase, airborne, ages, loss=link.measured_loss()
    )
    while flight.guards.warnings:
        flight.event("warning", flight.guards.warnings.pop(0))
    return fault


class Sample:
    """One tick's values, stage to stage (vehicle time ``ms``; model frame)."""

    __slots__ = (
        "ms", "pos_wall", "now", "age_s", "x", "att_age_s", "phase", "t_m", "w", "j", "tau", "tilt", "frozen",
        "x_c", "w_c", "u_raw", "u", "q", "thrust", "body_n", "sent",
    )  # fmt: skip


class Loop:
    """The regulator loop's state and its stages, one tick through each in turn:
    :meth:`wait` (a fresh position, or why the loop must stop), :meth:`measure`,
    :meth:`estimate`, :meth:`control`, :meth:`actuate`, :meth:`record`, :meth:`judge`."""

    def __init__(self, flight) -> None:
        self.flight = flight
        link, opts, d, prof = flight.link, flight.opts, flight.design, flight.profile
        self.link, self.opts, self.d, self.prof = link, opts, d, prof
        self.veh = flight.mission.vehicle
        self.period_ms = 1000.0 / opts.rate_hz
        self.position_mode = opts.setpoints == "position"
        first_height_m = float(flight.mission.exosystem()(np.array([0.0]))[0][8])
        self.regulator_takeoff = flight.takeoff is not None
        self.phases = Phases(
            link,
            prof,
            flight.phase_limits(),
            flight.event,
            on_ground=started_on_ground(flight.start_state, flight.start_landed_state),
            takeoff_altitude_m=first_height_m - float(flight.start_state[4])
            if self.position_mode and prof.name == "ardupilot"
            else None,
            armed_ms=flight.armed_ms,
            on_hover=flight.begin_mission if self.regulator_takeoff else None,
        )
        flight.phases = self.phases
        # the observer predicts with the design's own linear model and the vehicle's known quadratic
        # drag: then a constant residual is exactly what L_d cancels (the internal model principle),
        # other nonlinear effects included
        estimating = (
            flight.dm is not None and not self.position_mode
        )  # the autopilot's own control needs neither
        self.predictor = LoopPredictor.for_design(d, flight.loop_delay_s) if flight.loop_delay_s > 0 else None
        self.delay_ms = flight.loop_delay_s * 1000.0
        self.observer = (
            DisturbanceObserver(
                flight.dm,
                model_acceleration(d),
                held_input=self.predictor.mean_input if self.predictor else None,
            )
            if estimating
            else None
        )
        self.drag = known_drag(d) if not self.position_mode else None  # the quadratic drag, fed forward (§7d)
        self.p_design = d.plant.vehicle.as_array()
        if self.drag is not None:
            flight.say(
                f"fly: the vehicle's quadratic drag ({d.plant.vehicle.drag_quadratic_n_s2_m2:g} N/(m/s)^2) is fed "
                "forward along the reference (docs/theory.md section 7d)"
            )
        self.velocity_bias = (
            VelocityBiasEstimator(flight.mission.design.velocity_bias_bandwidth_rad_s) if estimating else None
        )
        self.d_hat = np.zeros(3)
        self.was_saturated = False
        self.airborne = False  # latched once the vehicle has left the height it started at
        self.z_start = float(flight.start_state[4])
        #: the ground the vehicle took off from (the brake's descent ends above it; None: started in the air)
        self.ground_z_m = self.z_start if self.phases.on_ground else None
        self.last_gc = self.last_progress = time.monotonic()
        self.last_ms = None
        self.tick = 0
        # a lost position ends the flight after a brake on the model's dead reckoning (fly.brake)
        self.history = TickHistory(opts.rate_hz, flight.speed)
        self.brake: Brake | None = None
        self.last_gps = None  # the GPS_RAW_INT of the last tick (its receiver velocity starts the reckoning)
        # another station's stream request (MAVProxy: every 15 s) resets the loop's rates: asked again
        flight.stream_keeper = self.keeper = StreamKeeper(
            link,
            ("LOCAL_POSITION_NED", "ATTITUDE"),
            opts.rate_hz,
            speed=flight.speed,
            on_reassert=self._slow_streams,
            # the estimator guard's reports too (the built-in vehicle's plain face streams its own)
            health=HEALTH_DOWN_HZ if prof.name != "builtin" else (),
            on_silent=self._silent_health,
        )

    def _slow_streams(self, slow) -> None:
        got = ", ".join(f"{n} at {hz:.1f} Hz" for n, hz in slow)
        self.flight.event(
            "link",
            f"telemetry slowed ({got}, asked {self.opts.rate_hz:g} Hz; another station's stream request?): "
            f"asked again (time {self.keeper.reasserts})",
        )

    def _silent_health(self, name: str, silent_s: float) -> None:
        self.flight.event(
            "link",
            f"{name} silent for {silent_s:.1f} s (another station's stream request?): asked again; "
            f"silent for {HEALTH_STALE_S:g} s it ends the flight",
        )

    # ---- the stages
    def wait(self, s: Sample) -> str | None:
        """Drain the link; why the loop must stop (a signal, stale telemetry, the vehicle out of
        offboard), else None with ``s.ms`` the fresh position's time (None: nothing new yet)."""
        flight, link, phases = self.flight, self.link, self.phases
        s.ms = None
        if flight.signals is not None and flight.signals.interrupted:
            return f"interrupted ({flight.signals.interrupted})"
        link.poll(0.05)  # (it sends the ground station's 2 Hz HEARTBEAT, between ticks)
        s.pos_wall = link.latest_wall.get("LOCAL_POSITION_NED", 0.0)
        pos = link.latest.get("LOCAL_POSITION_NED")
        s.now = time.monotonic()
        self.keeper.check(s.now, s.now - s.pos_wall)
        s.age_s = (s.now - s.pos_wall) * flight.speed
        phases.drop_late_acks()
        if (
            phases.phase in AIRBORNE_PHASES
            and s.age_s > self.opts.telemetry_timeout_s
            and s.now - s.pos_wall > STALE_WALL_FLOOR_S
        ):
            flight.ground_failsafe(
                f"telemetry lost: position is {s.age_s:.2f} s old (limit {self.opts.telemetry_timeout_s:g} s of vehicle "
                f"time, and at least {STALE_WALL_FLOOR_S:g} s of wall time)"
            )
            return "telemetry lost"
        if phases.left_offboard(link.heartbeat):
            flight.ground_failsafe(
                f"the vehicle left offboard (mode {self.prof.mode_name(link.heartbeat)}: its own failsafe?)"
            )
            return "vehicle left offboard"
        if pos is not None and pos.time_boot_ms != self.last_ms:
            s.ms = pos.time_boot_ms
        return None

    def measure(self, s: Sample) -> None:
        """The state (velocity bias removed), the phase, the mission clock and the reference."""
        x_measured, s.att_age_s = measured_state(self.link)
        vb = self.velocity_bias
        s.x = vb.correct(s.ms / 1000.0, x_measured) if vb is not None else x_measured
        s.phase = self.phases.label(s.ms)
        exo = self.flight.exo
        s.t_m = self.phases.mission_time(s.ms)
        tt = np.array([s.t_m])
        s.w = exo(tt)[0]
        s.j = int(exo.segment_index(tt)[0])
        s.tau = float(exo.timer(tt)[0])
        if self.brake is not None:  # the position is lost: p, v reckoned (and brought to rest)
            s.x = self.brake.state(s.ms / 1000.0, s.x)
            if self.brake.stopping:
                s.w = self.brake.reference(s.x, s.w, s.ms / 1000.0)
                s.phase = "brake"

    def estimate(self, s: Sample) -> None:
        """The disturbance estimate d̂ — held (no windup) before offboard, while still on the
        ground or pad it started from, at an input limit, or outside the linear model's region."""
        x = s.x
        if not self.airborne and self.phases.offboard:
            self.airborne = abs(x[4] - self.z_start) > LIFTOFF_M or abs(x[5]) > LIFTOFF_M_S
        s.tilt = float(tilt_angle(x))
        s.frozen = (
            self.brake is not None
            or not self.phases.offboard
            or not self.airborne
            or self.was_saturated
            or s.tilt > LINEAR_TILT_RAD
        )
        if self.observer is not None:
            self.d_hat = self.observer.update(s.ms / 1000.0, x, frozen=s.frozen)

    def control(self, s: Sample) -> None:
        """u = u0 − K x + L w + L_d d̂ (eq. (16)–(18)), answering the state and the reference of
        t + τ when the loop delay is predicted over (§7c), the known drag fed forward (§7d)."""
        d, x = self.d, s.x
        if self.predictor is not None and self.airborne:
            acc = self.d_hat if self.drag is None else self.d_hat + self.drag.acceleration(x)
            s.x_c = self.predictor.predict(s.ms / 1000.0, x, acc)
            s.w_c = (
                self.brake.reference(s.x_c, s.w, (s.ms + self.delay_ms) / 1000.0)
                if self.brake is not None and self.brake.stopping
                else self.flight.exo(np.array([self.phases.mission_time(s.ms + self.delay_ms)]))[0]
            )
        else:
            s.x_c, s.w_c = x, s.w
        u_raw = control(d, self.flight.dm, s.x_c, s.w_c, self.d_hat)
        if self.drag is not None:
            u_raw = u_raw + self.drag.input(s.x_c, s.w_c)
        if self.opts.identify and self.phases.flying:  # the identification manoeuvre on top of the regulator
            u_raw = u_raw + excitation(s.t_m) * np.array([self.veh.weight_n, 1.0, 1.0, 1.0])
        s.u_raw = u_raw

    def actuate(self, s: Sample) -> None:
        """The setpoint in the stack's meaning, clipped to the vehicle's limits, sent; the input
        as it will act given to the observer and the predictor."""
        flight, veh, phases = self.flight, self.veh, self.phases
        # the regulator's thrust is the vertical force: the body's is that over cos φ cos θ at the
        # attitude it will act at (docs/theory.md §7e)
        lift = float(lift_factor(s.x_c, self.p_design))
        body_n = float(s.u_raw[0]) * lift
        s.thrust = self.prof.thrust(
            body_n, veh, s.tilt
        )  # clipped to the vehicle's range, in the stack's meaning
        s.u, tilt_clipped = clip_tilt(s.u_raw, veh.tilt_limit_rad)  # nothing beyond the tilt limit leaves
        self.was_saturated = (
            tilt_clipped or not (0.0 < s.thrust < 1.0) or not (0.0 < body_n < veh.max_thrust_n)
        )
        if self.was_saturated and phases.offboard:
            flight.clipped_ticks += 1
        # the input as it will act, in the design's terms — the vertical force the body thrust
        # within the vehicle's range gives, the tilt clipped — for both the observer and the
        # predictor (the observer is frozen at a limit regardless)
        s.body_n = min(max(body_n, 0.0), veh.max_thrust_n)
        acting = np.array([s.body_n / lift, s.u[1], s.u[2], s.u[3]])
        if self.brake is not None:
            self.brake.sent(s.body_n)
        if self.observer is not None:
            self.observer.applied(s.ms / 1000.0, s.x, acting)
        if self.predictor is not None:
            self.predictor.applied(s.ms / 1000.0, acting)
        s.q = frames.attitude_setpoint_to_mavlink(float(s.u[1]), float(s.u[2]), float(s.u[3]))
        self._send(s)
        s.sent = time.monotonic()

    def _send(self, s: Sample) -> None:
        link, w = self.link, s.w
        if (
            self.position_mode
            and self.phases.phase == "takeoff"
            and self.phases.takeoff_altitude_m is not None
        ):
            return  # the stack's own take-off runs: a position target now would cancel it (ArduCopter, landed)
        if self.position_mode:  # the baseline: the autopilot's own position controller fed p, v, a
            p_ned, v_ned, a_ned, yaw_ned = frames.position_target_to_mavlink(
                w[[0, 4, 8]], w[[1, 5, 9]], w[[2, 6, 10]], w[12]
            )
            msg = link.conn.mav.set_position_target_local_ned_encode(
                s.ms,
                link.target_system,
                link.target_component,
                mavlink.MAV_FRAME_LOCAL_NED,
                POSITION_TYPE_MASK,
                *p_ned,
                *v_ned,
                *a_ned,
                yaw_ned,
                0.0,
            )
        else:
            msg = link.conn.mav.set_attitude_target_encode(
                s.ms,
                link.target_system,
                link.target_component,
                0b00000111,
                s.q.tolist(),
                0.0,
                0.0,
                0.0,
                s.thrust,
            )
        link.send(msg)

    def record(self, s: Sample) -> dict:
        """The tick's record, logged; the flight's metrics, the watchdog fed, a young-generation
        collection in the slack after the send."""
        flight, d = self.flight, self.d
        err = d.plant.C @ s.x - d.Q @ s.w
        period = (s.ms - self.last_ms) if self.last_ms is not None else self.period_ms
        flying = self.phases.flying
        latency_ms = (s.sent - s.pos_wall) * 1e3
        # a deadline miss: the loop took longer than a period (wall time at the vehicle's
        # clock rate) to answer a sample; a telemetry gap: a sample lost or superseded
        # (vehicle-time interval above 1.5 periods: the link, not the loop)
        miss = flying and latency_ms * flight.speed > self.period_ms
        gap = flying and period > 1.5 * self.period_ms
        vb = self.velocity_bias
        rec = {
            "tick": self.tick,
            "time_boot_ms": s.ms,
            "t_mission_s": s.t_m,
            "segment": s.j,
            "tau": s.tau,
            "x": s.x.tolist(),
            "w": s.w.tolist(),
            "error": err.tolist(),
            "error_norm_m": float(np.linalg.norm(err)),
            "position_error_m": float(np.linalg.norm(err[:3])),
            "u": s.u.tolist(),
            "u_unclipped": s.u_raw.tolist(),
            "q_wxyz_ned_frd": s.q.tolist(),
            "thrust": s.thrust,
            "latency_ms": latency_ms,
            "period_ms": float(period),
            "deadline_miss": bool(miss),
            "telemetry_gap": bool(gap),
            "telemetry_age_ms": s.age_s * 1e3,
            "attitude_age_ms": s.att_age_s * 1e3,
            "phase": s.phase,
            "d_hat_m_s2": self.d_hat.tolist(),
            "estimator_frozen": bool(s.frozen),
            "setpoints": self.opts.setpoints,
            "velocity_bias_m_s": vb.bias.tolist() if vb is not None else [0.0, 0.0, 0.0],
        }
        flight.log.tick(rec)
        flight.log.pose(s.x)
        if s.phase == "takeoff" and not s.frozen and s.t_m >= self.phases.limits.takeoff_climb_s:
            # the survey hover after the climb: today's air (fly.airborne, identify.air)
            flight.survey.append((s.ms / 1000.0, s.x[[0, 2, 4]], s.x[[1, 3, 5]], self.d_hat.copy()))
        if self.brake is None and not self.position_mode:
            gps = self.link.latest.get("GPS_RAW_INT")
            fresh, self.last_gps = gps is not self.last_gps, gps  # a fix that came since the last tick
            self.history.add(
                s.now, s.ms / 1000.0, s.x, s.body_n, self.d_hat, gps_velocity(gps) if fresh else None
            )
        flight.watchdog.feed()
        if flying:
            append_tick(flight.cols, rec)
            flight.last_tick = rec
            flight.d_hat = self.d_hat
        self.last_ms = s.ms
        self.tick += 1
        if s.sent - self.last_gc > GC_PERIOD_S:  # the young generation only, in the slack after a send
            gc.collect(0)
            self.last_gc = time.monotonic()
        return rec

    def judge(self, s: Sample, rec: dict) -> str | None:
        """The take-off hover's steadiness, the guards, the phases: why the flight ends, or None."""
        flight, phases = self.flight, self.phases
        if self.regulator_takeoff:
            phases.steady(
                s.ms,
                self.airborne
                and rec["position_error_m"] < min(STEADY_M, flight.mission.permissible_error_m)
                and float(np.linalg.norm(s.x[[1, 3, 5]])) < STEADY_M_S,
            )
        # the fault persisted: the vehicle brought to rest, then handed over — the guards that
        # do not read the lost estimate still run (the log, the fence, the tracking error
        # relative to the brake's own reference)
        if self.brake is not None and self.brake.why is not None:
            other = self._braking_fault(s, rec)
            if other is not None:
                flight.ground_failsafe(f"{self.brake.why}; while braking: {other}", s.t_m)
                return "aborted"
            over = self.brake.done(s.ms / 1000.0, float(s.x[4]))
            if over is None:
                return None
            flight.ground_failsafe(f"{self.brake.why}; {over}", s.t_m)
            return "aborted"
        fault = guard(flight, s.x, self.d_hat, phases.phase, self.airborne)
        self._reckon(s)
        if fault is not None and self.brake is not None and fault == flight.guards.estimator_fault:
            self.brake.stop(fault, s.ms / 1000.0, s.x)
            flight.event(
                "brake",
                f"{fault}: persisted; the vehicle handed over once the brake (from "
                f"{self.brake.start_speed_m_s:.2f} m/s) has it at rest (docs/safety.md)",
                s.t_m,
            )
            return None
        if fault is not None:
            flight.ground_failsafe(fault, s.t_m)
            return "aborted"
        reason = phases.step(s.ms, s.now, s.t_m, rec["position_error_m"], self.airborne)
        if reason == "tracking error":
            flight.ground_failsafe(
                f"tracking error {rec['position_error_m']:.2f} m beyond the limit {self.opts.max_error_m:g} m",
                s.t_m,
            )
        return reason

    def _braking_fault(self, s: Sample, rec: dict) -> str | None:
        """What ends a brake before it is over: the flight log failing, the fence box left (on
        the reckoned position), or a tracking error beyond the limit from the brake's reference."""
        flight = self.flight
        if flight.log.log_error:
            return f"the flight log failed: {flight.log.log_error}"
        fence = flight.guards.fence if flight.guards is not None else None
        breach = fence.breach((s.x[0], s.x[2], s.x[4]), False) if fence is not None else None
        if breach is not None:
            return breach
        limit = self.opts.max_error_m
        if limit is not None and rec["position_error_m"] > limit:
            return f"tracking error {rec['position_error_m']:.2f} m from the brake's reference, beyond the limit {limit:g} m"
        return None

    def _reckon(self, s: Sample) -> None:
        """The estimator guard's view of the position: a fault seen (not yet persisting) starts
        the dead reckoning (fly.brake) while the regulator flies; a fault that cleared ends it."""
        g = self.flight.guards
        bad = g is not None and g.estimator_bad_since is not None
        if self.brake is not None and not bad:
            self.brake = None
            self.flight.event("estimate", "the estimator's fault cleared: its position is flown again", s.t_m)
        elif (
            self.brake is None
            and bad
            and not self.position_mode
            and self.airborne
            and s.phase in ("mission", "hover")
            and self.history.ticks
        ):
            self.brake = Brake(self.p_design, self.history, g.estimator_bad_since, self.ground_z_m)
            if not self.brake.trusted:
                self.flight.event(
                    "warning",
                    f"no tick is older than the brake's trust margin: dead-reckoned from the oldest kept "
                    f"({self.brake.trusted_age_s:.2f} s ago), which the fault may already have corrupted",
                    s.t_m,
                )
            self.d_hat = self.brake.d_hat_m_s2.copy()  # (held from here: the estimate stage is frozen)
            if self.observer is not None:
                self.observer.d_hat = self.d_hat.copy()
            self.brake.begin(s.ms / 1000.0, s.x)
            self.flight.event(
                "estimate",
                f"{g.estimator_seen}: its horizontal position is no longer flown; dead-reckoned "
                f"from {self.brake.trusted_age_s:.2f} s ago on the model"
                + (", from the GPS receiver's velocity" if self.brake.from_gps else "")
                + f"; braking from {self.brake.start_speed_m_s:.2f} m/s (docs/safety.md)",
                s.t_m,
            )

    def progress(self, s: Sample, rec: dict) -> None:
        """One line a second on stderr (in place on a terminal)."""
        if self.opts.quiet or s.now - self.last_progress < 1.0:
            return
        self.last_progress = s.now
        n_seg = self.flight.mission.n_segments
        rate = self.flight.recent_rate_hz()
        line = (
            f"fly: {s.phase:9s} seg {min(s.j + 1, n_seg)}/{n_seg} t={s.t_m:7.2f} s |e|={rec['position_error_m']:.4f} m"
            + (f" rate {rate:5.1f} Hz" if rate == rate else "")
        )
        if sys.stderr.isatty():
            print("\r" + line, end="", file=sys.stderr, flush=True)
        else:
            print(line, file=sys.stderr, flush=True)


def _loop(flight) -> str:
    """Tick after tick through the stages of :class:`Loop` until one says why the flight ends."""
    lp = Loop(flight)
    s = Sample()
    flight.watchdog.arm()  # from now on the GCS heartbeat says the loop is ticking
    while True:
        stop = lp.wait(s)
        if stop is not None:
            return stop
        if s.ms is None:
            continue
        lp.measure(s)
        lp.estimate(s)
        lp.control(s)
        lp.actuate(s)
        rec = lp.record(s)
        reason = lp.judge(s, rec)
        if reason is not None:
            return reason
        lp.progress(s, rec)
