"""The campaign machinery (gcs_regulator.scale.campaign, cli/campaign): random missions from a seed,
rows and summary, and whole campaigns against the built-in vehicle standing in for a SITL, on
local lanes and on a Dask cluster."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from gcs_regulator.scale.campaign import draw_mission, flight_row, summarise
from gcs_regulator.mission.toml_file import mission_from_dict


def test_random_missions_are_a_function_of_the_seed_and_the_index():
    a, b, c = draw_mission(7, 3), draw_mission(7, 3), draw_mission(7, 4)
    assert np.array_equal(a.waypoints_m, b.waypoints_m) and a.permissible_error_m == b.permissible_error_m
    assert not np.array_equal(a.waypoints_m[1:], c.waypoints_m[1:])
    m = mission_from_dict(a.as_dict(), source="random")
    assert m.n_segments == len(a.times_s) - 1 and np.all(np.diff(m.times_s) >= 4.0)
    assert np.all(m.waypoints_m[:, 2] >= 1.5) and 0.02 <= m.permissible_error_m <= 0.1


def test_rows_and_summary():
    """Agreement is scored on the regulator's flights (a FEASIBLE verdict holds when replay
    agrees; an INFEASIBLE one when the forced flight missed), the RMS ratio per mission flown
    both ways, the Wilson interval against robustness.wilson95's."""
    from gcs_regulator.verdict.robustness import wilson95

    ok = {
        "completed": True,
        "check_feasible": True,
        "waypoint_errors_m": [0.01],
        "rms_error_after_dwell_m": 0.005,
    }
    pos = {**ok, "rms_error_after_dwell_m": 0.02}
    bad = {**ok, "check_feasible": False}
    rows = [
        flight_row(
            "m1", "builtin", "attitude", 0.05, ok, {"agrees": True, "segments": [], "flags": []}, "", "a", 1.0
        ),
        flight_row(
            "m1",
            "builtin",
            "position",
            0.05,
            pos,
            {"agrees": False, "segments": [], "flags": []},
            "",
            "b",
            1.0,
        ),
        flight_row(
            "m2",
            "builtin",
            "attitude",
            0.05,
            bad,
            {"agrees": True, "segments": [], "flags": []},
            "",
            "c",
            1.0,
        ),
        flight_row("m3", "builtin", "attitude", 0.05, None, None, "SITL start failed: x", "", 1.0),
    ]
    assert [r["agrees"] for r in rows] == [True, None, False, None]
    s = summarise(rows, 60.0, "local", 2)
    assert s["agreed"] == 1 and s["judged"] == 2 and s["wilson95"] == list(wilson95(1, 2))
    assert s["rms_ratio_median"] == pytest.approx(0.25) and s["flights_per_min"] == pytest.approx(4.0)
    assert rows[3]["reason"].startswith("SITL start failed")


@pytest.mark.network
def test_campaign_engines_fly_the_same_mission_to_the_same_verdict(tmp_path, capsys):
    """The machinery on both engines, one flight each (the built-in vehicle standing in for a
    SITL on its instance's port): local lanes and a Dask cluster on 127.0.0.1 give the same rows
    but for the flights' own numbers."""
    from dask.distributed import LocalCluster

    from gcs_regulator.cli import main

    base = ["campaign", "--random", "1", "--seed", "5", "--sitl", "builtin", "--speedup", "4", "--json"]
    assert main(base + ["--out", str(tmp_path / "local.json")]) == 0
    local = json.loads(capsys.readouterr().out)
    with LocalCluster(
        n_workers=1,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as c:
        assert main(base + ["--out", str(tmp_path / "dask.csv"), "--scheduler", c.scheduler_address]) == 0
    dask = json.loads(capsys.readouterr().out)
    assert (local["engine"], dask["engine"]) == ("local", "dask")
    (a,), (b,) = local["flights"], dask["flights"]
    assert a["completed"] and b["completed"], (a["reason"], b["reason"])
    assert (a["mission"], a["verdict"], a["agrees"]) == (b["mission"], b["verdict"], b["agrees"])
    assert json.loads((tmp_path / "local.json").read_text())[0]["mission"] == "random-5-0"


@pytest.mark.slow
@pytest.mark.network
def test_campaign_on_the_builtin_vehicle_local_and_dask(tmp_path, capsys):
    """One random mission both ways on two lanes, then the same on a Dask cluster on 127.0.0.1:
    the same missions, verdicts and agreement (the flights themselves differ by the machine's
    timing)."""
    from dask.distributed import LocalCluster

    from gcs_regulator.cli import main

    base = ["campaign", "--random", "1", "--seed", "3", "--sitl", "builtin", "--instances", "2", "--speedup", "4",
            "--setpoints", "attitude,position", "--json"]  # fmt: skip
    assert main(base + ["--out", str(tmp_path / "local.csv"), "--plot", str(tmp_path / "plots")]) == 0
    local = json.loads(capsys.readouterr().out)
    assert local["engine"] == "local" and local["workers"] == 2 and len(local["flights"]) == 2
    assert all(r["completed"] for r in local["flights"]), local["flights"]
    assert local["flights"][0]["setpoints"] == "attitude" and local["flights"][0]["agrees"] is True
    assert local["rms_ratio_median"] < 1.0  # the regulator beats the stand-in's own position control
    assert (tmp_path / "plots" / "campaign.png").stat().st_size > 10_000
    with open(tmp_path / "local.csv") as fh:
        assert [r["mission"] for r in csv.DictReader(fh)] == ["random-3-0", "random-3-0"]
    with LocalCluster(
        n_workers=2,
        threads_per_worker=1,
        processes=False,
        protocol="tcp",
        host="127.0.0.1",
        dashboard_address=None,
    ) as c:
        assert main(base + ["--out", str(tmp_path / "dask.json"), "--scheduler", c.scheduler_address]) == 0
    dask = json.loads(capsys.readouterr().out)
    assert dask["engine"] == "dask" and dask["workers"] == 2
    key = lambda s: [(r["mission"], r["setpoints"], r["verdict"], r["agrees"]) for r in s["flights"]]  # noqa: E731
    assert key(dask) == key(local)
