"""Figures (matplotlib, Agg backend): the shell that turns reports into PNGs."""

from __future__ import annotations

import numpy as np


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def path_axes(ax, segments, flown=None, planned_label="planned path", flown_label="flown"):
    """Draw the Bézier path (Fig. 3 style) with waypoints and construction points on a 3-D axis,
    at equal scale on the three axes (a cube about the path and ``flown``)."""
    for seg in segments:
        t = np.linspace(seg.t_start_s, seg.t_end_s, 100)
        p = seg.position(t)
        ax.plot(
            p[:, 0],
            p[:, 1],
            p[:, 2],
            color="tab:blue",
            lw=1.5,
            label=planned_label if seg.index == 1 else None,
        )
        cp = seg.control_points_m
        ax.plot(cp[:, 0], cp[:, 1], cp[:, 2], ":", color="gray", lw=0.8)
        ax.scatter(
            cp[1:3, 0],
            cp[1:3, 1],
            cp[1:3, 2],
            marker="x",
            color="gray",
            s=20,
            label="construction points" if seg.index == 1 else None,
        )
    wp = np.array([s.control_points_m[0] for s in segments] + [segments[-1].control_points_m[3]])
    ax.scatter(
        wp[:, 0], wp[:, 1], wp[:, 2], color="tab:red", s=40, depthshade=False, label="mandatory waypoints"
    )
    for i, p in enumerate(wp[:-1] if np.allclose(wp[0], wp[-1]) else wp, start=1):
        ax.text(p[0], p[1], p[2], f" P{i}", fontsize=8)
    drawn = [seg.position(np.linspace(seg.t_start_s, seg.t_end_s, 100)) for seg in segments] + [wp]
    drawn += [seg.control_points_m for seg in segments]  # the construction lines too, inside the cube
    if flown is not None:
        ax.plot(flown[:, 0], flown[:, 1], flown[:, 2], color="tab:orange", lw=1.0, label=flown_label)
        drawn.append(np.asarray(flown, float))
    equal_scale_3d(ax, np.vstack(drawn))
    ax.set_xlabel("x north (m)")
    ax.set_ylabel("y west (m)")
    ax.set_zlabel("z up (m)")
    ax.legend(fontsize=7, loc="upper left")


def equal_scale_3d(ax, points) -> None:
    """Limits of a 3-D axis: a cube about ``points`` (N, 3), so a metre is a metre on every axis."""
    p = np.asarray(points, float)
    p = p[np.all(np.isfinite(p), axis=1)]
    lo, hi = p.min(axis=0), p.max(axis=0)
    centre, half = (lo + hi) / 2.0, max(float(np.max(hi - lo)) / 2.0, 0.5)
    ax.set_xlim3d(centre[0] - half, centre[0] + half)
    ax.set_ylim3d(centre[1] - half, centre[1] + half)
    ax.set_zlim3d(centre[2] - half, centre[2] + half)
    ax.set_box_aspect((1.0, 1.0, 1.0))


def span_at_least(ax, values, min_span: float) -> None:
    """The y limits of ``ax``: the values' range, widened about its middle to at least
    ``min_span`` (so a flight within 1e-15 m of a constant reference draws flat, not noise)."""
    v = np.concatenate([np.ravel(np.asarray(a, float)) for a in values])
    v = v[np.isfinite(v)]
    lo, hi = float(v.min()), float(v.max())
    half = max((hi - lo) / 2.0, min_span / 2.0) * 1.05
    mid = (lo + hi) / 2.0
    ax.set_ylim(mid - half, mid + half)


def tracking_figure(t, x, w, jump_times, title: str, label: str, min_span_m: float = 0.1):
    """Per-axis tracking (the paper's Fig. 4-6): x, y, z against the exosystem output Qw, each
    axis spanning at least ``min_span_m`` (say 10 ε_s) or its data."""
    plt = _plt()
    fig, axs = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    for ax, (i, wi, name) in zip(axs, [(0, 0, "x north"), (2, 4, "y west"), (4, 8, "z up")]):
        ax.plot(t, w[:, wi], "k--", lw=1, label="exosystem Qw")
        ax.plot(t, x[:, i], lw=1, label=label)
        span_at_least(ax, [w[:, wi], x[:, i]], min_span_m)
        for tt in jump_times:
            ax.axvline(tt, color="gray", lw=0.5)
        ax.set_ylabel(f"{name} (m)")
        ax.grid(alpha=0.3)
    axs[0].legend(fontsize=8)
    axs[-1].set_xlabel("t (s)")
    axs[0].set_title(title)
    return fig


def error_figure(series, eps_s: float, jump_times, title: str, xlabel: str = "t (s)"):
    """Error norms on a log scale with ε_s and the jump times (the paper's Fig. 7);
    ``series`` is a list of (t, error, label)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 4))
    for t, e, label in series:
        ax.semilogy(t, np.maximum(e, 1e-12), lw=1, label=label)
    ax.axhline(eps_s, color="tab:red", ls="--", lw=1, label="eps_s")
    for tt in jump_times:
        ax.axvline(tt, color="gray", lw=0.5)
    ax.set_xlabel(xlabel)
    ax.set_ylabel("||e|| (m)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3, which="both")
    return fig


def timer_figure(t, tau, title: str):
    """The timer τ of eq. (26), (28) (the paper's Fig. 8)."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(9, 3))
    ax.plot(t, tau, lw=1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel("tau")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    return fig


def _save(fig, path: str) -> str:
    plt = _plt()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def check_figure(report, path: str) -> None:
    """``check --plot``: :func:`check_fig`, saved."""
    _save(check_fig(report), path)


def check_fig(report):
    """The 3-D path with the linear prediction, and the predicted error norm per segment with
    ε_s and the verdict's dwell time of each segment marked."""
    plt = _plt()
    fig = plt.figure(figsize=(12, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    segs = report.mission.segments()
    path_axes(
        ax,
        segs,
        flown=report.x_grid[:, [0, 2, 4]],
        planned_label="planned path",
        flown_label="predicted (linear)",
    )
    ax.set_title(f"{report.mission.name}: path")
    ax2 = fig.add_subplot(1, 2, 2)
    ax2.semilogy(
        report.t_grid_s, np.maximum(report.error_grid_m, 1e-9), lw=1, label="predicted ||e(t)|| (linear)"
    )
    eps = report.mission.permissible_error_m
    ax2.axhline(eps, color="tab:red", ls="--", lw=1, label=f"eps_s = {eps:g} m")
    marked = False
    for s in report.segments:
        ax2.axvline(s.t_start_s, color="gray", lw=0.5)
        if np.isfinite(s.verdict_dwell_s):
            ax2.axvline(
                s.t_start_s + s.verdict_dwell_s, color="tab:green", lw=0.8, ls=":",
                label=None if marked else "the verdict's dwell time",
            )  # fmt: skip
            marked = True
        ax2.text(s.t_start_s, eps * 3, f" j={s.index}", fontsize=7)
    ax2.set_xlabel("t (s)")
    ax2.set_ylabel("output error norm (m)")
    ax2.set_title(f"design {report.design.plant.name}/{report.design.gain}, alpha = {report.alpha:.3f}")
    ax2.legend(fontsize=8)
    ax2.grid(True, which="both", alpha=0.3)
    return fig


def reproduction_figures(mission, report, lin, non, prefix: str) -> None:
    """Fig. 3–8 of the paper for one design: ``{prefix}_fig*.png``."""
    plt = _plt()
    segs = mission.segments()
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    path_axes(ax, segs, flown=non.x[:, [0, 2, 4]])
    ax.set_title(f"Fig. 3: path ({report.design.plant.name}/{report.design.gain})")
    fig.tight_layout()
    fig.savefig(f"{prefix}_fig3_path.png", dpi=100)
    plt.close(fig)

    _save(
        tracking_figure(
            non.t_s, non.x, non.w, non.jump_times_s, "Fig. 4–6: tracking per axis", "quadrotor (nonlinear)"
        ),
        f"{prefix}_fig4_6_tracking.png",
    )

    _save(
        error_figure(
            [(lin.t_s, lin.error_norm, "linear"), (non.t_s, non.error_norm, "nonlinear")],
            mission.permissible_error_m,
            non.jump_times_s,
            "Fig. 7: tracking error, linear vs nonlinear",
        ),
        f"{prefix}_fig7_error.png",
    )
    _save(timer_figure(non.t_s, non.tau, "Fig. 8: timer tau (eq. (26), (28))"), f"{prefix}_fig8_timer.png")


def replay_figures(mission, ticks, out_dir: str, eps_s: float, reanalysis=None) -> list[str]:
    """``replay --plot``: path, per-axis tracking, error norm, τ, setpoints, loop timing."""
    import os

    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    mt = [k for k in ticks if k.get("phase") in ("mission", "hover")]
    t = np.array([k["t_mission_s"] for k in mt])
    x = np.array([k["x"] for k in mt])
    w = np.array([k["w"] for k in mt])
    err = np.array([k["position_error_m"] for k in mt])
    u = np.array([k["u"] for k in mt])
    lat = np.array([k["latency_ms"] for k in mt])
    per = np.array([k["period_ms"] for k in mt])
    tj = mission.times_s
    files = []

    def save(fig, name):
        files.append(_save(fig, os.path.join(out_dir, name)))

    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    path_axes(ax, mission.segments(), flown=x[:, [0, 2, 4]])
    ax.set_title(f"{mission.name}: flown vs planned")
    save(fig, "path3d.png")

    files.append(
        _save(
            tracking_figure(t, x, w, tj, "per-axis tracking (as the paper's Fig. 4-6)", "flown", 10 * eps_s),
            os.path.join(out_dir, "tracking.png"),
        )
    )

    series = [(t, err, "flown ||position error||")]
    if reanalysis is not None:
        series.append(
            (
                reanalysis["t"],
                reanalysis["simulated"],
                f"simulated ({reanalysis['design']['plant']}/{reanalysis['design']['gain']})",
            )
        )
    files.append(
        _save(
            error_figure(series, eps_s, tj, "tracking error (as Fig. 7); jumps marked", "mission time (s)"),
            os.path.join(out_dir, "error.png"),
        )
    )

    files.append(
        _save(
            timer_figure(t, [k["tau"] for k in mt], "timer tau (as Fig. 8)"),
            os.path.join(out_dir, "timer.png"),
        )
    )

    fig, axs = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    axs[0].plot(t, u[:, 0], lw=1)
    axs[0].set_ylabel("thrust (N)")
    axs[1].plot(t, np.degrees(u[:, 1]), lw=1, label="roll sp")
    axs[1].plot(t, np.degrees(u[:, 2]), lw=1, label="pitch sp")
    axs[1].plot(t, np.degrees(u[:, 3]), lw=1, label="yaw sp")
    axs[1].set_ylabel("deg (FLU)")
    axs[1].legend(fontsize=8)
    axs[1].set_xlabel("mission time (s)")
    axs[0].set_title("setpoints sent")
    for a in axs:
        a.grid(alpha=0.3)
    save(fig, "setpoints.png")

    fig, axs = plt.subplots(1, 2, figsize=(10, 3.5))
    axs[0].hist(lat, bins=60)
    axs[0].set_xlabel("tick latency telemetry -> setpoint (ms)")
    axs[0].set_title(f"p50 {np.percentile(lat, 50):.2f} ms, p99 {np.percentile(lat, 99):.2f} ms")
    axs[1].plot(t, per, lw=0.5)
    axs[1].set_xlabel("mission time (s)")
    axs[1].set_ylabel("tick period (ms, vehicle time)")
    axs[1].set_title("loop timing")
    save(fig, "timing.png")
    return files


def identify_figures(t, measured, simulated, setpoint, names, out_dir: str) -> list[str]:
    """Per axis: the measured attitude, the fitted inner loop's free-run response to the same
    setpoint, and the setpoint (deg against s)."""
    import os

    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    files = []
    for k, name in enumerate(names):
        fig, ax = plt.subplots(figsize=(9, 3.2))
        ax.plot(t - t[0], np.degrees(setpoint[:, k]), lw=0.8, color="0.6", label="setpoint")
        ax.plot(t - t[0], np.degrees(measured[:, k]), lw=1.2, label="measured")
        ax.plot(t - t[0], np.degrees(simulated[:, k]), lw=1.0, ls="--", label="fitted model (free run)")
        ax.set_xlabel("t (s)")
        ax.set_ylabel(f"{name} (deg)")
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
        files.append(_save(fig, os.path.join(out_dir, f"identify_{name}.png")))
    return files


def sweep_figures(records: list, out_dir: str, title: str) -> list[str]:
    """Sensitivity: per parameter, the success rate in bins of its value and the worst
    waypoint error of every sample against it."""
    import os

    from .verdict.robustness import PARAMETERS

    plt = _plt()
    os.makedirs(out_dir, exist_ok=True)
    ok = np.array([r["metrics"]["success"] for r in records])
    err = np.array(
        [
            r["metrics"]["max_waypoint_error_m"]
            if r["metrics"]["max_waypoint_error_m"] is not None
            else np.nan
            for r in records
        ]
    )
    fig, axes = plt.subplots(2, len(PARAMETERS), figsize=(2.6 * len(PARAMETERS), 5.2), squeeze=False)
    for k, name in enumerate(PARAMETERS):
        v = np.array([r["parameters"][name] for r in records])
        top, bottom = axes[0, k], axes[1, k]
        if np.ptp(v) > 0:
            edges = np.linspace(v.min(), v.max(), 7)
            idx = np.clip(np.digitize(v, edges) - 1, 0, 5)
            rate = [ok[idx == b].mean() if np.any(idx == b) else np.nan for b in range(6)]
            top.bar(0.5 * (edges[:-1] + edges[1:]), rate, width=np.diff(edges) * 0.9, color="tab:green")
        top.set_ylim(0, 1.05)
        top.set_title(name, fontsize=8)
        top.set_ylabel("P(success)" if k == 0 else "")
        bottom.scatter(v, err, s=4, c=np.where(ok, "tab:green", "tab:red"))
        bottom.set_yscale("log")
        bottom.set_ylabel("max wp error (m)" if k == 0 else "")
        bottom.tick_params(labelsize=7)
        top.tick_params(labelsize=7)
    fig.suptitle(f"sweep of {title}: {ok.sum()}/{ok.size} succeeded", fontsize=10)
    return [_save(fig, os.path.join(out_dir, "sweep_sensitivity.png"))]


#: the predicted p_meet's bins of a campaign's reliability table and figure
P_MEET_BINS = (0.0, 0.5, 0.8, 0.95, 0.99, 1.0 + 1e-12)


def reliability(rows: list[dict]) -> list[dict]:
    """The probable answer against the flights, per bin of predicted ``p_meet``
    (:data:`P_MEET_BINS`): flights, mean predicted, fraction that met ε_s and its Wilson 95 %."""
    from .verdict.robustness import wilson95

    judged = [r for r in rows if r.get("met_eps") is not None and r.get("p_meet") is not None]
    out = []
    for lo_p, hi_p in zip(P_MEET_BINS[:-1], P_MEET_BINS[1:]):
        group = [r for r in judged if lo_p <= r["p_meet"] < hi_p]
        if group:
            k = sum(bool(r["met_eps"]) for r in group)
            out.append(
                {
                    "bin": (lo_p, min(hi_p, 1.0)),
                    "flights": len(group),
                    "predicted": sum(r["p_meet"] for r in group) / len(group),
                    "met": k / len(group),
                    "wilson95": wilson95(k, len(group)),
                }
            )
    return out


def campaign_figure(summary: dict, out_dir: str) -> list[str]:
    """A campaign at a glance: each flight's largest waypoint error against its ε_s (the verdict
    held: green, not: red); where the rows carry the probable answer, its reliability (predicted
    p_meet per bin against the fraction of flights that met ε_s, with Wilson 95 % bars); where
    missions were flown both ways, the regulator-to-autopilot RMS ratios."""
    import os

    plt = _plt()
    rows = [r for r in summary["flights"] if r["completed"] and r["max_waypoint_error_m"] is not None]
    bins = reliability(summary["flights"])
    ratios = summary.get("rms_ratios") or []
    panels = 1 + bool(bins) + bool(ratios or not bins)
    fig, axes = plt.subplots(1, panels, figsize=(5.5 * panels, 4.2))
    a = axes[0]
    for r in rows:
        colour = "tab:green" if r["agrees"] else ("tab:red" if r["agrees"] is False else "tab:grey")
        a.scatter(
            r["permissible_error_m"],
            r["max_waypoint_error_m"],
            c=colour,
            marker="o" if r["setpoints"] == "attitude" else "x",
        )
    lim = (
        max([r["permissible_error_m"] for r in rows] + [r["max_waypoint_error_m"] for r in rows] + [0.01])
        * 1.1
    )
    a.plot([0, lim], [0, lim], "k--", lw=0.8)
    a.set(
        xlabel="eps_s (m)",
        ylabel="largest waypoint error (m)",
        title="each flight (o regulator, x autopilot)",
    )
    k = 1
    if bins:
        b = axes[k]
        k += 1
        x = [g["predicted"] for g in bins]
        y = [g["met"] for g in bins]
        err = [  # (the interval holds its point; clipped at 0 against rounding)
            [max(g["met"] - g["wilson95"][0], 0.0) for g in bins],
            [max(g["wilson95"][1] - g["met"], 0.0) for g in bins],
        ]
        b.errorbar(x, y, yerr=err, fmt="o", color="tab:blue", capsize=3)
        for g in bins:
            b.annotate(
                str(g["flights"]), (g["predicted"], g["met"]), textcoords="offset points", xytext=(6, -4)
            )
        b.plot([0, 1], [0, 1], "k--", lw=0.8)
        b.set(
            xlim=(0, 1.02),
            ylim=(0, 1.05),
            xlabel="predicted p_meet (bin mean)",
            ylabel="fraction of flights that met eps_s",
            title="reliability (flights per bin, Wilson 95 %)",
        )
    if k < panels:
        c = axes[k]
        if ratios:
            c.hist(ratios, bins=min(20, max(3, len(ratios))), color="tab:blue")
            c.axvline(1.0, color="k", lw=0.8)
        c.set(xlabel="regulator RMS / autopilot RMS", ylabel="missions", title="side by side")
    fig.tight_layout()
    os.makedirs(out_dir, exist_ok=True)
    path = os.path.join(out_dir, "campaign.png")
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [path]
