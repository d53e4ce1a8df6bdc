"""The Python API's worked example (docs/api.md) runs: every ``python`` block, in order — in
the checkout, and from the installed wheel in an empty folder (the shipped missions are package
data); every public function has an explicit signature."""

from __future__ import annotations

import inspect
import os
import re
import subprocess
import sys

import pytest

from conftest import ROOT


def _blocks() -> list[str]:
    blocks = re.findall(r"```python\n(.*?)```", (ROOT / "docs" / "api.md").read_text(), re.S)
    assert len(blocks) >= 5
    return blocks


@pytest.mark.network
def test_docs_api_example_runs(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    scope: dict = {}
    for block in _blocks():
        exec(compile(block, "docs/api.md", "exec"), scope)
    assert "smallest eps_s" in capsys.readouterr().out


@pytest.mark.slow
@pytest.mark.network
def test_the_notebook_runs_from_the_installed_wheel_in_an_empty_folder(tmp_path):
    """Built as a user installs it: the wheel unpacked into its own folder (nothing of the
    checkout on the path), the page's code run from an empty one."""
    wheels, site, work = tmp_path / "wheels", tmp_path / "site", tmp_path / "work"
    work.mkdir()
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run([*pip, "wheel", "--no-deps", "-w", str(wheels), str(ROOT)], check=True, timeout=600)
    wheel = next(wheels.glob("gcs_regulator-*.whl"))
    subprocess.run([*pip, "install", "--no-deps", "--target", str(site), str(wheel)], check=True, timeout=600)
    script = work / "notebook.py"
    script.write_text(
        "import gcs_regulator, sys\n"
        f"assert gcs_regulator.__file__.startswith({str(site)!r}), gcs_regulator.__file__\n"
        + "\n".join(_blocks())
    )
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"} | {"PYTHONPATH": str(site)}
    r = subprocess.run(
        [sys.executable, str(script)], cwd=work, env=env, capture_output=True, text=True, timeout=600
    )
    assert r.returncode == 0, r.stderr[-3000:]
    assert "smallest eps_s" in r.stdout


def test_import_is_light_and_exports_the_api():
    import gcs_regulator as gr

    assert set(gr.__all__) <= set(dir(gr))
    assert callable(gr.check_mission) and gr.Vehicle().mass_kg == 1.0


def test_every_public_function_has_explicit_keywords_and_a_numpydoc_docstring():
    import gcs_regulator as gr

    for name in gr.__all__:
        f = getattr(gr, name)
        if inspect.isclass(f):
            continue
        kinds = {p.kind for p in inspect.signature(f).parameters.values()}
        assert inspect.Parameter.VAR_KEYWORD not in kinds, f"{name} hides its keywords behind **"
        assert f.__doc__ and "Returns\n    -------" in f.__doc__, name
    with pytest.raises(TypeError, match="check_mission.*ratehz"):
        gr.check_mission(gr.example_mission("short_hop"), ratehz=50.0)


def test_the_shipped_examples_are_the_repositorys_missions():
    import gcs_regulator as gr

    names = {p.stem for p in (ROOT / "missions").iterdir() if p.suffix in (".toml", ".plan")}
    assert set(gr.example_names()) == names
    assert set(gr.example_names("vehicles")) == {
        p.stem for p in (ROOT / "missions" / "vehicles").glob("*.toml")
    }
    m = gr.example_mission("cmac_box")  # a .plan timed by its hoverSpeed, as the CLI times it
    from gcs_regulator.mission.qgc_plan import load_plan

    assert m.times_s[-1] == pytest.approx(load_plan(str(ROOT / "missions" / "cmac_box.plan")).times_s[-1])
    with pytest.raises(Exception, match="short_hop"):
        gr.example_mission("no-such-mission")


def test_a_report_and_a_simulation_have_a_table_a_figure_and_a_short_repr():
    import math

    import gcs_regulator as gr
    from gcs_regulator.report import segment_passes

    m = gr.example_mission("square")
    r = gr.check_mission(m)
    t = r.to_frame()
    assert list(t.index) == [s.index for s in r.segments]
    for s in r.segments:  # the table holds the report's own numbers
        row = t.loc[s.index]
        assert row["available_s"] == s.available_s and row["passes"] == segment_passes(s, r)
        assert (math.isnan(row["verdict_dwell_s"]) and math.isnan(s.verdict_dwell_s)) or row[
            "verdict_dwell_s"
        ] == s.verdict_dwell_s
    assert len(repr(r)) < 200 and ("FEASIBLE" in repr(r)) and "<table" in r._repr_html_()
    assert len(r.plot().axes) == 2
    sim = gr.simulate_mission(gr.example_mission("short_hop"))
    f = sim.to_frame()
    assert len(f) == sim.t_s.size and f["z_m"].to_numpy() == pytest.approx(sim.x[:, 4])
    assert f["position_error_m"].to_numpy() == pytest.approx(sim.position_error_norm)
    assert len(repr(sim)) < 200 and len(sim.plot().axes) == 3
    import matplotlib.pyplot as plt

    plt.close("all")
