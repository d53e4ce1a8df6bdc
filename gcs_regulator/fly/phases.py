"""The phase machine of a flight: prestream → switching → mission → hover → done.

* ``prestream``: setpoints stream for the profile's ``pre_stream_s`` (PX4 refuses OFFBOARD
  without them); the mission clock stands at t = 0.
* ``switching``: the offboard/guided mode command is (re)sent every 0.5 s until its
  COMMAND_ACK arrives (refused → :class:`LinkError`; none within 3 s → :class:`LinkTimeout`).
  The first accepting ack starts the mission clock; a second ack for the same switch
  (PX4 sends two) is ignored.
* ``takeoff`` (only for a vehicle that starts on the ground, at home height), two ways:
  - the regulator's own (attitude setpoints): it tracks a vertical climb (``retime.takeoff_mission``)
    whose clock starts once the stack's spool-up is over (ArduCopter: 2 s arming delay +
    MOT_SPOOL_TIME; PX4: COM_SPOOLUP_TIME) — until then the target is where the vehicle
    stands, so nothing winds up on the ground.  At the top it hovers for the survey
    (``survey_s``: the disturbance estimate converges, as the verdict assumes); then, once the
    hover is steady (or ``settle_timeout_s`` later), ``on_hover(ms)`` measures the start state in
    the air, builds the lead-in to the mission's first waypoint and checks it: accepted → the
    mission clock starts; refused → the flight ends "refused in the air".
  - the stack's own (position setpoints, ArduCopter): MAV_CMD_NAV_TAKEOFF; the mission clock
    stands at t = 0 until the vehicle has left the ground.
* ``mission``: the hybrid exosystem plays; the tracking-error failsafe watches after the
  first dwell time (+1 s); at the last jump time → ``hover``.
* ``hover``: ``hover_s`` at the final waypoint, then the flight is ``completed``.

It reads the clock only through the times it is given, so it is driven by the vehicle's
``time_boot_ms`` and the wall clock of the loop alike.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import LinkError, LinkTimeout
from ..link.gcs import RESULT_NAMES, tries_needed
from ..link.mavlink import mavlink

#: the offboard mode switch is sent again this often until its COMMAND_ACK comes (wall s) ...
MODE_RETRY_S = 0.5
#: ... and given up after this long, once it has had the tries the link's measured loss needs
#: (:func:`~gcs_regulator.link.gcs.tries_needed`: a 30 % lossy link needs 14, 7 s of them)
MODE_TIMEOUT_S = 3.0


@dataclass
class PhaseLimits:
    """What ends or aborts the phases (s of mission time, m)."""

    t_end_s: float  # the last jump time: end of the mission
    hover_s: float  # hover at the final waypoint
    first_dwell_s: float  # the check's exact dwell time of segment 1
    max_error_m: float  # tracking-error failsafe after first_dwell_s + 1 s
    takeoff_timeout_s: float = 15.0  # vehicle time from the switch to lift-off (the stack's take-off)
    takeoff_climb_s: float = 0.0  # the regulator's take-off: duration of the climb (s)
    settle_timeout_s: float = 10.0  # ... and how long after it the hover may take to steady
    #: the hover after the climb lasts at least this long (s): the survey the verdict counts on
    #: (the disturbance estimate converges in it; fly --survey-s)
    survey_s: float = 0.0


class Phases:
    """One flight's phase; :meth:`step` is called once per tick."""

    def __init__(
        self,
        link,
        profile,
        limits: PhaseLimits,
        event,
        on_ground: bool = False,
        takeoff_altitude_m: float | None = None,
        armed_ms: int | None = None,
        on_hover=None,
    ) -> None:
        self.on_ground = on_ground  # the vehicle starts on the ground: take off before the mission clock
        self.armed_ms = armed_ms  # vehicle time of the arming (the spool-up counts from it)
        #: the regulator's take-off: called at the steady hover with the vehicle time, every tick until
        #: it decides: None (still checking), True (start the mission), False (refused)
        self.on_hover = on_hover
        self.steady_since_ms: int | None = None
        #: with position setpoints the stack takes off by itself (ArduCopter ignores position
        #: targets while landed): MAV_CMD_NAV_TAKEOFF to this height above home (m)
        self.takeoff_altitude_m = takeoff_altitude_m
        self.switched_ms: int | None = None
        self.link = link
        self.profile = profile
        self.limits = limits
        self.event = event  # event(kind, text, t_mission_s)
        self.phase = "prestream"
        self.t0_ms: int | None = None  # vehicle time of mission t = 0
        self.first_ms: int | None = None
        self.mode_sent_wall: float | None = None
        self.mode_first_wall = 0.0
        self.tries = 0
        self.heartbeats_at_offboard = 1 << 60
        self.takeoff_s: float | None = None  # switch → lift-off (s of vehicle time); None for an air start

    @property
    def flying(self) -> bool:
        """The mission clock runs (the ticks that count for tracking and timing)."""
        return self.phase in ("mission", "hover")

    def label(self, ms: int) -> str:
        """The phase as logged: ``spool-up`` while the regulator's take-off waits out the stack's
        arming delay and spool-up, else the phase."""
        if (
            self.phase == "takeoff"
            and self.on_hover is not None
            and self.t0_ms is not None
            and ms < self.t0_ms
        ):
            return "spool-up"
        return self.phase

    @property
    def offboard(self) -> bool:
        return self.phase in ("takeoff", "mission", "hover")

    def mission_time(self, ms: int) -> float:
        """Mission time (s) of vehicle time ``ms``: 0 until the mission clock starts (during the
        regulator's take-off: the climb's clock, 0 until the spool-up is over)."""
        if self.first_ms is None:
            self.first_ms = ms
        return 0.0 if self.t0_ms is None else max((ms - self.t0_ms) / 1000.0, 0.0)

    def step(
        self, ms: int, wall: float, t_m: float, position_error_m: float, airborne: bool = True
    ) -> str | None:
        """Advance after a tick at vehicle time ``ms`` (wall time ``wall``, s); an end reason or None."""
        lim = self.limits
        if self.phase == "takeoff" and self.on_hover is not None:
            return self._regulator_takeoff(ms, t_m, airborne)
        if self.phase == "takeoff":
            if airborne:
                self.t0_ms = ms
                self.phase = "mission"
                self.takeoff_s = (ms - self.switched_ms) / 1000.0
                self.event(
                    "liftoff",
                    f"lift-off {self.takeoff_s:.2f} s after the switch; mission clock starts at vehicle time {ms / 1000:.3f} s",
                    0.0,
                )
            elif (ms - self.switched_ms) / 1000.0 > lim.takeoff_timeout_s:
                raise LinkTimeout(
                    f"the vehicle did not lift off within {lim.takeoff_timeout_s:g} s of the switch to offboard"
                )
            return None
        if self.phase == "prestream" and (ms - self.first_ms) / 1000.0 >= self.profile.pre_stream_s:
            self.phase = "switching"
            self.mode_first_wall = wall
        if self.phase == "switching":
            self._switch(ms, wall)
        elif self.phase == "mission":
            if t_m > lim.first_dwell_s + 1.0 and position_error_m > lim.max_error_m:
                return "tracking error"
            if t_m >= lim.t_end_s:
                self.phase = "hover"
                self.event(
                    "hover",
                    f"mission complete at t = {t_m:.2f} s; turning back to the final waypoint and hovering there, {lim.hover_s:g} s",
                    t_m,
                )
        elif self.phase == "hover" and t_m >= lim.t_end_s + lim.hover_s:
            return "completed"
        return None

    def steady(self, ms: int, steady: bool) -> None:
        """Feed whether the hover is steady at this tick (error and speed small)."""
        self.steady_since_ms = (
            (self.steady_since_ms if self.steady_since_ms is not None else ms) if steady else None
        )

    def _regulator_takeoff(self, ms: int, t_m: float, airborne: bool) -> str | None:
        lim = self.limits
        if not airborne and t_m > lim.takeoff_climb_s + lim.takeoff_timeout_s:
            raise LinkTimeout(
                f"the vehicle did not lift off within {lim.takeoff_climb_s + lim.takeoff_timeout_s:g} s of the take-off's start"
            )
        if t_m < lim.takeoff_climb_s:
            return None
        if t_m < lim.takeoff_climb_s + lim.survey_s:
            return None  # the survey: the disturbance estimate converges in the hover
        settled = self.steady_since_ms is not None and ms - self.steady_since_ms >= 1000
        if not settled and t_m < lim.takeoff_climb_s + lim.survey_s + lim.settle_timeout_s:
            return None
        if not settled and self.takeoff_s is None:
            self.event(
                "takeoff",
                f"hover not steady {lim.survey_s + lim.settle_timeout_s:g} s after the climb; starting from where the vehicle is",
                t_m,
            )
        if self.takeoff_s is None:
            self.takeoff_s = (
                (ms - self.armed_ms) / 1000.0
                if self.armed_ms is not None
                else (ms - self.switched_ms) / 1000.0
            )
        go = self.on_hover(ms)
        if go is None:  # the lead-in's check is still computing: hold the hover
            return None
        if not go:
            return "refused in the air"
        self.t0_ms = ms
        self.phase = "mission"
        self.event(
            "mission",
            f"airborne and steady {self.takeoff_s:.2f} s after arming; mission clock starts at vehicle time {ms / 1000:.3f} s",
            0.0,
        )
        return None

    def _switch(self, ms: int, wall: float) -> None:
        link = self.link
        ack = link.take_ack(mavlink.MAV_CMD_DO_SET_MODE)
        if ack is not None:
            if ack.result != mavlink.MAV_RESULT_ACCEPTED:
                why = f" ({link.last_statustext()})" if link.last_statustext() else ""
                raise LinkError(
                    f"switch to {self.profile.name} offboard mode refused: {RESULT_NAMES.get(ack.result, ack.result)}{why}"
                )
            self.heartbeats_at_offboard = link.counts.get("HEARTBEAT", 0)
            self.switched_ms = ms
            if self.on_ground and self.on_hover is not None:
                self.phase = "takeoff"
                spool_ms = int(round(self.profile.spool_s * 1000.0))
                self.t0_ms = max(ms, (self.armed_ms if self.armed_ms is not None else ms) + spool_ms)
                self.event(
                    "offboard",
                    f"offboard mode accepted at vehicle time {ms / 1000:.3f} s; on the ground: the climb starts at "
                    f"{self.t0_ms / 1000:.3f} s, after the stack's spool-up ({self.profile.spool_s:g} s from arming)",
                    0.0,
                )
                return
            if self.on_ground:
                self.phase = "takeoff"
                self.event(
                    "offboard",
                    f"offboard mode accepted at vehicle time {ms / 1000:.3f} s; on the ground: the mission clock waits for lift-off",
                    0.0,
                )
                if self.takeoff_altitude_m is not None:
                    link.send_command(
                        mavlink.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, self.takeoff_altitude_m
                    )
                    self.event(
                        "takeoff",
                        f"MAV_CMD_NAV_TAKEOFF to {self.takeoff_altitude_m:.2f} m (the stack's own take-off)",
                        0.0,
                    )
                return
            self.t0_ms = ms
            self.phase = "mission"
            self.takeoff_s = None
            self.event(
                "offboard",
                f"offboard mode accepted; mission clock starts at vehicle time {ms / 1000:.3f} s",
                0.0,
            )
            return
        retry_due = self.mode_sent_wall is None or wall - self.mode_sent_wall > MODE_RETRY_S
        if not retry_due:
            return
        loss = link.measured_loss()  # only when a retry is due: not on every tick of the switch
        if wall - self.mode_first_wall > MODE_TIMEOUT_S and self.tries >= tries_needed(loss):
            lost = f", {100 * loss:.0f} % of the vehicle's packets lost" if loss > 0 else ""
            raise LinkTimeout(
                f"no COMMAND_ACK for the offboard mode switch within {wall - self.mode_first_wall:.1f} s "
                f"({self.tries} tries{lost})"
            )
        # (re)send the mode switch while streaming; a lost command or ack is retried
        p1, p2, p3 = self.profile.offboard
        link.send_command(mavlink.MAV_CMD_DO_SET_MODE, p1, p2, p3, confirmation=self.tries)
        self.tries += 1
        self.mode_sent_wall = wall

    def left_offboard(self, heartbeat) -> bool:
        """True when a heartbeat after the switch shows the vehicle out of its offboard mode."""
        return (
            self.offboard
            and self.link.counts.get("HEARTBEAT", 0) > self.heartbeats_at_offboard
            and not self.profile.is_offboard(heartbeat)
        )

    def drop_late_acks(self) -> None:
        """Once switched, a further ack of the switch (PX4 sends two) is not a second switch."""
        if self.offboard:
            self.link.take_ack(mavlink.MAV_CMD_DO_SET_MODE)
