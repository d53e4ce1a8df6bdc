"""Fuzzing every subcommand as a careless user would: generated flag values and mission files.

Whatever comes in, ``main(argv)`` returns a documented exit code (0 done, 1 refused or
infeasible, 2 bad input, 3 not completed), never raises (a traceback reaching a user is a
bug), prints only JSON on stdout with ``--json``, and never prints PASS or FEASIBLE beside a
number that is not finite.  About 2 000 cases per run (``FLAG_CASES`` + ``MISSION_CASES``).
"""

from __future__ import annotations

import contextlib
import io
import json
import math
import os
import signal
import tempfile

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from conftest import ROOT
from gcs_regulator.cli import main

HOP = str(ROOT / "missions" / "short_hop.toml")
#: nasty flag values per run: the default run draws an eighth of the slow run's 1 600
FLAG_CASES = 200
FLAG_CASES_SLOW = 1600
MISSION_CASES = 400
CODES = {0, 1, 2, 3}

#: values a careless user types: extremes, signed zeros, subnormals, non-numbers, unicode, lists
NASTY = st.one_of(
    st.sampled_from(
        [
            "1e308",
            "-1e308",
            "-0",
            "0",
            "5e-324",
            "nan",
            "inf",
            "-inf",
            "-1",
            "1e-300",
            "abc",
            "",
            " ",
            "😀",
            "1,2",
            "1,,2",
            "0x10",
            "1_000",
            "٣",
            "9" * 400,
            "-",
            "--",
            "1e309",
            "+5",
            "0.0.0",
        ]
    ),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(min_value=-(2**70), max_value=2**70).map(str),
    st.text(max_size=30),
)

#: (subcommand and fixed arguments, the flags whose values are fuzzed): nothing here starts a
#: flight or a long computation when the value happens to be valid — the fixed arguments end
#: each case in a refusal after the fuzzed flag is validated (fly waits 0.05 s for a heartbeat
#: on a loopback port nobody serves; campaign refuses its local:0 scheduler; sweep and
#: reproduce refuse their output, sim its duration)
BASES = {
    "design": ["design", "--json"],
    "check": ["check", HOP, "--json"],
    "plan": ["plan", HOP, "--json", "-o", "{tmp}/p.toml"],
    "fly": ["fly", HOP, "--json", "--connect", "udpin:127.0.0.1:9", "--heartbeat-timeout", "0.05"],
    "sweep": ["sweep", HOP, "--json", "--quiet", "--out", "{tmp}/x.txt"],
    "reproduce": ["reproduce", "--out", "{tmp}/a-file", "--mission", "{tmp}/none.toml"],
    "sim": ["sim", "--quiet", "--duration=-1"],
    "replay": ["replay", "{tmp}/none.mcap", "--json"],
    "mission": [
        "mission",
        "upload",
        "{tmp}/none.plan",
        "--connect",
        "udpin:127.0.0.1:9",
        "--timeout",
        "0.05",
    ],
    "identify": ["identify", "{tmp}/none.mcap", "--json"],
    "campaign": [
        "campaign",
        "--random",
        "1",
        "--sitl",
        "builtin",
        "--scheduler",
        "local:0",
        "--json",
        "--out",
        "{tmp}/r.jsonl",
    ],  # fmt: skip
}
#: flags not fuzzed, and why (every other flag that takes a value is)
NOT_FUZZED = {
    (
        "sim",
        "--duration",
    ): "the fixed --duration=-1 is what ends every sim case; a valid one would run the vehicle",
    ("check", "--sweep"): "a valid N runs N nonlinear simulations",
    (
        "check",
        "--connect",
    ): "a valid URL waits for a vehicle's heartbeat (connect's own timeouts are tested in test_links)",
}


def _valued_flags(sub: str) -> list[str]:
    import argparse

    from gcs_regulator.cli import build_parser

    parser = build_parser()
    action = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    return [
        a.option_strings[-1]
        for a in action.choices[sub]._actions
        if a.option_strings and a.nargs != 0 and (sub, a.option_strings[-1]) not in NOT_FUZZED
    ]


TARGETS = [(base, _valued_flags(sub)) for sub, base in BASES.items()]
#: switches drawn on top of a case (none of them starts work the bases refuse)
SWITCHES = {
    "check": ["--noise-worst-case", "--no-disturbance-model", "--linear-only"],
    "fly": ["--set-params", "--force", "--land", "--no-disturbance-model", "--quiet"],
    "plan": ["--lead-in"],
    "campaign": ["--resume", "--quiet"],
    "replay": ["--reanalyse"],
}


def test_the_fuzz_covers_every_subcommand_and_every_flag():
    import argparse

    from gcs_regulator.cli import build_parser

    action = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction))
    assert set(BASES) == set(action.choices)
    assert {"--drift", "--gust", "--noise-sigma"} <= set(_valued_flags("check"))
    assert all(flags for _, flags in TARGETS)
    from gcs_regulator.cli import build_parser as bp

    sub = next(a for a in bp()._actions if isinstance(a, argparse._SubParsersAction))
    for name, switches in SWITCHES.items():
        known = {s for a in sub.choices[name]._actions for s in a.option_strings}
        assert set(switches) <= known, (name, set(switches) - known)


@pytest.mark.parametrize(("target", "value"), [(("fly", "--heartbeat-timeout"), "1e308")])
def test_a_valid_long_wait_is_obeyed_and_ended_by_the_case_budget(target, value):
    """The budget ends a case that waits as told; it is not a hang, so the fuzz may draw such values."""
    global CASE_BUDGET_S
    base = BASES[target[0]]
    kept, CASE_BUDGET_S = CASE_BUDGET_S, 1.0
    try:
        argv = [a.format(tmp=_tmp.name) for a in base] + [f"{target[1]}={value}"]
        rc, _, _ = _run(argv)
    finally:
        CASE_BUDGET_S = kept
    assert rc is None
    assert _waits_as_told(target[0], target[1], value)
    assert not _waits_as_told(target[0], target[1], "nan")
    assert not _waits_as_told("check", "--drift", value)


#: the flags that tell a command how long to wait for a vehicle: a valid large value is obeyed
#: (the case waits as told, and the budget below ends it); anything else that outlasts the
#: budget is a hang and fails the case
WAITS = {("fly", "--heartbeat-timeout")}
#: wall seconds one case may take before it is stopped (the slowest refusal takes ~1 s)
CASE_BUDGET_S = 20.0


class _OverBudget(BaseException):
    """Raised into a case that outlasted ``CASE_BUDGET_S`` (a BaseException: no ``except Exception``
    in the command under test swallows it)."""


def _stop_case(signum, frame):
    raise _OverBudget


_tmp = tempfile.TemporaryDirectory(prefix="gcsr-fuzz-")
open(os.path.join(_tmp.name, "a-file"), "w").close()


def _run(argv: list[str]) -> tuple[int | None, str, str]:
    """Run one case; its exit code, or None when it outlasted ``CASE_BUDGET_S``."""
    out, err = io.StringIO(), io.StringIO()
    # in the fuzz's own folder: a value that happens to be a valid relative path (a log, a report
    # folder) is written there, never into the checkout
    previous = signal.signal(signal.SIGALRM, _stop_case)
    signal.setitimer(signal.ITIMER_REAL, CASE_BUDGET_S)
    try:
        with contextlib.chdir(_tmp.name), contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
            try:
                rc = main(argv)
            except SystemExit as exc:  # argparse's own refusal: one line, exit 2
                rc = exc.code
            except _OverBudget:
                rc = None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
    return rc, out.getvalue(), err.getvalue()


def _waits_as_told(sub: str, flag: str, value: str) -> bool:
    """True when ``flag=value`` is a valid wait of at least the case budget, which the command obeys."""
    try:
        wait_s = float(value)
    except ValueError:
        return False
    return (sub, flag) in WAITS and math.isfinite(wait_s) and wait_s >= CASE_BUDGET_S


def _assert_sane(argv, rc, out, err) -> None:
    assert rc in CODES, (argv, rc, err[-500:])
    assert "Traceback" not in err, (argv, err[-2000:])
    if "--json" in argv and out.strip():
        doc = json.loads(
            out, parse_constant=_no_constant
        )  # only JSON on stdout, valid JSON (no NaN / Infinity)
        _no_pass_beside_nonfinite(doc)
    for line in out.splitlines():
        if "PASS" in line or "FEASIBLE" in line:
            assert "nan" not in line.lower().split() and "inf" not in line.lower().split(), (argv, line)


def _no_constant(name: str):
    raise AssertionError(f"{name} in --json output: not JSON")


def _no_pass_beside_nonfinite(doc) -> None:
    """A segment that passes has finite numbers where a number is (null is how JSON says 'never')."""
    for seg in doc.get("segments", []) if isinstance(doc, dict) else []:
        if seg.get("verdict") == "PASS" or seg.get("feasible") is True:
            for k, v in seg.items():
                assert not (isinstance(v, float) and not math.isfinite(v)), (k, v)


def _nasty_flag(target, data) -> None:
    base, flags = target
    flag = data.draw(st.sampled_from(flags))
    value = data.draw(NASTY)
    if value.startswith("/"):  # a path flag's value stays inside the fuzz's folder
        value = "." + value
    switches = data.draw(
        st.lists(st.sampled_from(SWITCHES.get(base[0], ["--json"])), max_size=2, unique=True)
    )
    argv = [a.format(tmp=_tmp.name) for a in base] + switches + [f"{flag}={value}"]
    rc, out, err = _run(argv)
    if rc is None:
        assert _waits_as_told(base[0], flag, value), (argv, "outlasted the case budget", err[-500:])
        return
    _assert_sane(argv, rc, out, err)


@settings(max_examples=FLAG_CASES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(target=st.sampled_from(TARGETS), data=st.data())
def test_every_subcommand_survives_nasty_flag_values(target, data):
    _nasty_flag(target, data)


@pytest.mark.slow
@settings(max_examples=FLAG_CASES_SLOW, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(target=st.sampled_from(TARGETS), data=st.data())
def test_every_subcommand_survives_many_more_nasty_flag_values(target, data):
    _nasty_flag(target, data)


NUMBER = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True),
    st.sampled_from([0.0, -0.0, 5e-324, 1e308, -1e308, 1.0, 2.0, 10.0]),
    st.integers(min_value=-(2**64), max_value=2**64),
    st.booleans(),
    st.text(max_size=5),
)
VECTOR = st.one_of(st.lists(NUMBER, min_size=0, max_size=4), NUMBER)


@st.composite
def missions(draw):
    """A mission document: mostly sane waypoints with one or two nasty values."""
    n = draw(st.integers(min_value=0, max_value=4))
    wps = []
    for i in range(n):
        pos = draw(st.one_of(st.just([float(i), 0.0, 2.0]), VECTOR))
        t = draw(st.one_of(st.just(float(4 * i)), NUMBER))
        wps.append({"position_m": pos, "time_s": t})
    mission = {"name": draw(st.one_of(st.just("fuzz"), st.text(max_size=8))), "permissible_error_m": 0.02}
    for key in draw(
        st.lists(
            st.sampled_from(
                [
                    "permissible_error_m",
                    "yaw_rad",
                    "min_clearance_m",
                    "max_range_m",
                    "start_state",
                    "origin_m",
                    "closed",
                ]
            ),
            max_size=2,
        )
    ):
        mission[key] = draw(VECTOR)
    return {"mission": mission, "waypoints": wps}


def _toml(doc: dict) -> str:
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, float):
            return "nan" if v != v else ("inf" if v == math.inf else "-inf" if v == -math.inf else repr(v))
        if isinstance(v, int):
            return str(v)
        if isinstance(v, str):
            return json.dumps(v)
        return "[" + ", ".join(val(x) for x in v) + "]"

    lines = ["[mission]"] + [f"{k} = {val(v)}" for k, v in doc["mission"].items()]
    for wp in doc["waypoints"]:
        lines += ["[[waypoints]]"] + [f"{k} = {val(v)}" for k, v in wp.items()]
    return "\n".join(lines) + "\n"


@settings(max_examples=MISSION_CASES, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(doc=missions())
def test_check_survives_generated_missions(doc):
    path = os.path.join(_tmp.name, "m.toml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(_toml(doc))
    argv = ["check", path, "--json"]
    rc, out, err = _run(argv)
    assert rc is not None, (argv, "outlasted the case budget", open(path).read())
    _assert_sane(argv, rc, out, err)
