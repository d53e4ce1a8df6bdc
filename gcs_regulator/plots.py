"""Figures (matplotlib, Agg backend): the shell that turns reports into PNGs."""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def path_axes(ax, segments, flown=None, planned_label="planned path"):
    """Draw the Bézier path (Fig. 3 style) with waypoints and construction points on a 3-D axis."""
    for seg in segments:
        t = np.linspace(seg.t_start_s, seg.t_end_s, 100)
        p = seg.position(t)
        ax.plot(p[:, 0], p[:, 1], p[:, 2], color="tab:blue", lw=1.5, label=planned_label if seg.index == 1 else None)
        cp = seg.control_points_m
        ax.plot(cp[:, 0], cp[:, 1], cp[:, 2], ":", color="gray", lw=0.8)
        ax.scatter(cp[1:3, 0], cp[1:3, 1], cp[1:3, 2], marker="x", color="gray", s=20, label="construction points" if seg.index == 1 else None)
    wp = np.array([s.control_points_m[0] for s in segments] + [segments[-1].control_points_m[3]])
    ax.scatter(wp[:, 0], wp[:, 1], wp[:, 2], color="tab:red", s=40, depthshade=False, label="mandatory waypoints")
    for i, p in enumerate(wp[:-1] if np.allclose(wp[0], wp[-1]) else wp, start=1):
        ax.text(p[0], p[1], p[2], f" P{i}", fontsize=8)
    if flown is not None:
        ax.plot(flown[:, 0], flown[:, 1], flown[:, 2], color="tab:orange", lw=1.0, label="flown")
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y west (m)")
    ax.set_zlabel("z up (m)")
    ax.legend(fontsize=7, loc="upper left")


def check_figure(report, path: str) -> None:
    """``check --plot``: the 3-D path and the predicted error norm per segment with ε_s."""
    plt = _plt()
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    segs = report.mission.segments()
    path_axes(ax, segs, flown=report.x_grid[:, [0, 2, 4]], planned_label="planned path")
    ax.lines[-1].set_label("predicted (linear)")
    ax.set_title(f"{report.mission.name}: path")
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.semilogy(report.t_grid_s, np.maximum(report.error_grid_m, 1e-9), lw=1, label="predicted ||e(t)||")
    eps = report.mission.permissible_error_m
    ax2.axhline(eps, color="tab:red", ls="--", lw=1, label=f"eps_s = {eps:g} m")
    for s in report.segments:
        ax2.axvline(s.t_start_s, color="gray", lw=0.5)
        ax2.axvline(s.t_start_s + s.dwell_time_exact_s, color="tab:green", lw=0.8, ls=":")
        ax2.text(s.t_start_s, eps * 3, f" j={s.index}\n {'PASS' if s.feasible else 'FAIL'}", fontsize=7)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("output error norm (m)")
    ax2.set_title(f"design {report.design.plant.name}/{report.design.gain}, alpha = {report.alpha:.3f}; green: exact dwell")
    ax2.legend(fontsize=8)
    ax2.grid(True, which="both", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
