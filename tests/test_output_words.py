"""What the commands print reads right: one verdict column that is the verdict, units under the
headers, no placeholder words where a figure did not happen (one line says why instead), the
deadline misses explained, the check table not repeated, numbers with sensible digits."""

from __future__ import annotations

import math
import re

import pytest

from conftest import ROOT
from gcs_regulator.cli import main
from gcs_regulator.fly.summary import FlightSummary
from gcs_regulator.report import format_check, format_flight, segment_passes

#: words that stand where a number did not happen
PLACEHOLDERS = ("not reached", "none s", " nan", "inf s", "None")


def _check_report(name, *extra):
    from gcs_regulator.api import check_mission, confirm_nonlinear, load_mission

    return confirm_nonlinear(check_mission(load_mission(str(ROOT / "missions" / f"{name}.toml"))))


@pytest.mark.parametrize("name", ["paper_example", "tight_sprint", "square"])
def test_the_check_tables_verdict_column_is_the_verdict(name):
    r = _check_report(name)
    text = format_check(r)
    lines = text.splitlines()
    header = next(i for i, line in enumerate(lines) if line.startswith("seg "))
    assert lines[header].split()[-1] == "verdict" and lines[header].count("verdict") == 1
    assert lines[header + 1].split()[:3] == ["s", "m", "-"]  # the units, under their columns
    rows = [line for line in lines[header + 3 :] if re.match(r"\s+\d+ ", line)]
    assert len(rows) == len(r.segments)
    for row, seg in zip(rows, r.segments):
        assert row.split()[-1] == ("PASS" if segment_passes(seg, r) else "FAIL")
        assert "bound exceeds" not in row
    # the rows agree with the verdict line: FEASIBLE exactly when every row passes
    verdict = next(line for line in lines if line.startswith("verdict:"))
    said = verdict.split()[1]
    assert (said == "FEASIBLE") == all(row.split()[-1] == "PASS" for row in rows) == r.feasible


def _summary(**kw):
    base = dict(
        completed=False, reason="interrupted (SIGINT)", waypoint_errors_m=[], max_error_after_dwell_m=math.nan,
        rms_error_after_dwell_m=math.nan, loop_rate_hz=math.nan, deadline_misses=0, telemetry_gaps=0, ticks=0,
        latency_p50_ms=math.nan, latency_p99_ms=math.nan, jitter_ms=math.nan, arrival_s=math.nan, log="x.mcap",
        autopilot="builtin", check_feasible=True, started_on_ground=True, takeoff_s=None, lead_in_s=None,
    )  # fmt: skip
    return FlightSummary(**(base | kw))


def test_a_flight_stopped_before_the_mission_prints_no_placeholders():
    text = format_flight(_summary())
    for word in PLACEHOLDERS:
        assert word not in text, (word, text)
    assert "NOT COMPLETED (interrupted (SIGINT))" in text
    assert "no control tick ran" in text and "take-off" not in text and "lead-in" not in text


def test_a_completed_flight_says_so_once_and_explains_its_deadline_misses():
    s = _summary(
        completed=True, reason="completed", waypoint_errors_m=[0.001, 0.002], max_error_after_dwell_m=0.01,
        rms_error_after_dwell_m=0.004, loop_rate_hz=49.0, deadline_misses=69, telemetry_gaps=70, ticks=1300,
        latency_p50_ms=1.2, latency_p99_ms=5.1, jitter_ms=3.0, arrival_s=0.0, takeoff_s=6.1, lead_in_s=4.5,
        vehicle_clock_x=4.0, loop_rate_planned_hz=50.0, dwell_robust_s=[4.2, 0.0],
    )  # fmt: skip
    text = format_flight(s)
    assert text.splitlines()[0] == "flight: COMPLETED; autopilot profile builtin"
    assert "5.0 ms of wall time" in text and "this machine is the cause" in text and "--sim-speed" in text
    for word in PLACEHOLDERS:
        assert word not in text, (word, text)
    calm = format_flight(
        _summary(
            completed=True,
            reason="completed",
            ticks=10,
            loop_rate_hz=50.0,
            deadline_misses=3,
            latency_p99_ms=0.8,
            telemetry_gaps=3,
        )
    )
    assert "not this machine" in calm


@pytest.mark.slow
@pytest.mark.network
def test_fly_sim_prints_the_check_table_once(capsys, tmp_path):
    hop = str(ROOT / "missions" / "short_hop.toml")
    assert (
        main(["fly", hop, "--sim", "--sim-speed", "4", "--hover", "1", "--log", str(tmp_path / "f.mcap")])
        == 0
    )
    out = capsys.readouterr()
    text = out.err + out.out
    assert text.count("seg     t_j") == 1, text
    assert "COMPLETED (completed)" not in text and "confirmed: confirmed" not in text
    for word in PLACEHOLDERS:
        assert word not in text.replace("None", ""), word


def test_replay_prints_rates_over_the_flight_and_sensible_digits(tmp_path, capsys):
    from gcs_regulator.fly import FlyOptions, fly
    from gcs_regulator.mission.toml_file import load_mission

    log = str(tmp_path / "hop.mcap")
    s = fly(
        load_mission(str(ROOT / "missions" / "short_hop.toml")),
        FlyOptions(sim=True, sim_speed=4.0, log_path=log, quiet=True, hover_s=1.0),
    )
    assert s.completed
    capsys.readouterr()
    assert main(["replay", log]) == 0
    text = capsys.readouterr().out
    assert not re.search(r"\d\.\d{9,}", text), "a number printed with all its digits"
    rates = {m.group(1): float(m.group(2)) for m in re.finditer(r"(/\S+)\s+\d+\s+([\d.]+) Hz", text)}
    assert rates["/mavlink/in/PARAM_VALUE"] < 5.0  # a burst of replies, over the flight's span
    assert "agrees with the check: every segment" in text


def test_the_path_is_drawn_at_equal_scale_and_the_tracking_axes_at_least_their_span():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    from gcs_regulator.api import check_mission, load_mission
    from gcs_regulator.plots import check_fig, path_axes, tracking_figure

    m = load_mission(str(ROOT / "missions" / "paper_example.toml"))
    ax = plt.figure().add_subplot(projection="3d")
    path_axes(ax, m.segments())
    spans = [np.diff(lim)[0] for lim in (ax.get_xlim3d(), ax.get_ylim3d(), ax.get_zlim3d())]
    assert spans == pytest.approx([spans[0]] * 3) and spans[0] >= np.ptp(m.waypoints_m, axis=0).max()
    # a flight 1e-15 m off a constant reference: the axis spans the asked span, not the noise
    t = np.linspace(0, 10, 200)
    x, w = np.zeros((200, 12)), np.zeros((200, 16))
    x[:, 0] = 1e-15 * np.sin(t)
    fig = tracking_figure(t, x, w, [0, 10], "t", "flown", min_span_m=0.2)
    lo, hi = fig.axes[0].get_ylim()
    assert hi - lo >= 0.2
    plt.close("all")
    r = check_mission(m)
    fig = check_fig(r)
    labels = fig.axes[0].get_legend_handles_labels()[1] + fig.axes[1].get_legend_handles_labels()[1]
    assert "flown" not in labels and "predicted (linear)" in labels and "the verdict's dwell time" in labels
    marks = [line.get_xdata()[0] for line in fig.axes[1].lines if line.get_linestyle() == ":"]
    want = [s.t_start_s + s.verdict_dwell_s for s in r.segments if np.isfinite(s.verdict_dwell_s)]
    assert marks == pytest.approx(want)
    plt.close("all")


def test_a_long_command_shows_its_elapsed_time_on_a_terminal_and_nothing_in_a_pipe():
    import io
    import time

    from gcs_regulator.cli.common import busy

    class Terminal(io.StringIO):
        def isatty(self):
            return True

    term, pipe = Terminal(), io.StringIO()
    with busy("plan", term):
        time.sleep(0.6)
    with busy("plan", pipe):
        time.sleep(0.1)
    assert "gcs-regulator plan: 00:0" in term.getvalue() and pipe.getvalue() == ""
