"""The two plants the regulator can be designed for: ``rotor`` and ``attitude``.

Each is a nonlinear right-hand side (from :mod:`gcs_regulator.theory.model`), its trim and its
exact linearisation ``(A, B)`` at that trim, with the output matrix C of eq. (9)
(corrected: x, y, z, ψ).  The design machinery only ever sees ``(A, B, C)``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from . import model
from ..errors import InputError
from .vehicle import Vehicle

PLANT_NAMES = ("rotor", "attitude")


def output_matrix() -> np.ndarray:
    """C (4×12): the outputs x, y, z, ψ, i.e. C(1,1)=C(2,3)=C(3,5)=C(4,11)=1 (eq. (9), corrected)."""
    c = np.zeros((4, 12))
    c[0, 0] = c[1, 2] = c[2, 4] = c[3, 10] = 1.0
    return c


@dataclass(frozen=True)
class Plant:
    """A plant for the regulator: ẋ = f(x, u) and its linearisation at the trim.

    The linear model acts on deviations: ẋ = A x + B (u − u_trim); the trim state is hover
    at the origin (x_trim = 0), so positions are absolute.
    """

    name: str
    vehicle: Vehicle
    input_names: tuple[str, ...]
    rhs: Callable = field(repr=False)  # model kernel rhs(x, u, p, out), state-first
    u_trim: np.ndarray = field(repr=False)
    A: np.ndarray = field(repr=False)
    B: np.ndarray = field(repr=False)
    C: np.ndarray = field(repr=False)

    def f(self, x, u) -> np.ndarray:
        """Nonlinear ẋ for ``x`` (..., 12), ``u`` (..., 4)."""
        xs = np.moveaxis(np.asarray(x), -1, 0)
        us = np.moveaxis(np.asarray(u), -1, 0)
        out = np.empty(
            np.broadcast_shapes(xs.shape, (12,) + us.shape[1:]), dtype=np.result_type(xs, us, float)
        )
        self.rhs(xs, us, self.vehicle.as_array(), out)
        return np.moveaxis(out, 0, -1)


def linearise(rhs, vehicle: Vehicle, x0: np.ndarray, u0: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Exact (complex-step) linearisation of ``rhs`` at ``(x0, u0)``."""
    return model.jacobians(rhs, np.asarray(x0, float), np.asarray(u0, float), vehicle.as_array(), len(u0))


def rotor_plant(vehicle: Vehicle | None = None) -> Plant:
    """The paper's plant: inputs are the four rotor speeds (rad/s), trim u0 = sqrt(mg/4b)."""
    vehicle = vehicle or Vehicle()
    u0 = np.full(4, vehicle.hover_rotor_speed_rad_s)
    a, b = linearise(model.rotor_rhs, vehicle, np.zeros(12), u0)
    return Plant("rotor", vehicle, model.ROTOR_INPUTS, model.rotor_rhs, u0, a, b, output_matrix())


def attitude_plant(vehicle: Vehicle | None = None) -> Plant:
    """What SET_ATTITUDE_TARGET commands: thrust (N) and roll/pitch/yaw setpoints (rad, FLU).

    Trim: hover thrust m g, level, yaw 0.
    """
    vehicle = vehicle or Vehicle()
    v0 = np.array([vehicle.weight_n, 0.0, 0.0, 0.0])
    a, b = linearise(model.attitude_rhs, vehicle, np.zeros(12), v0)
    return Plant("attitude", vehicle, model.ATTITUDE_INPUTS, model.attitude_rhs, v0, a, b, output_matrix())


def make_plant(name: str, vehicle: Vehicle | None = None) -> Plant:
    if name == "rotor":
        return rotor_plant(vehicle)
    if name == "attitude":
        return attitude_plant(vehicle)
    raise InputError(f"plant: unknown plant {name!r} (choose one of {', '.join(PLANT_NAMES)})")
