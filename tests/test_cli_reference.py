"""docs/cli.md is the parser's own help: regenerate it with
``python -m gcs_regulator.cli.reference > docs/cli.md`` when a flag changes."""

import argparse
import subprocess
import sys

from conftest import ROOT
from gcs_regulator.cli.reference import markdown


def test_cli_reference_is_current():
    assert (ROOT / "docs" / "cli.md").read_text() == markdown(), (
        "docs/cli.md is stale: python -m gcs_regulator.cli.reference > docs/cli.md"
    )


def _flags_by_subcommand():
    import argparse

    from gcs_regulator.cli import build_parser

    sub = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    for name, parser in sub.choices.items():
        for action in parser._actions:
            for flag in action.option_strings:
                yield name, flag, action


def test_speed_is_a_speed_in_every_subcommand_and_a_time_factor_is_never_called_so():
    speeds = [(name, a) for name, flag, a in _flags_by_subcommand() if flag == "--speed"]
    assert speeds, "no subcommand has --speed"
    for name, action in speeds:
        assert "m/s" in ((action.help or "") + (action.metavar or "")).lower(), (name, action.help)
    for name, flag, action in _flags_by_subcommand():
        words = (action.help or "").lower()
        if "faster than" in words or "speed factor" in words:
            assert flag in ("--time-factor", "--sim-speed"), (name, flag, action.help)


def test_a_wind_is_a_speed_and_a_force_says_so():
    winds = {(name, flag): a for name, flag, a in _flags_by_subcommand() if flag.startswith("--wind")}
    assert {n for n, f in winds if f == "--wind"} == {"campaign"}  # m/s, as ArduPilot's SIM_WIND_SPD
    assert "N" in winds[("sim", "--wind-force")].help


def test_a_subcommand_parsed_alone_is_the_same_parser_as_among_all():
    from gcs_regulator.cli import EXIT_CODES, build_parser

    full = build_parser()
    subs = next(a for a in full._actions if isinstance(a, argparse._SubParsersAction)).choices
    for name in EXIT_CODES:
        alone = build_parser(name)
        only = next(a for a in alone._actions if isinstance(a, argparse._SubParsersAction)).choices
        assert list(only) == [name]
        assert only[name].format_help() == subs[name].format_help()


def test_version_names_the_installed_distribution():
    from importlib.metadata import version

    out = subprocess.run(
        [sys.executable, "-m", "gcs_regulator.cli", "--version"], capture_output=True, text=True, timeout=60
    )
    assert out.returncode == 0 and out.stdout.strip() == f"gcs-regulator {version('gcs_regulator')}"
