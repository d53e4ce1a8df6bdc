"""The turn-back after a mission's last segment: the reference goes from the state the mission
ends in back to its final waypoint at rest without a jump in position, velocity or
acceleration, within its acceleration limit — checked by sampling the exosystem itself and
by finite differences of its position (independent of the jerk solve)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from conftest import ROOT
from gcs_regulator.theory.exosystem import TURN_BACK_ACCEL_M_S2
from gcs_regulator.mission.toml_file import load_mission

AXES = [0, 1, 2, 4, 5, 6, 8, 9, 10]  # x, y, z: position, velocity, acceleration in w


@pytest.mark.parametrize("name", ["square", "paper_example", "short_hop"])
def test_the_turn_back_is_c2_and_ends_at_rest_on_the_final_waypoint(name):
    m = load_mission(str(ROOT / "missions" / f"{name}.toml"))
    exo = m.exosystem()
    t_end = exo.t_jumps_s[-1]
    assert exo.back_s > 0  # every shipped mission arrives moving (or accelerating)
    for t in (t_end, t_end + exo.back_starts_s[1], t_end + exo.back_starts_s[2], t_end + exo.back_s):
        before, after = exo(t - 1e-6), exo(t + 1e-6)
        assert np.abs(after - before)[AXES].max() < 1e-4, t
    end = exo(t_end + exo.back_s + 1e-6)
    assert end[[0, 4, 8]] == pytest.approx(np.asarray(m.waypoints_m[0 if m.closed else -1], float), abs=1e-9)
    assert np.abs(end[[1, 2, 5, 6, 9, 10]]).max() < 1e-9
    t = np.linspace(t_end, t_end + exo.back_s, 2001)
    w = exo(t)
    arrival = float(np.abs(exo(t_end - 1e-9)[[2, 6, 10]]).max())
    assert np.abs(w[:, [2, 6, 10]]).max() <= max(TURN_BACK_ACCEL_M_S2, arrival) + 1e-9
    h = t[1] - t[0]
    acc_fd = (w[2:, [0, 4, 8]] - 2 * w[1:-1, [0, 4, 8]] + w[:-2, [0, 4, 8]]) / h**2  # from positions only
    assert np.abs(acc_fd - w[1:-1, [2, 6, 10]]).max() < 1e-3


def test_a_mission_that_ends_at_rest_has_none():
    from gcs_regulator.theory.bezier import Segment, exosystem_for

    p = np.array([1.0, 2.0, 3.0])
    # P2 = P3: it arrives at rest but still accelerating (6(P1 − 2P2 + P3)/T² ≠ 0): a turn-back
    assert exosystem_for([Segment(1, 0.0, 2.0, np.array([p - [1, 0, 0], p - [0.5, 0, 0], p, p]))]).back_s > 0
    rest = Segment(1, 0.0, 2.0, np.array([p - [1, 0, 0], p, p, p]))  # P1 = P2 = P3: v = a = 0 at the end
    assert exosystem_for([rest]).back_s == 0 and len(exosystem_for([rest]).w_back) == 0
    # arriving harder than the turn-back's own limit (4 m/s²): it never asks for more than that,
    # and stays short (the limit alone could never be met: T would grow without end)
    hard = Segment(1, 0.0, 1.0, np.array([p - [1, 0, 0], p - [1, 0, 0], p - [0.33, 0, 0], p]))
    exo = exosystem_for([hard])
    t = np.linspace(1.0, 1.0 + exo.back_s, 1001)
    a0 = abs(float(exo(1.0 - 1e-9)[2]))
    assert a0 > 1.0 and exo.back_s < 10.0
    assert np.abs(exo(t)[:, 2]).max() <= a0 + 1e-6


@pytest.mark.network
@pytest.mark.slow
def test_the_hover_after_the_square_stays_on_its_reference(tmp_path, capsys):
    """Built-in vehicle: the square arrives at 0.53 m/s; the hover after it (turn-back included)
    keeps the error below the mission's ε_s and ends on the final waypoint."""
    from gcs_regulator.cli import main
    from gcs_regulator.log.reader import read_messages

    log = tmp_path / "sq.mcap"
    assert (
        main(
            [
                "fly",
                str(ROOT / "missions" / "square.toml"),
                "--sim",
                "--sim-speed",
                "4",
                "--json",
                "--quiet",
                "--log",
                str(log),
            ]
        )
        == 0
    )
    s = json.loads(capsys.readouterr().out)
    assert s["completed"], s
    hover = [m for _, _, m in read_messages(str(log), topics={"/regulator/tick"}) if m["phase"] == "hover"]
    m = load_mission(str(ROOT / "missions" / "square.toml"))
    assert len(hover) > 100
    assert max(r["error_norm_m"] for r in hover) < m.permissible_error_m
    assert np.asarray(hover[-1]["x"])[[0, 2, 4]] == pytest.approx(
        np.asarray(m.waypoints_m[0], float), abs=0.01
    )
