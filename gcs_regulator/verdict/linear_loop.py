"""The continuous closed loop on the linear model (eq. (14)): its transition over a segment and
its response on a grid (eq. (33)), with the matrix exponentials memoised for the tries of a
lead-in.  Pure: no I/O."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..theory.design import Design
from ..theory.dwell import Modes
from ..theory.exosystem import flow
from .memo import by_identity


def augmented_matrix(design: Design) -> np.ndarray:
    """[[A − BK, BL], [0, S]] (eq. (14)), acting on [x; w]."""
    n, r = design.A1.shape[0], design.S.shape[0]
    top = np.hstack([design.A1, design.plant.B @ design.L])
    bottom = np.hstack([np.zeros((r, n)), design.S])
    return np.vstack([top, bottom])


@by_identity
def transition(design: Design, duration_s: float) -> np.ndarray:
    """e^{[[A − BK, BL], [0, S]] t} over one segment (eq. (14)): the same for every try of a lead-in."""
    return sla.expm(augmented_matrix(design) * duration_s)


@by_identity
def expm(A: np.ndarray, t: float) -> np.ndarray:
    """e^{A t} of a matrix no one changes (a design's, or a memoised error system's)."""
    return sla.expm(A * t)


def propagate_linear(design: Design, x0: np.ndarray, w0: np.ndarray, duration_s: float) -> np.ndarray:
    """State of the linear closed loop after ``duration_s`` within one segment (exact, expm)."""
    z = transition(design, float(duration_s)) @ np.concatenate([x0, w0])
    return z[: x0.shape[0]]


def linear_response(
    design: Design, modes: Modes, eps0: np.ndarray, w0: np.ndarray, dt: np.ndarray
) -> np.ndarray:
    """x(t_j + dt) = e^{A1 dt} ε0 + Π e^{S dt} w0 (eq. (33)), shape (T, n)."""
    c = modes.W @ eps0
    e = np.exp(np.multiply.outer(dt, modes.lam)) * c  # (T, n)
    return (e @ modes.V.T).real + flow(np.broadcast_to(w0, (dt.size, w0.size)), dt) @ design.Pi.T
