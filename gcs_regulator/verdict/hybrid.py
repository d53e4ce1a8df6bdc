"""The loop as flown through the hybrid exosystem (docs/theory.md §7f, §7h): its state at the
mission's start — after a survey hover or not —, the flight through every jump, and each
segment's own samples as the vehicle flies them.  :mod:`gcs_regulator.verdict.flown` takes the
worst case's dwell times from them, :mod:`gcs_regulator.verdict.probable` the probable answer.
Pure: no I/O.
"""

from __future__ import annotations

import numpy as np

from ..theory.design import Design
from ..theory.exosystem import flow
from .period_map import SampledLoop, exo_powers, propagate, with_reference


def start_columns(loop: SampledLoop, x_start, settled_s: float | None = None) -> np.ndarray:
    """The loop's state at the mission's start, (nz, 4): column 0 the reference's part (the
    vehicle at ``x_start``, the estimators and the inputs in the pipeline at rest), columns
    1–3 the response to a unit constant disturbance d̄ along x, y, z.

    ``settled_s`` None: the disturbance estimate starts at 0, the whole of d̄ unknown (the
    mission's own start).  A number: the start is a hover in which the loop has flown that
    long with d̄ acting — the d̄ columns are the period map's own hover propagated over it
    (exact on the linear loop: the observer's estimation error and the lean into the wind it
    leaves; docs/theory.md §7h), so after a hover of a few observer time constants d̄ no longer
    moves the error at all."""
    n, nz, db = loop.n_x, loop.n_z, loop.dbar_start
    z0 = np.zeros((nz, 4))
    z0[:n, 0] = x_start
    z0[n : 2 * n, 0] = x_start
    z0[db : db + 3, 1:] = np.eye(3)
    if settled_s:
        periods = max(int(round(float(settled_s) / loop.period_s)), 1)
        z0[:, 1:] = np.linalg.matrix_power(loop.F, periods) @ z0[:, 1:]
    return z0


def hybrid_flight(loop: SampledLoop, design: Design, exo, x_start, settled_s: float | None = None):
    """The loop as flown through the hybrid exosystem ``exo`` from ``x_start``, up to the sample
    that first sees the last waypoint: (Z (K + 1, nz, 4), K, the exosystem-augmented powers).

    The first tick updates neither estimator (``fly``'s need a previous sample) unless the start
    is a settled hover; then a piece per segment the look-ahead w(t_k + τ) is in.  Z's columns
    are :func:`start_columns`'."""
    h, tau = loop.period_s, loop.delay_s
    jumps = np.asarray(exo.t_jumps_s, float)
    nz = loop.n_z
    z0 = start_columns(loop, x_start, settled_s)
    P = exo_powers(loop, design.S)
    K_main = max(int(np.ceil((jumps[-1] - tau) / h - 1e-9)), 1)
    Z = np.empty((K_main + 1, nz, 4))
    Z[0] = z0
    zeta = np.vstack([z0, np.zeros((6, 4)), np.zeros((loop.L.shape[0], 4))])
    zeta[nz + 6 :, 0] = loop.L @ exo(np.array([tau]))[0]
    Z[1] = (loop.T if settled_s else loop.T_first) @ zeta
    k = 1
    for j in range(len(jumps) - 1):
        k_end = min(max(int(np.ceil((jumps[j + 1] - tau) / h - 1e-9)), k), K_main)
        if k_end > k:
            w_ahead = flow(exo.w0[j], k * h + tau - jumps[j])
            Z[k : k_end + 1] = propagate(P, with_reference(Z[k], w_ahead), k_end - k)[:, :nz]
            k = k_end
    return Z, K_main, P


def segment_samples(loop: SampledLoop, design: Design, exo, Z: np.ndarray, P: np.ndarray) -> list:
    """Per segment, the samples the vehicle flies of it (t_j ≤ t_k < t_{j+1}) as flown — the
    hybrid flight's states, the look-ahead on the next segment where ``fly``'s is — each judged
    against its own segment's reference: (times from t_j (K,), nominal errors (K, p), the unit
    constants' responses (K, p, 3), the first sample's index, the period).  The last segment's
    samples past the hybrid flight's end follow its cubic (at most the delay's worth)."""
    h = loop.period_s
    jumps = np.asarray(exo.t_jumps_s, float)
    K_main = len(Z) - 1
    k_stop = int(np.ceil(jumps[-1] / h - 1e-9))  # the first sample at or after the last waypoint
    if k_stop > K_main:
        w_ahead = flow(exo.w0[-1], K_main * h + loop.delay_s - jumps[-2])
        tail = propagate(P, with_reference(Z[K_main], w_ahead), k_stop - K_main)[1:, : loop.n_z]
        Z = np.concatenate([Z, tail])
    out = []
    for j in range(len(jumps) - 1):
        k0 = int(np.ceil(jumps[j] / h - 1e-9))
        k1 = max(int(np.ceil(jumps[j + 1] / h - 1e-9)), k0 + 1)
        ts = np.arange(k0, k1) * h
        ws = flow(np.broadcast_to(exo.w0[j], (len(ts), exo.w0[j].size)), ts - jumps[j])
        Y = loop.C_z @ Z[k0:k1]
        out.append((ts - jumps[j], Y[:, :, 0] - ws @ design.Q.T, Y[:, :, 1:], k0, h))
    return out
