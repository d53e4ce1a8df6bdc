"""The campaign machinery (gcs_regulator.scale: campaign, flights, engine; cli/campaign): random
missions from a seed, the verdict scored from the flights' numbers, rows appended as flights end,
and whole campaigns against the built-in vehicle standing in for a SITL — on a LocalCluster and
on a scheduler with worker processes of their own, one of them killed mid-campaign."""

from __future__ import annotations

import json

import numpy as np
import pytest

from gcs_regulator.scale.campaign import draw_mission, flight_row, judge, met_eps, summarise
from gcs_regulator.mission.toml_file import mission_from_dict


def test_random_missions_are_a_function_of_the_seed_and_the_index():
    a, b, c = draw_mission(7, 3), draw_mission(7, 3), draw_mission(7, 4)
    assert np.array_equal(a.waypoints_m, b.waypoints_m) and a.permissible_error_m == b.permissible_error_m
    assert not np.array_equal(a.waypoints_m[1:], c.waypoints_m[1:])
    m = mission_from_dict(a.as_dict(), source="random")
    assert m.n_segments == len(a.times_s) - 1 and np.all(np.diff(m.times_s) >= 4.0)
    assert np.all(m.waypoints_m[:, 2] >= 1.5) and 0.02 <= m.permissible_error_m <= 0.1


def _seg(j, arrival, predicted, duration=6.0, wp=0.01, reached=True):
    return {"index": j, "reached": reached, "arrival_s": arrival, "predicted_s": predicted,
            "duration_s": duration, "waypoint_error_m": wp, "period_s": 0.02, "prediction_error_s": None}  # fmt: skip


@pytest.mark.parametrize(
    "verdict, completed, segments, score",
    [
        ("FEASIBLE", True, [_seg(1, 2.0, 3.0), _seg(2, 0.0, 0.5)], "agrees"),
        ("FEASIBLE", True, [_seg(1, 2.0, 3.0), _seg(2, 0.0, 0.5, wp=0.06)], "missed eps_s"),
        ("FEASIBLE", True, [_seg(1, 3.05, 3.0)], "late"),  # past the verdict's time + one period
        ("FEASIBLE", True, [_seg(1, 3.01, 3.0)], "agrees"),  # within one loop period of it
        ("FEASIBLE", True, [_seg(1, 2.0, None)], "late"),  # the verdict said: never settles
        # aborted at a fine waypoint error: the verdict promised the whole mission
        ("FEASIBLE", False, [_seg(1, 2.0, 3.0), _seg(2, None, 0.5, wp=None, reached=False)], "not completed"),
        ("FEASIBLE", False, [], "not completed"),
        ("INFEASIBLE", True, [_seg(1, 2.0, 3.0, wp=0.07)], "agrees"),  # judged from the numbers
        ("INFEASIBLE", True, [_seg(1, 6.5, 9.0, duration=6.0)], "agrees"),  # never settled in its 6 s
        ("INFEASIBLE", True, [_seg(1, 2.0, 3.0)], "pessimistic"),
        (
            "INFEASIBLE",
            False,
            [_seg(1, 2.0, 3.0), _seg(2, None, 1.0, wp=None, reached=False)],
            "not judged: stopped early",
        ),
        (None, False, [], "not judged: no verdict"),
    ],
)
def test_the_verdict_is_scored_from_the_flights_numbers(verdict, completed, segments, score):
    assert judge(verdict, completed, segments, 0.05, "attitude") == score
    assert judge(verdict, completed, segments, 0.05, "position") == "not judged: position setpoints"


@pytest.mark.parametrize(
    "segments, score, met",
    [
        ([_seg(1, 3.05, 3.0)], "agrees", True),  # after the probable dwell time, within its own 6 s
        ([_seg(1, 6.5, 3.0, duration=6.0)], "late", False),  # not settled in its own time
        ([_seg(1, 2.0, 3.0, wp=0.06)], "missed eps_s", False),
        ([_seg(1, 2.0, 3.0), _seg(2, None, 1.0, wp=None, reached=False)], "not completed", None),
    ],
)
def test_the_probable_verdict_is_scored_by_what_its_probability_is_of(segments, score, met):
    """On the probable basis a FEASIBLE verdict promises every waypoint within ε_s and every
    segment settled in its own time (p_meet's event), not its per-sample dwell time."""
    completed = all(s["reached"] for s in segments)
    assert judge("FEASIBLE", completed, segments, 0.05, "attitude", "probable 0.95") == score
    assert met_eps(segments, 0.05) is met


def test_rows_and_summary_count_every_outcome():
    """A row per flight with its score, its provenance and wind; the summary counts flown,
    completed, each score, and the agreement over the judged flights only (Wilson 95 % as
    robustness.wilson95 computes it); the RMS ratio per mission flown both ways."""
    from gcs_regulator.verdict.robustness import wilson95

    cfg = {
        "stack": "builtin",
        "version": "0.1.0",
        "commit": "abc",
        "vehicle_sha256": "v",
        "sitl_sha256": None,
    }
    ok = {"completed": True, "check_feasible": True, "waypoint_errors_m": [0.01], "rms_error_after_dwell_m": 0.005,
          "dwell_exact_s": [1.0], "loop_rate_planned_hz": 50.0, "loop_delay_s": 0.03}  # fmt: skip
    aborted = {**ok, "completed": False, "reason": "aborted: tracking error 0.5 m"}
    good = {"segments": [_seg(1, 1.0, 2.0)], "min_permissible_error_m": 0.02}
    cut = {"segments": [_seg(1, 1.0, 2.0), _seg(2, None, 1.0, wp=None, reached=False)]}

    def job(m, mode="attitude", **kw):
        return {
            "mission": m,
            "eps": 0.05,
            "setpoints": mode,
            "params": kw,
            "seed": 3,
        }  # noqa: E731

    rows = [
        flight_row(job("m1"), cfg, ok, good, "", 1.0),
        flight_row(job("m1", "position"), cfg, {**ok, "rms_error_after_dwell_m": 0.02}, good, "", 1.0),
        flight_row(job("m2", SIM_WIND_SPD=2.0), cfg, aborted, cut, "", 1.0),
        flight_row(job("m3"), cfg, None, None, "SITL start failed: x", 1.0),
        flight_row(
            job("m4"),
            cfg,
            {**ok, "check_feasible": False},
            {"segments": [_seg(1, 1.0, 2.0, wp=0.09)]},
            "",
            1.0,
        ),
    ]
    assert [r["score"] for r in rows] == ["agrees", "not judged: position setpoints", "not completed",
                                          "not judged: no verdict", "agrees"]  # fmt: skip
    assert [r["agrees"] for r in rows] == [True, None, False, None, True]
    assert rows[2]["unreached_segments"] == [2] and rows[2]["wind"] == {"SIM_WIND_SPD": 2.0}
    assert rows[0]["min_permissible_error_m"] == 0.02 and rows[0]["loop_delay_s"] == 0.03
    assert (rows[0]["commit"], rows[0]["vehicle_sha256"], rows[0]["seed"]) == ("abc", "v", 3)
    assert rows[3]["reason"] == "SITL start failed: x" and rows[3]["verdict"] is None
    s = summarise(rows, 60.0, "local", 2)
    assert (s["flown"], s["completed"], s["judged"], s["agreed"]) == (5, 3, 3, 2)
    assert s["scores"] == {"agrees": 2, "not completed": 1, "not judged: no verdict": 1,
                           "not judged: position setpoints": 1}  # fmt: skip
    assert s["wilson95"] == list(wilson95(2, 3))
    assert s["rms_ratio_median"] == pytest.approx(0.25) and s["flights_per_min"] == pytest.approx(5.0)


@pytest.mark.parametrize("ext", [".jsonl", ".csv", ".parquet"])
def test_rows_file_appends_each_row_and_reads_them_back(tmp_path, ext):
    from gcs_regulator.scale.engine import RowsFile

    cfg = {"stack": "builtin"}
    f = RowsFile(str(tmp_path / f"rows{ext}"))
    a = flight_row(
        {"mission": "a", "eps": 0.05, "setpoints": "attitude", "params": {}}, cfg, None, None, "x", 1.5
    )
    b = {**a, "mission": "b", "waypoint_errors_m": [0.01, 0.02], "agrees": True, "completed": True}
    f.append(a)
    assert [r["mission"] for r in f.read()] == ["a"]  # on disk before the next flight ends
    f.append(b)
    back = sorted(f.read(), key=lambda r: r["mission"])
    assert [r["mission"] for r in back] == ["a", "b"]
    assert back[1]["waypoint_errors_m"] == [0.01, 0.02] and back[1]["agrees"] is True
    assert back[0]["seconds"] == 1.5 and back[0]["verdict"] is None


def test_instance_numbers_are_claimed_machine_wide_and_kept_by_the_sitl(tmp_path, monkeypatch):
    """Two slots never share an instance number; a child that inherited the lock keeps the
    number after its parent let go (a SITL orphaned by a killed worker)."""
    import subprocess
    import sys

    from gcs_regulator.scale import flights

    monkeypatch.setattr(flights, "LOCK_DIR", str(tmp_path))
    a, b = flights.InstanceLock(5), flights.InstanceLock(5)
    assert (a.index, b.index) == (5, 6)
    child = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"], pass_fds=(a.fd,))
    try:
        a.release()
        c = flights.InstanceLock(5)
        assert c.index == 7  # 5 is still held by the child
        c.release()
    finally:
        child.kill()
        child.wait()
    d = flights.InstanceLock(5)
    assert d.index == 5
    for lock in (b, d):
        lock.release()


def test_the_built_in_vehicles_wind_is_the_sitls_wind_as_a_drag_force():
    """SIM_WIND_SPD 3 m/s from the east (90°): the air moves west, +y in NWU; the force is
    c v² with c ArduPilot's SITL drag per kg times the vehicle's mass."""
    from gcs_regulator.scale.sitl import ARDUPILOT_SITL_DRAG_PER_KG, builtin_wind_args
    from gcs_regulator.theory.vehicle import Vehicle

    args = builtin_wind_args({"SIM_WIND_SPD": 3.0, "SIM_WIND_DIR": 90.0, "SIM_WIND_TURB": 1.0})
    fx, fy, fz = (float(v) for v in args[1].split(","))
    c = ARDUPILOT_SITL_DRAG_PER_KG * Vehicle().mass_kg
    assert fx == pytest.approx(0.0, abs=1e-9) and fy == pytest.approx(c * 9.0, rel=1e-5) and fz == 0.0
    assert args[2] == "--turbulence" and float(args[3].split(",")[0]) == pytest.approx(c, rel=1e-5)
    north = builtin_wind_args({"SIM_WIND_SPD": 2.0, "SIM_WIND_DIR": 0.0})  # from the north: pushes south
    assert float(north[1].split(",")[0]) == pytest.approx(-c * 4.0, rel=1e-5)
    assert builtin_wind_args({}) == []


@pytest.mark.slow  # about a minute each: the default run stays near 4 minutes
@pytest.mark.network
def test_a_local_campaign_flies_each_mission_as_a_task_and_resume_flies_only_the_missing(tmp_path, capsys):
    """local:2 — four random missions on the built-in vehicle, two one-slot workers; every row
    lands in the JSON Lines file as its flight ends; with one row removed, --resume flies only
    that mission."""
    from gcs_regulator.cli import main

    out = tmp_path / "rows.jsonl"
    base = ["campaign", "--random", "4", "--seed", "5", "--sitl", "builtin", "--speedup", "4", "--json",
            "--scheduler", "local:2", "--out", str(out)]  # fmt: skip
    assert main(base) == 0
    s = json.loads(capsys.readouterr().out)
    assert (s["engine"], s["workers"], s["flown"], s["flown_now"]) == ("local", 2, 4, 4)
    assert sorted(r["mission"] for r in s["flights"]) == [f"random-5-{i}" for i in range(4)]
    assert all(r["completed"] and r["verdict"] for r in s["flights"]), [r["reason"] for r in s["flights"]]
    assert {r["worker_instance"] for r in s["flights"]} <= set(range(64))
    assert all((tmp_path / "rows_logs" / f"{r['mission']}_attitude.mcap").exists() for r in s["flights"])
    lines = out.read_text().splitlines()
    out.write_text("\n".join(line for line in lines if '"random-5-2"' not in line) + "\n")
    assert main(base + ["--resume"]) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["flown_now"] == 1 and again["flown"] == 4
    assert sorted(json.loads(x)["mission"] for x in out.read_text().splitlines()) == [
        f"random-5-{i}" for i in range(4)
    ]
    # an --out with rows, no --resume: refused, nothing lost
    assert main(base) == 2 and len(out.read_text().splitlines()) == 4


def _start(cmd, cwd):
    """``dask CMD`` (the console script beside this interpreter) in its own folder and session."""
    import subprocess
    import sys
    from pathlib import Path

    cmd = [str(Path(sys.executable).parent / cmd[0]), *cmd[1:]]
    return subprocess.Popen(
        cmd, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT, start_new_session=True
    )


@pytest.mark.slow  # about a minute each: the default run stays near 4 minutes
@pytest.mark.network
def test_a_worker_killed_mid_campaign_costs_one_flight_flown_again_elsewhere(tmp_path, capsys):
    """A scheduler and two ``dask worker --resources SITL=1`` processes, each in its own folder
    (shared-nothing: the tasks carry their missions); one worker is SIGKILLed once the first
    row is in: every mission still has its row."""
    import os
    import signal
    import threading
    import time

    from gcs_regulator.cli import main
    from gcs_regulator.fly import stop_process

    sched_file = tmp_path / "scheduler.json"
    procs = [_start(["dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
                     "--scheduler-file", str(sched_file)], tmp_path)]  # fmt: skip
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())["address"]
        for n in range(2):
            d = tmp_path / f"worker{n}"
            d.mkdir()
            procs.append(_start(["dask", "worker", address, "--host", "127.0.0.1", "--nthreads", "1",
                                 "--no-dashboard", "--resources", "SITL=1", "--local-directory", str(d)], d))  # fmt: skip
        from dask.distributed import Client

        with Client(address, timeout="30s") as c:
            c.wait_for_workers(2, timeout=60)
        out = tmp_path / "rows.jsonl"
        killed = []

        def kill_one_after_first_row():
            end = time.monotonic() + 300
            while time.monotonic() < end and not killed:
                if out.exists() and out.read_text().strip():
                    os.killpg(procs[1].pid, signal.SIGKILL)
                    killed.append(time.monotonic())
                time.sleep(0.2)

        t = threading.Thread(target=kill_one_after_first_row, daemon=True)
        t.start()
        code = main(["campaign", "--random", "4", "--seed", "8", "--sitl", "builtin", "--speedup", "4", "--json",
                     "--scheduler", address, "--out", str(out)])  # fmt: skip
        t.join(5)
        s = json.loads(capsys.readouterr().out)
        assert code == 0 and killed, "the worker was not killed mid-campaign"
        assert s["engine"] == "dask" and s["workers"] == 2
        assert sorted(r["mission"] for r in s["flights"]) == [f"random-8-{i}" for i in range(4)]
        assert sum(r["completed"] for r in s["flights"]) >= 3, [r["reason"] for r in s["flights"]]
    finally:
        for p in procs:
            try:
                os.killpg(p.pid, signal.SIGTERM)
            except ProcessLookupError:
                pass
            stop_process(p)


def test_eps_relative_draws_each_eps_about_the_missions_own_stated_minimum():
    """--eps-relative LO,HI: ε_s = f × the minimum that check and fly's gate state from the ground
    (verdict.retime.from_ground), f in [LO, HI] from the mission's own generator."""
    import argparse

    from conftest import ROOT
    from gcs_regulator.cli.campaign import _eps_about_minimum
    from gcs_regulator.mission.toml_file import load_vehicle_file
    from gcs_regulator.theory.design import flight_design
    from gcs_regulator.verdict.retime import from_ground, ground_under_first_waypoint

    vf = str(ROOT / "missions" / "vehicles" / "arducopter_sitl.toml")
    args = argparse.Namespace(seed=40, vehicle=vf)
    rm = draw_mission(40, 1)
    m = mission_from_dict(rm.as_dict(), rm.name).replace(vehicle=load_vehicle_file(vf))
    d = flight_design(m.vehicle, m.design.gain, m.design.poles)
    minimum = from_ground(m, d, ground_under_first_waypoint(m))[-1].min_permissible_error_m
    m2, rm2 = _eps_about_minimum(mission_from_dict(rm.as_dict(), rm.name), rm, args, (0.5, 2.0), 1)
    assert 0.5 * minimum - 1e-4 <= rm2.permissible_error_m <= 2.0 * minimum + 1e-4
    assert m2.permissible_error_m == rm2.permissible_error_m
    again = _eps_about_minimum(mission_from_dict(rm.as_dict(), rm.name), rm, args, (0.5, 2.0), 1)[1]
    assert again.permissible_error_m == rm2.permissible_error_m  # a function of (seed, index)
