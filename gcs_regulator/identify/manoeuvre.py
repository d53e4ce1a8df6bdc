"""The identification manoeuvre ``fly --identify`` flies (docs/theory.md §7b): attitude and
thrust doublets in hover at the mission's first waypoint, then a horizontal sweep for the drag —
and where in its log the vehicle is quiet (the floors' samples).  Pure: no I/O."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from ..mission.core import Mission

#: ``fly --identify``: the manoeuvre flown in hover (s of its clock) — per axis a doublet on the
#: attitude setpoint (rad) and a thrust doublet (fraction of the weight), twice; small enough
#: to stay inside the safety box (tilt ≤ 10°, ≤ 1 m from the hover point)
IDENT_DOUBLETS = (  # (start s, half period s, axis 0 thrust / 1 roll / 2 pitch / 3 yaw, amplitude)
    (2.0, 0.6, 1, math.radians(4.0)),
    (5.0, 0.6, 2, math.radians(4.0)),
    (8.0, 1.0, 3, math.radians(10.0)),
    (11.5, 0.8, 0, 0.10),
    (15.0, 0.4, 1, math.radians(5.0)),
    (17.5, 0.4, 2, math.radians(5.0)),
    (20.0, 0.6, 3, math.radians(12.0)),
    (23.0, 0.5, 0, 0.12),
)
#: the doublets end by then (s); a horizontal sweep follows for the drag, which the doublets
#: barely excite (±0.04 m/s: the drag came out 0.30 and 0.56 on two identical flights):
#: ±IDENT_SWEEP_M along x then y, a leg every IDENT_SWEEP_LEG_S, stopping at each point
#: (peak 0.5 m/s, 0.67 m/s² — tilt 4° —, inside the box)
IDENT_DOUBLETS_S = 27.0
IDENT_SWEEP_M = 0.5
IDENT_SWEEP_LEG_S = 3.0
#: the manoeuvre's own tolerance (m): it is judged by its box, not by the mission's ε_s
IDENT_PERMISSIBLE_ERROR_M = 0.05
IDENT_SWEEP = ((1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0), (0.0, 0.0))  # in units of IDENT_SWEEP_M
IDENT_S = IDENT_DOUBLETS_S + IDENT_SWEEP_LEG_S * len(IDENT_SWEEP)
IDENT_BOX_M = 1.0
#: an identification flight's mission is named for the mission it hovers at, with this suffix
IDENT_SUFFIX = "-identify"
#: after a doublet the regulator's response settles in this long (s): the loop's slowest modes
#: (α 1.27 1/s) leave e⁻²·⁵ of it; the noise and the gusts are measured outside
IDENT_SETTLE_S = 2.0


def excitation(t_s: float) -> np.ndarray:
    """What the identification manoeuvre adds to the regulator's [thrust/weight, φ, θ, ψ] at ``t_s``."""
    out = np.zeros(4)
    for t0, half, axis, amp in IDENT_DOUBLETS:
        if t0 <= t_s < t0 + half:
            out[axis] += amp
        elif t0 + half <= t_s < t0 + 2 * half:
            out[axis] -= amp
    return out


def manoeuvre_quiet(t_mission_s) -> np.ndarray:
    """Per mission time (s): outside every doublet of the identification manoeuvre and its
    :data:`IDENT_SETTLE_S` — where the vehicle's wander is its noise and its disturbance the
    air's, not the doublets' transients (the model's mismatch in a 4° step is no gust)."""
    t = np.asarray(t_mission_s, float)
    quiet = np.ones(t.shape, bool)
    for t0, half, _axis, _amp in IDENT_DOUBLETS:
        quiet &= ~((t >= t0) & (t < t0 + 2 * half + IDENT_SETTLE_S))
    return quiet


def identification_mission(mission: Mission) -> Mission:
    """What ``fly --identify`` flies while :func:`excitation` plays on top of the regulator:
    a hover at the mission's first waypoint for :data:`IDENT_DOUBLETS_S`, then the horizontal
    sweep, every leg a cubic that starts and stops at rest (construction points on its ends)."""
    p = np.asarray(mission.waypoints_m[0], float)
    points = [p, p] + [p + IDENT_SWEEP_M * np.array([dx, dy, 0.0]) for dx, dy in IDENT_SWEEP]
    times = [0.0, IDENT_DOUBLETS_S] + [
        IDENT_DOUBLETS_S + IDENT_SWEEP_LEG_S * (k + 1) for k in range(len(IDENT_SWEEP))
    ]
    construction = ({"p1_m": p.tolist(), "p2_m": p.tolist()},) + tuple(
        {"p2_m": q.tolist()} for q in points[2:]
    )
    return dataclasses.replace(
        mission,
        name=mission.name + IDENT_SUFFIX,
        waypoints_m=np.vstack(points),
        times_s=np.array(times),
        closed=False,
        continuity="c1",
        construction=construction,
        start_state=None,
        start_yaw_rad=None,
        permissible_error_m=max(mission.permissible_error_m, IDENT_PERMISSIBLE_ERROR_M),
    )
