"""``gcs-regulator sweep``: the robustness Monte-Carlo, on the local engine and on a Dask
LocalCluster (loopback), bit-identical per sample; its statistics and its bad input."""

from __future__ import annotations

import json

import pytest

from conftest import ROOT
from gcs_regulator.cli import main
from gcs_regulator.cli.sweep import load_spec
from gcs_regulator.scale.sweep import sweep_job
from gcs_regulator.mission.toml_file import load_mission
from gcs_regulator.verdict.robustness import run_sample, wilson95
from gcs_regulator.scale.sweep import run_sweep

HOP = str(ROOT / "missions" / "short_hop.toml")


@pytest.fixture(scope="module")
def local_and_dask(tmp_path_factory):
    d = tmp_path_factory.mktemp("sweep")
    job = sweep_job(load_mission(HOP), load_spec(None), False, 7)
    local = run_sweep(job, 200)
    dask = run_sweep(job, 200, scheduler="local:2")
    return job, local, dask, d


@pytest.mark.network
def test_local_and_dask_give_identical_samples(local_and_dask):
    job, local, dask, _ = local_and_dask
    assert local.engine == "local" and dask.engine == "dask" and dask.workers == 2
    assert json.dumps(local.records) == json.dumps(dask.records)  # bit for bit, parameters and metrics
    s = local.summary()
    assert s["samples"] == 200 and s["successes"] == sum(r["metrics"]["success"] for r in local.records)
    assert (
        s["wilson95"] == list(wilson95(s["successes"], 200))
        and s["wilson95"][0] <= s["p_success"] <= s["wilson95"][1]
    )


@pytest.mark.network
def test_a_worst_sample_replays_alone(local_and_dask):
    job, local, _, _ = local_and_dask
    worst = local.summary()["worst"][0]
    again = run_sample(*job[:4], worst["seed"], worst["index"])
    assert json.dumps(again) == json.dumps(worst)


@pytest.mark.parametrize("k, n", [(0, 200), (200, 200), (50, 100), (37, 200), (1, 3)])
def test_wilson_interval_against_scipy(k, n):
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=0.95, method="wilson")
    assert wilson95(k, n) == pytest.approx((ci.low, ci.high), abs=1e-9)


def test_a_spec_that_fails_every_sample(tmp_path, capsys):
    """A hover-thrust parameter 98–99 % below the truth (the regulator's thrust 50–100 times too
    small: beyond the rotors' thrust-to-weight 27) cannot be flown: 0 successes, [0, 0.114]."""
    spec = tmp_path / "bad.toml"
    spec.write_text("[parameters]\nhover_thrust_error_pct = {low = -99, high = -98}\n")
    out = tmp_path / "r.parquet"
    assert (
        main(["sweep", HOP, "--samples", "30", "--spec", str(spec), "--json", "--quiet", "--out", str(out)])
        == 0
    )
    r = json.loads(capsys.readouterr().out)
    assert r["successes"] == 0 and r["p_success"] == 0.0
    assert r["wilson95"][0] == 0.0 and r["wilson95"][1] == pytest.approx(wilson95(0, 30)[1])
    import pyarrow.parquet as pq

    t = pq.read_table(out)
    assert t.num_rows == 30 and not any(t.column("success").to_pylist())


def test_results_csv_and_plot(tmp_path, capsys):
    out = tmp_path / "r.csv"
    assert (
        main(
            ["sweep", HOP, "--samples", "20", "--quiet", "--out", str(out), "--plot", str(tmp_path / "plots")]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "P(success)" in text and "Wilson 95 %" in text
    import csv

    rows = list(csv.DictReader(open(out)))
    assert len(rows) == 20 and {"mass_pct", "wind_speed_m_s", "success", "max_waypoint_error_m"} <= set(
        rows[0]
    )
    assert (tmp_path / "plots" / "sweep_sensitivity.png").exists()


@pytest.mark.parametrize(
    "text, names",
    [
        ("[parameters]\nmass = 10\n", "mass"),
        ('[parameters]\nmass_pct = "ten"\n', "mass_pct"),
        ("[parameters]\nwind_speed_m_s = {low = 2, high = 1}\n", "wind_speed_m_s"),
        ("[parameters]\ntelemetry_delay_ms = -5\n", "telemetry_delay_ms"),
        ("[simulation]\ndt_s = 1\n", "dt_s"),
        ("[bogus]\n", "bogus"),
    ],
)
def test_bad_spec_is_one_line_and_exit_2(tmp_path, capsys, text, names):
    spec = tmp_path / "s.toml"
    spec.write_text(text)
    assert main(["sweep", HOP, "--samples", "5", "--spec", str(spec), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and names in err[0], err


def test_check_with_a_sweep_reports_its_probability(capsys):
    assert main(["check", HOP, "--sweep", "20", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["sweep"]["samples"] == 20 and 0.0 <= r["sweep"]["p_success"] <= 1.0
