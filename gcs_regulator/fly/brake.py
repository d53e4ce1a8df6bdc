"""The brake before a blind hand-over: a lost GPS fix (or an estimator that lost its horizontal
position) ends the flight, but the stack can only land *blind* then — level, with no horizontal
control — and the vehicle coasts with the speed it had.  So before handing over, the loop
stops the vehicle on the model's dead reckoning (:mod:`gcs_regulator.dead_reckoning`):

1. as soon as the guard first sees the fault, the loop stops trusting the estimate's
   horizontal p, v: they are reckoned from the tick :data:`TRUST_MARGIN_S` before (the health
   streams come at 5 Hz: the estimate may have been corrupted up to a period before the report
   said so) through every tick since (the attitude each reported, the thrust the loop sent),
   then live, and the regulator flies the mission on them (d̂ held);
2. a fault that clears before the guard's persistence (a glitch) gives the estimate back;
   The disturbance estimate goes back to its value at the trusted tick and is held: since then
   the observer has seen the corrupted estimate too;
3. one that persists ends the mission: the regulator flies the reckoned state to rest — its
   reference is the reckoned position itself, at the height the stop began at (only the
   velocity is regulated: the shortest stop the gain and the tilt limit give);
4. once the reckoned speed is below :data:`STOP_M_S` and the tilt commanded nearly level, or
   after :data:`MAX_S` of vehicle time,
   or when the stack leaves offboard on its own failsafe, the vehicle is handed over.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..dead_reckoning import DeadReckoner

#: the estimate is trusted up to this long (wall s) before the guard first saw the fault
TRUST_MARGIN_S = 0.3
#: the brake ends when the reckoned horizontal speed is below this (m/s) and the tilt it commands
#: below STOP_TILT_RAD (the stack holds the last setpoint until its land mode shows: a braking
#: tilt held that long would start the vehicle the other way)
STOP_M_S = 0.05
STOP_TILT_RAD = float(np.radians(2.0))
#: and at the latest after this long (s of vehicle time)
MAX_S = 3.0
#: ticks kept for the reckoning (wall s)
HISTORY_S = 3.0


class TickHistory:
    """The recent ticks: (wall s, vehicle s, measured x, body thrust sent N, d̂ m/s²)."""

    def __init__(self, rate_hz: float, speed: float = 1.0) -> None:
        self.ticks: deque = deque(maxlen=max(8, int(HISTORY_S * rate_hz * max(speed, 1.0)) + 1))

    def add(self, wall_s: float, t_s: float, x, thrust_n: float, d_hat_m_s2) -> None:
        self.ticks.append(
            (wall_s, t_s, np.asarray(x, float).copy(), float(thrust_n), np.asarray(d_hat_m_s2, float).copy())
        )


class Brake:
    """Made when the estimator guard first sees a fault: the reckoned state (:meth:`state`);
    from :meth:`stop` (the fault persisted) the reference at rest, until :meth:`done`."""

    def __init__(self, params, history: TickHistory, bad_since_wall_s: float) -> None:
        ticks = list(history.ticks)
        if not ticks:
            raise ValueError("no ticks to reckon from")
        cut = bad_since_wall_s - TRUST_MARGIN_S
        i0 = max((i for i, tk in enumerate(ticks) if tk[0] <= cut), default=0)
        wall0, t0, x0, thrust, d0 = ticks[i0]
        self.trusted_age_s = ticks[-1][1] - t0  # vehicle s reckoned before the brake began
        #: the disturbance estimate as it was then (the observer has since seen the corrupted estimate)
        self.d_hat_m_s2 = d0
        self.reckoner = DeadReckoner(params, x0, t0, d0)
        for _, t, x, th, _ in ticks[i0 + 1 :]:
            self.reckoner.advance(t, x, thrust)  # the thrust sent at the previous tick acts over the interval
            thrust = th
        self.thrust_n = thrust
        self.why: str | None = None  # the fault that persisted (None: still reckoning only)
        self.start_s = self.start_speed_m_s = self.height_m = self.yaw_ref = None

    @property
    def stopping(self) -> bool:
        return self.why is not None

    def stop(self, why: str, t_s: float, x) -> None:
        """The fault persisted: from now the vehicle is brought to rest at its height."""
        self.why, self.start_s = why, float(t_s)
        self.start_speed_m_s = self.reckoner.horizontal_speed_m_s
        self.height_m = float(x[4])

    def state(self, t_s: float, x_measured) -> np.ndarray:
        """The state the regulator answers: the measured one with p, v reckoned to ``t_s``."""
        return self.reckoner.advance(t_s, x_measured, self.thrust_n)

    def sent(self, thrust_n: float) -> None:
        self.thrust_n = float(thrust_n)

    def reference(self, x, w) -> np.ndarray:
        """At rest where the reckoning says the vehicle is, at the brake's height, yaw kept."""
        if self.yaw_ref is None:
            self.yaw_ref = float(w[12])
        ref = np.zeros_like(np.asarray(w, float))
        ref[0], ref[4], ref[8], ref[12] = x[0], x[2], self.height_m, self.yaw_ref
        return ref

    def done(self, t_s: float, tilt_rad: float = 0.0) -> str | None:
        """Why the brake is over (None: still braking); ``tilt_rad`` the tilt last commanded."""
        v = self.reckoner.horizontal_speed_m_s
        if v < STOP_M_S and tilt_rad < STOP_TILT_RAD:
            return f"braked from {self.start_speed_m_s:.2f} m/s to {v:.2f} m/s in {t_s - self.start_s:.2f} s (dead-reckoned)"
        if t_s - self.start_s >= MAX_S:
            return f"braked {MAX_S:g} s: {self.start_speed_m_s:.2f} m/s to {v:.2f} m/s (dead-reckoned)"
        return None
