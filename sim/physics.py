"""The built-in vehicle's physics in vehicle time: the nonlinear model (compiled fixed-step
RK4, :mod:`gcs_regulator.theory.kernels`), its attitude loop and rotor limits, the ground and a
launch pad, constant wind.  No I/O and no clock: it advances when told to.
"""

from __future__ import annotations

import math

import numpy as np

from gcs_regulator.theory.kernels import compiled
from gcs_regulator.theory.vehicle import Vehicle

PAD_RADIUS_M = 0.5
#: at most this many RK4 steps per kernel call (keeps telemetry on its due times)
MAX_STEPS_PER_CALL = 10


class Physics:
    """The rigid body x (12 states, model frame NWU/FLU) at time ``t`` (s of vehicle time).

    Time comes from an integer step count (``t = steps · h``), so it never drifts.
    """

    def __init__(
        self, vehicle: Vehicle, start_nwu, ground_z_m: float | None, physics_hz: float, wind_force_n
    ) -> None:
        self.vehicle = vehicle
        self.p = vehicle.as_array()
        self.h = 1.0 / physics_hz
        self.wind = np.asarray(wind_force_n, float)
        self.x = np.zeros(12)
        sx, sy, sz, syaw = (list(start_nwu) + [0.0] * 4)[:4]
        self.x[[0, 2, 4, 10]] = [sx, sy, sz, syaw]
        # The ground plane; a start above it stands on a launch pad (radius PAD_RADIUS_M) there.
        self.ground_z = min(0.0, sz) if ground_z_m is None else min(float(ground_z_m), sz)
        self.pad = np.array([sx, sy, sz]) if sz > self.ground_z + 1e-9 else None
        self.steps = 0
        self.t = 0.0
        self.saturated = 0
        self._advance = compiled()["advance"]
        # compile now (numba compiles on the first call; seconds on a cold cache), before the
        # vehicle says its first HEARTBEAT: a ground station then never waits on the compiler
        self._advance(
            self.x.copy(), np.zeros(4), np.zeros(3), 1.0, False, self.p, self.h, 0, self.ground_z, self.wind
        )

    def set_vehicle(self, vehicle: Vehicle) -> None:
        """New physical parameters (a PARAM_SET that changes the physics)."""
        self.vehicle = vehicle
        self.p = vehicle.as_array()

    def support_z(self) -> float:
        """Height of what is under the vehicle: its launch pad, or the ground plane."""
        if (
            self.pad is not None
            and math.hypot(self.x[0] - self.pad[0], self.x[2] - self.pad[1]) <= PAD_RADIUS_M
            and self.x[4] >= self.pad[2] - 0.05
        ):
            return float(self.pad[2])
        return self.ground_z

    def on_ground(self) -> bool:
        return self.x[4] <= self.support_z() + 1e-6 and abs(self.x[5]) < 1e-6

    def steps_until(self, t_next: float) -> int:
        """How many steps (1 … MAX_STEPS_PER_CALL) reach but do not pass ``t_next``."""
        return int(max(1, min(MAX_STEPS_PER_CALL, math.floor((t_next - self.t) / self.h + 1e-9))))

    def advance(self, n: int, setpoint, ff, attitude_on: float, armed: bool) -> None:
        """``n`` RK4 steps with the attitude setpoint [thrust N, φ, θ, ψ] (model frame) held."""
        self.saturated = self._advance(
            self.x,
            np.asarray(setpoint, float),
            ff,
            attitude_on,
            armed,
            self.p,
            self.h,
            n,
            self.support_z(),
            self.wind,
        )
        self.steps += n
        self.t = self.steps * self.h
