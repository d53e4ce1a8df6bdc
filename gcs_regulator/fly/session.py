"""One flight from connect to close, as a script of its phases: open (:mod:`.opening`), connect
and gate (:mod:`.connect`, :mod:`.gate`), arm, the loop (:mod:`.loop`, phases in
:mod:`.phases`) on the *vehicle's* clock, the hand-over (:mod:`.handover`), the summary
(:mod:`.summary`), close.  :class:`Flight` holds what the phases share.
"""

from __future__ import annotations

import dataclasses
import os
import sys

import numpy as np

from ..errors import LinkError, LinkTimeout
from ..identify.manoeuvre import IDENT_BOX_M, identification_mission
from ..log import schemas
from ..theory.design import flight_design
from ..theory.disturbance import disturbance_model
from ..verdict.metrics import new_columns
from . import airborne, connect, gate, linkplan, opening
from .guards import Guards, default_abort_error_m
from .handover import Interrupted, Watchdog, end_flight, signals_raise
from .loop import garbage_held, run_loop
from .options import FlyOptions
from .phases import PhaseLimits
from .simproc import stop_process
from .summary import FlightSummary, flight_summary

#: (re-exported for the callers that name them here)
ARM_RETRY_S, HEALTH_STREAMS = connect.ARM_RETRY_S, connect.HEALTH_STREAMS
default_log_path = opening.default_log_path


class Flight:
    """One flight: owns the link, the log and (with ``--sim``) the vehicle process; the phases
    read and fill in its fields."""

    def __init__(self, mission, opts: FlyOptions, say=None) -> None:
        if opts.max_error_m is None:
            opts = dataclasses.replace(opts, max_error_m=default_abort_error_m(mission.permissible_error_m))
        if opts.identify:  # the manoeuvre in hover at the first waypoint, in a 1 m box, not the mission
            mission = identification_mission(mission)
            opts = dataclasses.replace(opts, max_error_m=min(opts.max_error_m, IDENT_BOX_M), plan=False)
        self.mission = mission.in_vehicle_frame()  # flown in the vehicle's local frame: origin_m applied
        self.opts = opts
        self.say = say or (lambda s: print(s, file=sys.stderr, flush=True))
        ch = mission.design
        self.design = flight_design(mission.vehicle, ch.gain, ch.poles)
        if ch.plant != "attitude" or ch.gain == "paper":
            self.say(
                f"fly: designing for the attitude plant (what SET_ATTITUDE_TARGET commands), not {ch.plant}/{ch.gain}"
            )
        self.dm = (
            disturbance_model(self.design, ch.estimator_bandwidth_rad_s) if opts.disturbance_model else None
        )
        self.d_hat = np.zeros(3)
        self.exo = self.mission.exosystem()
        self.proc = self.log = self.live = self.link = self.profile = self.phases = None
        self.speed = 1.0
        self.cols = new_columns()  # the mission/hover ticks, as columns (metrics.COLUMNS)
        self.last_tick: dict | None = None
        self.clipped_ticks = 0  # mission/hover ticks with a setpoint clipped to the tilt or thrust limit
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
        self.start_landed_state: int | None = None  # EXTENDED_SYS_STATE landed_state at connect
        self.takeoff = None  # the regulator's take-off climb (a Mission) for a ground start
        self.armed_ms: int | None = None
        self.lead_in_s: float | None = None
        self.takeoff_plan = None  # (measured hover, worker thread, its result) while the lead-in is checked
        #: the survey hover's ticks (vehicle s, position, velocity, d̂), and the air measured in it
        self.survey: list = []
        self.air = None  # identify.air.Air, or None: not measured (why: air_note)
        self.air_note: str | None = None
        self.floors_stated: dict | None = None  # the vehicle's own floors, before today's air
        # the loop delay predicted over (predictor.LoopPredictor; 0: none, always for position setpoints)
        delay = (
            opts.loop_delay_ms / 1000.0
            if opts.loop_delay_ms is not None
            else self.mission.vehicle.loop_delay_s
        )
        self.loop_delay_s = delay if opts.setpoints == "attitude" else 0.0

    # ------------------------------------------------------------------ the phases
    def open(self) -> None:
        """Open the log and the link; with ``--sim`` start the built-in vehicle (:mod:`.opening`)."""
        opening.open_flight(self)

    def connect_and_check(self) -> bool:
        """Heartbeat to gate (:func:`.connect.connect_and_check`); False when the gate refuses."""
        return connect.connect_and_check(self)

    def arm(self) -> None:
        """Arm, asking again while the stack is not yet ready (:func:`.connect.arm`)."""
        connect.arm(self)

    def end(self, reason: str, signals=None) -> None:
        """Hand the vehicle over (:func:`.handover.end_flight`)."""
        end_flight(self, reason, signals)

    def summary(self, reason: str, refused: bool = False) -> FlightSummary:
        """What the flight did (:func:`.summary.flight_summary`)."""
        return flight_summary(self, reason, refused)

    def event(self, kind: str, text: str, t_m: float = float("nan")) -> None:
        self.events.append(f"{kind}: {text}")
        self.log.event(kind, text, t_m)
        if not self.opts.quiet and sys.stderr.isatty():
            print(
                "\r\033[K", end="", file=sys.stderr
            )  # the progress line (\r-updated on a terminal) ends first
        self.say(f"fly: {text}")

    def checked_lead_in(self, x0, rate_hz: float | None = None, mission=None):
        """See :func:`.gate.checked_lead_in`."""
        return gate.checked_lead_in(self, x0, rate_hz, mission)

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
            survey_s=self.opts.survey_s if self.takeoff is not None else 0.0,
        )

    def begin_mission(self, ms: int) -> bool | None:
        """At the take-off's steady hover: see :func:`.airborne.begin_mission`."""
        return airborne.begin_mission(self, ms)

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
                self._drop_log_of_nothing(summary)
        finally:
            if self.link is not None:
                self.link.close()
            if self.live is not None:
                self.live.close()
            stop_process(self.proc)

    def _drop_log_of_nothing(self, summary: FlightSummary | None) -> None:
        """A log in fly's default place of a flight whose vehicle never answered holds nothing
        of a vehicle: removed (a ``--log`` the user named is kept)."""
        if self.profile is None and self.opts.log_path is None and os.path.exists(self.log.path):
            os.unlink(self.log.path)
            if summary is not None:
                summary.log = ""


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
                with garbage_held():  # its full pass before arming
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
