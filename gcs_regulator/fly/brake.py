"""The brake before a blind hand-over: a lost GPS fix (or an estimator that lost its horizontal
position) ends the flight, but the stack can only land *blind* then — level, with no horizontal
control — and the vehicle coasts with the speed it had.  So before handing over, the loop
stops the vehicle on the model's dead reckoning (:mod:`gcs_regulator.fly.dead_reckoning`):

1. as soon as the guard first sees the fault, the loop stops trusting the estimate's
   horizontal p, v: they are reckoned from the tick :data:`TRUST_MARGIN_S` before (the health
   streams come at 5 Hz: the estimate may have been corrupted up to a period before the report
   said so) through every tick since (the attitude each reported, the thrust the loop sent),
   then live, and the regulator flies the mission on them (d̂ held);
2. a fault that clears before the guard's persistence (a glitch) gives the estimate back and
   the mission goes on (the regulator catches up with its reference). The disturbance
   estimate goes back to its value at the trusted tick and is held: since then the observer
   has seen the corrupted estimate too;
3. from the first report the regulator flies the reckoned state to rest — its horizontal
   reference is the reckoned position itself (only the velocity is regulated: the shortest stop
   the gain and the tilt limit give) — and down at :data:`DESCENT_M_S` towards
   :data:`HANDOVER_AGL_M` above the ground it took off from (the height is still measured: the
   barometer); a fault that persists ends the mission;
4. the vehicle is handed over once it is at rest (the reckoned speed below :data:`STOP_M_S`,
   its acceleration below :data:`STOP_M_S2`), at the latest :data:`HANDOVER_S` after the fault was
   first seen, or when the stack leaves offboard on its own failsafe.

The reckoning starts from the GPS receiver's own velocity (GPS_RAW_INT ``vel``, ``cog``: its
Doppler measurement) of the last good fix when there is one, not from the estimate's: on PX4
SIH v1.16 the receiver's velocity is within 0.03–0.06 m/s (std) of the truth while EKF2's is off
it by up to 0.25 m/s (std) for seconds, and a brake that stops the estimate's velocity leaves
the truth's error moving.  The descent during the brake shortens the blind landing, which the
stack levels on its *own* attitude estimate: on PX4 SIH that is 1.5–2.5° off its truth, and the
blind landing drifts with it.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from ..theory import frames
from .dead_reckoning import DeadReckoner
from .guards import GOOD_FIX

#: the estimate is trusted up to this long (wall s) before the guard first saw the fault
TRUST_MARGIN_S = 0.3
#: the brake ends when the reckoned horizontal speed is below this (m/s) and its acceleration
#: below STOP_M_S2 (the stack holds the last setpoint until its land mode shows: a braking tilt
#: held that long would start the vehicle the other way; the tilt that holds it against the
#: disturbance — 1.8° on PX4 SIH — is no braking tilt)
STOP_M_S = 0.05
STOP_M_S2 = 0.15
#: the descent on the reckoning (m/s) and the height above the take-off ground it ends at (m)
DESCENT_M_S = 0.5
HANDOVER_AGL_M = 0.5
#: the hand-over at the latest this long (s of vehicle time) after the fault was first seen:
#: the policy's mode within 5 s of the fault, the mode change confirmed within 1 s of it
HANDOVER_S = 3.0
#: ticks kept for the reckoning (wall s)
HISTORY_S = 3.0
#: the GPS receiver's velocity starts the reckoning when its fix came at most this long (vehicle
#: s) before the trusted tick (GPS_RAW_INT at 5 Hz: 0.2 s apart)
GPS_MAX_AGE_S = 0.5


def gps_velocity(msg) -> np.ndarray | None:
    """The horizontal velocity (model frame, m/s) a GPS_RAW_INT with a 3D fix reports, or None."""
    if msg is None or msg.fix_type < GOOD_FIX:
        return None
    return frames.gps_ground_velocity_nwu(int(msg.vel), int(msg.cog))


class TickHistory:
    """The recent ticks: (wall s, vehicle s, measured x, body thrust sent N, d̂ m/s², the GPS
    receiver's horizontal velocity if a fix came since the tick before, else None)."""

    def __init__(self, rate_hz: float, speed: float = 1.0) -> None:
        self.ticks: deque = deque(maxlen=max(8, int(HISTORY_S * rate_hz * max(speed, 1.0)) + 1))

    def add(self, wall_s: float, t_s: float, x, thrust_n: float, d_hat_m_s2, gps_v_m_s=None) -> None:
        gps = None if gps_v_m_s is None else np.asarray(gps_v_m_s, float).copy()
        self.ticks.append(
            (
                wall_s,
                t_s,
                np.asarray(x, float).copy(),
                float(thrust_n),
                np.asarray(d_hat_m_s2, float).copy(),
                gps,
            )
        )


class Brake:
    """Made when the estimator guard first sees a fault: the reckoned state (:meth:`state`);
    from :meth:`stop` (the fault persisted) the reference at rest, until :meth:`done`."""

    def __init__(
        self, params, history: TickHistory, bad_since_wall_s: float, ground_z_m: float | None = None
    ) -> None:
        ticks = list(history.ticks)
        if not ticks:
            raise ValueError("no ticks to reckon from")
        cut = bad_since_wall_s - TRUST_MARGIN_S
        i0 = max((i for i, tk in enumerate(ticks) if tk[0] <= cut), default=None)
        #: a tick older than the trust margin was kept (False: reckoned from the oldest, untrusted)
        self.trusted = i0 is not None
        i0 = 0 if i0 is None else i0
        # the last fix at or before the trusted tick, if recent: its receiver velocity is the truth's
        fix = max((i for i in range(i0 + 1) if ticks[i][5] is not None), default=None)
        self.from_gps = fix is not None and ticks[i0][1] - ticks[fix][1] <= GPS_MAX_AGE_S
        if self.from_gps:
            i0 = fix
        _, t0, x0, thrust, d0, gps = ticks[i0]
        x0 = x0.copy()
        if self.from_gps:
            x0[1], x0[3] = gps
        self.trusted_age_s = ticks[-1][1] - t0  # vehicle s reckoned before the brake began
        #: the disturbance estimate as it was then (the observer has since seen the corrupted estimate)
        self.d_hat_m_s2 = d0
        self.reckoner = DeadReckoner(params, x0, t0, d0)
        for _, t, x, th, _, _ in ticks[i0 + 1 :]:
            self.reckoner.advance(t, x, thrust)  # the thrust sent at the previous tick acts over the interval
            thrust = th
        self.thrust_n = thrust
        self.seen_s = ticks[-1][1]  # vehicle s: the fault first seen
        self.ground_z_m = ground_z_m  # the take-off ground (None: not known)
        self.why: str | None = None  # the fault that persisted (None: it may still clear)
        self.start_s = self.start_speed_m_s = self.height_m = self.yaw_ref = None

    @property
    def stopping(self) -> bool:
        """The vehicle is being brought to rest (from the fault's first sight)."""
        return self.start_s is not None

    def begin(self, t_s: float, x) -> None:
        """The brake from now (the fault first seen): the vehicle brought to rest at its height."""
        if self.start_s is None:
            self.start_s = float(t_s)
            self.start_speed_m_s = self.reckoner.horizontal_speed_m_s
            self.height_m = float(x[4])

    def stop(self, why: str, t_s: float, x) -> None:
        """The fault persisted: the flight ends once the vehicle is at rest (:meth:`done`)."""
        self.begin(t_s, x)
        self.why = why

    def state(self, t_s: float, x_measured) -> np.ndarray:
        """The state the regulator answers: the measured one with p, v reckoned to ``t_s``."""
        return self.reckoner.advance(t_s, x_measured, self.thrust_n)

    def sent(self, thrust_n: float) -> None:
        self.thrust_n = float(thrust_n)

    def _floor_m(self) -> float:
        return -np.inf if self.ground_z_m is None else self.ground_z_m + HANDOVER_AGL_M

    def reference(self, x, w, t_s: float) -> np.ndarray:
        """At rest where the reckoning says the vehicle is, yaw kept, the height coming down at
        DESCENT_M_S from where the stop began to HANDOVER_AGL_M above the ground (s of vehicle
        time ``t_s``; none below the brake's height on a flight that did not start on the ground)."""
        if self.yaw_ref is None:
            self.yaw_ref = float(w[12])
        ref = np.zeros_like(np.asarray(w, float))
        z = self.height_m
        if self.ground_z_m is not None:
            z = max(
                self.height_m - DESCENT_M_S * max(float(t_s) - self.start_s, 0.0), min(self._floor_m(), z)
            )
            ref[9] = -DESCENT_M_S if z > self._floor_m() else 0.0
        ref[0], ref[4], ref[8], ref[12] = x[0], x[2], z, self.yaw_ref
        return ref

    def done(self, t_s: float, z_m: float | None = None) -> str | None:
        """Why the brake is over (None: still braking); ``z_m`` the height measured (for the summary)."""
        v = self.reckoner.horizontal_speed_m_s
        a = float(np.hypot(*self.reckoner.acceleration_m_s2))
        low = "" if self.ground_z_m is None or z_m is None else f", at {z_m - self.ground_z_m:.1f} m"
        if v < STOP_M_S and a < STOP_M_S2:
            return (
                f"braked from {self.start_speed_m_s:.2f} m/s to {v:.2f} m/s in {t_s - self.start_s:.2f} s"
                f"{low} (dead-reckoned)"
            )
        if t_s - self.seen_s >= HANDOVER_S:
            return (
                f"braked {t_s - self.start_s:.2f} s: {self.start_speed_m_s:.2f} m/s to {v:.2f} m/s{low} "
                "(dead-reckoned)"
            )
        return None
