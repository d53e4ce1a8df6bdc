"""Mission → Bézier segments (section 3.1, 3.3) → exosystem initial conditions (eq. (22)).

Pure: takes waypoints and times, returns frozen dataclasses and arrays.  Two ways to get
the construction points:

* ``c1`` — the paper's rule (docs/theory.md §3, reverse-engineered from the example and exact to
  every printed digit): segment 1 takes both points as given; a later segment's missing
  first point comes from *time-scaled C1 continuity*
  P1_j = P3_{j−1} + (T_j/T_{j−1})(P3_{j−1} − P2_{j−1}); intermediate segments take their
  second point as given; a closed path's last second point comes from C1 closure with
  segment 1, P2_N = P0_1 − (T_N/T_1)(P1_1 − P0_1); an open path's last second point is the
  end waypoint (zero end velocity) unless given.
* ``c2`` — the C2 cubic spline through the waypoints at their times (periodic when closed,
  clamped with zero end velocities when open; the knot velocities from the spline's linear
  system, :func:`spline_velocities`), converted to Bézier form:
  P1 = P0 + T/3 B′(t_j), P2 = P3 − T/3 B′(t_{j+1}).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .exosystem import HybridExosystem, flow, turn_back


@dataclass(frozen=True)
class Segment:
    """One cubic Bézier segment on [t_start_s, t_end_s] (model frame, metres)."""

    index: int  # from 1, as in the paper
    t_start_s: float
    t_end_s: float
    control_points_m: np.ndarray  # (4, 3): P0 (waypoint), P1, P2 (construction), P3 (next waypoint)

    @property
    def duration_s(self) -> float:
        return self.t_end_s - self.t_start_s

    def derivatives_at_start(self) -> np.ndarray:
        """[B, B′, B″, B‴] at t_start per axis, shape (4, 3) — the exosystem's w0 (eq. (22))."""
        p0, p1, p2, p3 = self.control_points_m
        T = self.duration_s
        return np.array(
            [
                p0,
                3.0 * (p1 - p0) / T,
                6.0 * (p0 - 2.0 * p1 + p2) / T**2,
                6.0 * (-p0 + 3.0 * p1 - 3.0 * p2 + p3) / T**3,
            ]
        )

    def lowest_point(self) -> tuple[float, float]:
        """(t, z) of the segment's lowest point, exactly: z(s) is a cubic in s ∈ [0, 1]; its
        minimum lies at an end or at a root of the quadratic z′(s) (Bernstein derivative)."""
        z0, z1, z2, z3 = self.control_points_m[:, 2]
        a, b, c = z1 - z0, z2 - z1, z3 - z2  # z′(s)/3 = a (1−s)² + 2 b (1−s) s + c s²
        cand = [0.0, 1.0]
        for r in (
            np.roots([a - 2.0 * b + c, 2.0 * (b - a), a]) if abs(a - 2.0 * b + c) + abs(b - a) > 0 else []
        ):
            if abs(r.imag) < 1e-12 and 0.0 < r.real < 1.0:
                cand.append(float(r.real))
        s = np.array(cand)
        z = (1 - s) ** 3 * z0 + 3 * (1 - s) ** 2 * s * z1 + 3 * (1 - s) * s**2 * z2 + s**3 * z3
        k = int(np.argmin(z))
        return self.t_start_s + float(s[k]) * self.duration_s, float(z[k])

    def position(self, t) -> np.ndarray:
        """B(t) by the Bernstein form (independent of the exosystem's Taylor form)."""
        s = (np.asarray(t, float) - self.t_start_s) / self.duration_s
        p0, p1, p2, p3 = self.control_points_m
        s = s[..., None]
        return (1 - s) ** 3 * p0 + 3 * s * (1 - s) ** 2 * p1 + 3 * s**2 * (1 - s) * p2 + s**3 * p3


def c1_control_points(waypoints_m, times_s, closed: bool, given: list[dict]) -> list[np.ndarray]:
    """Construction points by the paper's rule; ``given[j]`` may hold ``p1_m`` / ``p2_m``.

    Raises :class:`InputError` naming the segment when a required point is missing.
    """
    P = np.asarray(waypoints_m, float)
    t = np.asarray(times_s, float)
    n = len(P) - 1
    T = np.diff(t)
    given = list(given) + [{}] * (n - len(given))
    out = []
    for j in range(n):
        g = given[j]
        if j == 0:
            if "p1_m" not in g or "p2_m" not in g:
                raise InputError("segments[1]: c1 mode needs both p1_m and p2_m for the first segment")
            p1 = np.asarray(g["p1_m"], float)
        elif "p1_m" in g:
            p1 = np.asarray(g["p1_m"], float)
        else:
            prev = out[-1]
            p1 = prev[3] + (T[j] / T[j - 1]) * (prev[3] - prev[2])
        last = j == n - 1
        if "p2_m" in g:
            p2 = np.asarray(g["p2_m"], float)
        elif last and closed and n > 1:
            first = out[0]
            p2 = first[0] - (T[j] / T[0]) * (first[1] - first[0])
        elif last:
            p2 = P[j + 1].copy()
        else:
            raise InputError(f"segments[{j + 1}]: c1 mode needs p2_m for an intermediate segment")
        out.append(np.array([P[j], p1, p2, P[j + 1]]))
    return out


def spline_velocities(P: np.ndarray, t: np.ndarray, closed: bool) -> np.ndarray:
    """The knot velocities of the C2 cubic spline through ``P`` at times ``t`` (rows: knots).

    Second-derivative continuity at a knot i between spans h_{i−1} and h_i reads
    h_i v_{i−1} + 2 (h_{i−1} + h_i) v_i + h_{i−1} v_{i+1}
    = 3 [h_i (P_i − P_{i−1}) / h_{i−1} + h_{i−1} (P_{i+1} − P_i) / h_i];
    clamped (open): v_0 = v_n = 0; periodic (closed, P_n = P_0): the rows wrap and v_n = v_0.
    The same spline as scipy's ``CubicSpline`` with ``bc_type`` clamped / periodic (a test
    compares them); solved here by one small dense solve, which keeps ``check`` from importing
    scipy.interpolate (≈ 0.2 s of start-up)."""
    n = len(P) - 1
    h = np.diff(t)
    m = n if closed else n + 1  # unknowns: v_0..v_{n-1} (periodic) or v_0..v_n
    A = np.zeros((m, m))
    rhs = np.zeros((m, P.shape[1]))
    if not closed:
        A[0, 0] = A[n, n] = 1.0  # clamped: zero end velocities
    for i in range(0 if closed else 1, n):
        ip, inx = (i - 1) % n, (i + 1) % n if closed else i + 1
        hp, hi = h[(i - 1) % n], h[i]
        A[i, ip] += hi
        A[i, i] += 2.0 * (hp + hi)
        A[i, inx] += hp
        p_prev = P[(i - 1) % n] if closed else P[i - 1]
        rhs[i] = 3.0 * (hi * (P[i] - p_prev) / hp + hp * (P[i + 1] - P[i]) / hi)
    v = np.linalg.solve(A, rhs)
    return np.vstack([v, v[:1]]) if closed else v


def c2_control_points(waypoints_m, times_s, closed: bool) -> list[np.ndarray]:
    """Construction points of the C2 cubic spline through the waypoints."""
    P = np.asarray(waypoints_m, float)
    t = np.asarray(times_s, float)
    v = spline_velocities(P, t, closed)
    out = []
    for j in range(len(P) - 1):
        T = t[j + 1] - t[j]
        out.append(np.array([P[j], P[j] + T / 3.0 * v[j], P[j + 1] - T / 3.0 * v[j + 1], P[j + 1]]))
    return out


def build_segments(
    waypoints_m, times_s, *, closed: bool, continuity: str, given: list[dict] | None = None
) -> list[Segment]:
    """The mission's Bézier segments (model frame)."""
    t = np.asarray(times_s, float)
    if continuity == "c1":
        cps = c1_control_points(waypoints_m, t, closed, given or [])
    elif continuity == "c2":
        if given:
            raise InputError(
                "segments: construction points are not allowed in c2 mode (they come from the spline)"
            )
        cps = c2_control_points(waypoints_m, t, closed)
    else:
        raise InputError(f"continuity: unknown mode {continuity!r} (choose c1 or c2)")
    return [Segment(j + 1, float(t[j]), float(t[j + 1]), cp) for j, cp in enumerate(cps)]


def exosystem_for(
    segments: list[Segment], yaw_rad: float = 0.0, start_yaw_rad: float | None = None
) -> HybridExosystem:
    """Hybrid exosystem (eq. (25)–(29)) of the segments: w0_j per segment, yaw chain held.

    w is ordered as Q expects: [x, x′, x″, x‴, y, …, z, …, ψ, ψ′, ψ″, ψ‴].  With
    ``start_yaw_rad`` the first segment turns from it to ``yaw_rad`` along the cubic
    ψ(τ) = ψ_s + Δ(3τ² − 2τ³) (zero yaw rate at both ends; Δ wrapped to [−π, π)).
    """
    w0 = []
    for seg in segments:
        d = seg.derivatives_at_start()  # (4 derivs, 3 axes)
        yaw = [yaw_rad, 0.0, 0.0, 0.0]
        if start_yaw_rad is not None and seg is segments[0]:
            delta = (yaw_rad - start_yaw_rad + np.pi) % (2 * np.pi) - np.pi
            T = seg.duration_s
            yaw = [start_yaw_rad, 0.0, 6.0 * delta / T**2, -12.0 * delta / T**3]
        w0.append(np.concatenate([d[:, 0], d[:, 1], d[:, 2], yaw]))
    end = segments[-1].control_points_m[3]
    hold = np.zeros(16)
    hold[[0, 4, 8, 12]] = [end[0], end[1], end[2], yaw_rad]
    t = np.array([s.t_start_s for s in segments] + [segments[-1].t_end_s])
    arrival = flow(w0[-1], segments[-1].duration_s)
    arrival[[12, 13, 14, 15]] = hold[12:]  # the yaw is held at the end (only a lead-in turns it)
    if (
        np.abs((arrival - hold)[[0, 1, 2, 4, 5, 6, 8, 9, 10]]).max() < 1e-9
    ):  # at rest, unaccelerated, on the waypoint
        return HybridExosystem(t, np.array(w0), hold)
    back, piece_s = turn_back(arrival, hold)
    return HybridExosystem(
        t,
        np.array(w0),
        hold,
        w_back=back,
        back_starts_s=piece_s * np.arange(len(back)),
        back_s=piece_s * len(back),
    )
