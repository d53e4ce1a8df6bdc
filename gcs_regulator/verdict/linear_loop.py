"""The continuous closed loop on the linear model (eq. (14)): its transition over a segment, its
response on a grid (eq. (33)) and its robust dwell times over a box of constant disturbances
(docs/theory.md §7), with the matrix exponentials memoised for the tries of a lead-in.  Pure: no I/O."""

from __future__ import annotations

import numpy as np
import scipy.linalg as sla

from ..theory.design import Design
from ..theory.disturbance import DisturbanceModel, box_vertices, error_system, steady_offset
from ..theory.dwell import Modes, dwell_times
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


@by_identity
def _error_system_modes(design: Design, dm: DisturbanceModel | None, delay_s: float):
    """The error system (:func:`error_system`) and its modes, once per design and model."""
    Aa, Ca, Ma = error_system(design, dm, delay_s)
    return Aa, Ca, Ma, Modes.of(Aa, Ca)


def robust_dwell_times(
    design: Design,
    dm: DisturbanceModel | None,
    eps0s: list,
    durations_s: list,
    box_m_s2,
    eps_s: float,
    delay_s: float = 0.0,
    settled_s: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """The robust dwell time of every segment: the largest exact dwell time over the box's vertices,
    and the largest modal bound over them (the bound is convex in d too: rigorous for the box).

    The error is affine in d and its norm convex, so the supremum over the box is attained at
    a vertex for every t (docs/theory.md §7): the result is exact, not a bound.  ``eps0s``
    are the nominal (d = 0) state errors after each jump (the jump of Π w between segments
    does not depend on d, so only the d-part is propagated).  With the internal model the
    augmented error ξ = [x̃; d̃] starts at [ε0; 0] + [−Π_d; I] d and decays; without it x̃
    carries a steady offset −C A1⁻¹ E d (∞ when that alone reaches ε_s).  ``settled_s``: the
    start is a hover the loop has flown that long under d (the d-part propagated over it).
    """
    verts = box_vertices(box_m_s2)
    Aa, Ca, Ma, modes = _error_system_modes(design, dm, float(delay_s))
    out = np.zeros(len(eps0s))
    bound = np.zeros(len(eps0s))
    if dm is not None:
        M = Ma if not settled_s else expm(Aa, float(settled_s)) @ Ma  # ξ(0) = ξ_nominal + M d
        for j, eps0 in enumerate(eps0s):
            xi = np.concatenate([eps0, np.zeros(3)])
            r = dwell_times(modes, Ca, xi + verts @ M.T, eps_s)
            out[j], bound[j] = float(np.max(r.exact_s)), float(np.max(r.bound_s))
            M = expm(Aa, float(durations_s[j])) @ M
        return out, bound
    # the plain regulator: x̃(t) = e^{A1 t}(x̃0 + A1⁻¹ E d) − A1⁻¹ E d
    E = Ma
    A1inv_E = np.linalg.solve(design.A1, E)
    offset = steady_offset(design, verts)
    N = np.zeros_like(E)  # x̃0 = ε0 + N d
    if settled_s:
        N = expm(design.A1, float(settled_s)) @ A1inv_E - A1inv_E
    for j, eps0 in enumerate(eps0s):
        rows = eps0 + verts @ (N + A1inv_E).T
        r = dwell_times(modes, Ca, rows, eps_s, offset=offset)
        out[j], bound[j] = float(np.max(r.exact_s)), float(np.max(r.bound_s))
        N = expm(design.A1, float(durations_s[j])) @ (N + A1inv_E) - A1inv_E
    return out, bound
