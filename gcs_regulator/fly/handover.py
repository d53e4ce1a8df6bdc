"""Handing the vehicle over: every way out of ``fly`` ends in the ``--on-loss`` policy's safe
mode, confirmed from the vehicle's HEARTBEAT (docs/safety.md).

* :class:`Watchdog`: the ground station's 2 Hz HEARTBEAT means "the regulator is alive" — it
  stops once the control loop has not completed a tick for ``LIVENESS_S`` of wall time, so the
  stack's own GCS-loss failsafe (set before arming, :mod:`gcs_regulator.link.failsafes`) fires.
* :func:`signals_raise`: SIGINT, SIGTERM and SIGHUP end the flight: before the loop by an
  exception the flight's handover catches, in the loop by a flag it reads each turn; during the
  handover a further signal only cuts a ``hold`` short (it lands at once).
* :func:`hand_over`: DO_SET_MODE to the policy's mode until a HEARTBEAT shows it (refused:
  the stack's LAND instead); ``hold`` lands after ``HOLD_THEN_LAND_S`` unless the vehicle is
  already down.
"""

from __future__ import annotations

import math
import signal
import threading
import time
from contextlib import contextmanager

from ..errors import LinkError, LinkTimeout
from ..link.mavlink import mavlink

#: no completed control tick for this long (wall s) and the ground station's HEARTBEAT stops;
#: with the stacks' GCS-loss timeout set by fly (link.failsafes: 1 s) the vehicle is in its
#: failsafe mode at most LIVENESS_S + the heartbeat period + that timeout after the loop stopped
LIVENESS_S = 1.0
#: the mode change must show in a HEARTBEAT within this long (wall s)
CONFIRM_TIMEOUT_S = 5.0
MODE_RESEND_S = 0.5
#: ``--on-loss hold``: the vehicle holds this long (s of vehicle time) before fly lands it
HOLD_THEN_LAND_S = 30.0


class Interrupted(KeyboardInterrupt):
    """A signal that ends the flight (SIGTERM, SIGHUP; SIGINT is Python's KeyboardInterrupt)."""

    def __init__(self, signame: str) -> None:
        super().__init__(signame)
        self.signame = signame


class Watchdog:
    """Fed by the control loop (and the handover's waits); :meth:`alive` while fed recently.

    Until :meth:`arm` (before the loop runs: the check, the parameters) it is always alive:
    the heartbeat then only says the ground station is connected."""

    def __init__(self, bound_s: float = LIVENESS_S, clock=time.monotonic) -> None:
        self.bound_s = bound_s
        self.clock = clock
        self._fed = -math.inf
        self._armed = False

    def arm(self) -> None:
        self._fed = self.clock()
        self._armed = True

    def feed(self) -> None:
        self._fed = self.clock()

    def alive(self) -> bool:
        return not self._armed or self.clock() - self._fed < self.bound_s


class _Signals:
    """What arrived while the handover ran (signals then only set this)."""

    def __init__(self) -> None:
        self.during_handover: list[str] = []
        self.handing_over = False
        #: the signal that ended the flight (None: none yet)
        self.interrupted: str | None = None
        #: outside the control loop a signal raises at once (a long wait, a check); inside it only
        #: sets ``interrupted``, which the loop reads each turn — an exception raised from a handler
        #: that happens to run inside a finaliser (the loop collects garbage by hand) would be
        #: swallowed by Python, and the flight would fly on
        self.raise_ok = True


@contextmanager
def signals_raise():
    """SIGTERM and SIGHUP raise :class:`Interrupted` in the main thread while the flight runs
    (outside the main thread, where Python cannot take signals, nothing is installed)."""
    state = _Signals()
    if threading.current_thread() is not threading.main_thread():
        yield state
        return

    def handler(signum, frame):
        name = signal.Signals(signum).name
        if state.handing_over or state.interrupted:
            state.during_handover.append(name)
            return
        state.interrupted = name  # from here on a signal is only noted: nothing cuts the hand-over short
        if not state.raise_ok:  # the control loop reads the flag at its next turn (<= 50 ms)
            return
        if signum == signal.SIGINT:
            raise KeyboardInterrupt
        raise Interrupted(name)

    wanted = [signal.SIGTERM, signal.SIGINT] + ([signal.SIGHUP] if hasattr(signal, "SIGHUP") else [])
    old = {s: signal.getsignal(s) for s in wanted}
    for s in wanted:
        signal.signal(s, handler)
    try:
        yield state
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def armed(hb) -> bool:
    return hb is not None and bool(hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED)


def command_mode(link, profile, name: str, params, feed, timeout_s: float = CONFIRM_TIMEOUT_S) -> dict:
    """DO_SET_MODE ``params`` until a HEARTBEAT received after the first command shows mode
    ``name`` (or the vehicle disarmed: it is down).  The record of what happened."""
    start = time.monotonic()
    beats_before = link.counts.get("HEARTBEAT", 0)
    sent, result, tries = -math.inf, None, 0
    while time.monotonic() - start < timeout_s:
        feed()
        hb = link.heartbeat
        fresh = link.counts.get("HEARTBEAT", 0) > beats_before
        if fresh and profile.in_mode(hb, name):
            return _record(name, True, result, tries, start, "confirmed by HEARTBEAT")
        if fresh and not armed(hb):
            return _record(name, True, result, tries, start, "the vehicle is disarmed")
        if result is not None and result not in (
            mavlink.MAV_RESULT_ACCEPTED,
            mavlink.MAV_RESULT_IN_PROGRESS,
            mavlink.MAV_RESULT_TEMPORARILY_REJECTED,
        ):
            return _record(name, False, result, tries, start, "refused")
        if time.monotonic() - sent > MODE_RESEND_S:
            link.send_command(mavlink.MAV_CMD_DO_SET_MODE, *params, confirmation=min(tries, 255))
            sent, tries = time.monotonic(), tries + 1
        link.poll(0.05)
        ack = link.take_ack(mavlink.MAV_CMD_DO_SET_MODE)
        if ack is not None:
            result = int(ack.result)
    return _record(name, False, result, tries, start, f"no HEARTBEAT in {name} within {timeout_s:g} s")


def _record(name, confirmed, result, tries, start, how) -> dict:
    return {
        "mode": name,
        "confirmed": bool(confirmed),
        "result": result,
        "commands": tries,
        "seconds": round(time.monotonic() - start, 3),
        "how": how,
    }


def hand_over(flight, why: str, signals: _Signals | None = None, policy: str | None = None) -> dict | None:
    """Put the vehicle in the safe mode of ``policy`` (default ``--on-loss``); the
    ``exit_action`` record (None when the vehicle is not armed: nothing to hand over)."""
    link, profile = flight.link, flight.profile
    policy = policy or flight.opts.on_loss
    if link is None or profile is None or not armed(link.heartbeat):
        return None
    if signals is not None:
        signals.handing_over = True
        signals.during_handover.clear()  # (signals before the hand-over began were the one that ended it)
    feed = flight.watchdog.feed
    name, params = profile.safe_modes[policy]
    try:
        rec = command_mode(link, profile, name, params, feed)
        if not rec["confirmed"] and policy != "land":  # refused (RTL without a position ...): land
            fallback = command_mode(link, profile, *profile.safe_modes["land"], feed)
            fallback["instead_of"] = rec
            rec = fallback
        rec["policy"], rec["why"] = policy, why
        flight.event(
            "exit",
            f"{why}: vehicle handed over to {rec['mode']} ({rec['how']}, {rec['seconds']:.2f} s)"
            if rec["confirmed"]
            else f"{why}: {rec['mode']} NOT confirmed ({rec['how']}); the stack's own failsafe is what is left",
        )
        if rec["confirmed"] and policy == "hold" and rec["mode"] == profile.safe_modes["hold"][0]:
            rec["then"] = _hold_then_land(flight, signals)
    except (LinkError, LinkTimeout, OSError) as exc:
        rec = {"mode": name, "confirmed": False, "policy": policy, "why": why, "how": f"link failed: {exc}"}
        flight.event("exit", f"{why}: could not command {name}: {exc}")
    finally:
        if signals is not None:
            signals.handing_over = False
    return rec


def _hold_then_land(flight, signals) -> dict | None:
    """``hold``: the vehicle holds ``HOLD_THEN_LAND_S`` (vehicle time), then fly lands it; a
    further signal lands it at once.  None when it disarmed first."""
    link, profile = flight.link, flight.profile
    flight.event("hold", f"holding {HOLD_THEN_LAND_S:g} s, then landing (Ctrl-C again: land now)")
    deadline = time.monotonic() + HOLD_THEN_LAND_S / max(flight.speed, 0.1)
    while time.monotonic() < deadline:
        flight.watchdog.feed()
        link.poll(0.1)
        if not armed(link.heartbeat):
            return None
        if signals is not None and signals.during_handover:
            break
    rec = command_mode(link, profile, *profile.safe_modes["land"], flight.watchdog.feed)
    flight.event("land", f"hold over: {rec['mode']} {'confirmed' if rec['confirmed'] else 'NOT confirmed'}")
    return rec


def end_flight(f, reason: str, signals=None) -> None:
    """Hand the vehicle over (nothing when it is not armed): at a completed mission to LAND
    with ``--land``, ``land_at_end`` or ``--on-loss land`` (then wait for the touch-down), else
    to the policy's mode."""
    land = reason == "completed" and (f.opts.land or f.mission.land_at_end)
    f.exit_action = hand_over(f, reason, signals, policy="land" if land else None)
    if (
        reason == "completed"
        and f.exit_action is not None
        and f.exit_action.get("confirmed")
        and f.exit_action.get("policy") == "land"
    ):
        wait_disarmed(f)


def wait_disarmed(f, timeout_s: float = 60.0) -> None:
    """Wait (the heartbeat kept going) until the vehicle disarms after a landing."""
    deadline = time.monotonic() + timeout_s / max(f.speed, 0.1)
    while time.monotonic() < deadline:
        f.watchdog.feed()
        f.link.poll(0.1)
        hb = f.link.heartbeat
        if hb is not None and not hb.base_mode & mavlink.MAV_MODE_FLAG_SAFETY_ARMED:
            f.event("disarmed", "landed and disarmed")
            return
    f.event("land", f"not disarmed within {timeout_s:g} s of landing")
