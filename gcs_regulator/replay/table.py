"""Flight logs → the rows of docs/measurements.md, and the rows → that page.

    python -m gcs_regulator.replay.table rows LOG.mcap... --group "Links" --title "SiK-like radio" \\
        --into docs/measurements/flights.json
    python -m gcs_regulator.replay.table render docs/measurements/flights.json > docs/measurements.md

``rows`` reads each log as ``replay --json`` does and keeps one row per flight: what was run
(the log's ``run`` metadata: command, UTC start, commit; a log written before fly recorded it
takes them from ``--command`` / ``--commit``, and its start from the log's first message),
the stack, the mission, ε_s, the waypoint errors, the error after the dwell, the loop rate
planned and measured, the link, and the verdict judged.  A row replaces the one of the same
log name.  ``render`` is pure: the tables from the rows (a test checks the page against them).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

KEYS = (
    "group", "title", "log", "command", "started_utc", "commit", "stack", "mission", "eps_s_m",
    "completed", "reason", "waypoint_errors_m", "max_error_after_dwell_m", "rms_error_after_dwell_m",
    "loop_rate_planned_hz", "loop_rate_hz", "link", "setpoints", "check_feasible", "agrees",
)  # fmt: skip


def row(path: str, group: str, title: str, command: str | None = None, commit: str | None = None) -> dict:
    """One flight's row from its log (``replay``'s own analysis)."""
    from . import analyse, load

    log = load(path)
    a = analyse(log)
    md = log.status.metadata
    run = md.get("run", {})
    s = a.get("fly_summary") or {}
    command = run.get("command") or command or "unknown"
    # the log's own folder (where this machine kept it) is left out: the row names the log
    command = command.replace(os.path.dirname(os.path.abspath(path)) + os.sep, "")
    started = run.get("started_utc") or time.strftime(
        "%Y-%m-%dT%H:%M:%SZ", time.gmtime(min(log.first_ns.values(), default=0) / 1e9)
    )
    out = {
        "group": group,
        "title": title,
        "log": os.path.basename(path),
        "command": command,
        "started_utc": started,
        "commit": run.get("commit") or commit or "unknown",
        "stack": s.get("autopilot"),
        "mission": md.get("mission", {}).get("name"),
        "eps_s_m": float(md.get("mission", {}).get("permissible_error_m", "nan")),
        "completed": s.get("completed"),
        "reason": s.get("reason"),
        "waypoint_errors_m": s.get("waypoint_errors_m") or [],
        "max_error_after_dwell_m": s.get("max_error_after_dwell_m"),
        "rms_error_after_dwell_m": s.get("rms_error_after_dwell_m"),
        "loop_rate_planned_hz": s.get("loop_rate_planned_hz"),
        "loop_rate_hz": s.get("loop_rate_hz"),
        "link": s.get("link"),
        "setpoints": s.get("setpoints", "attitude"),
        "check_feasible": s.get("check_feasible"),
        "agrees": a.get("agrees"),
    }
    return {k: out[k] for k in KEYS}


def _mm(v) -> str:
    return "—" if v is None else f"{1000 * v:.1f}"


def render(rows: list[dict]) -> str:
    """The page: one table per group, in the order the groups first appear."""
    groups: dict[str, list[dict]] = {}
    for r in rows:
        groups.setdefault(r["group"], []).append(r)
    out = [
        "# Measurements",
        "",
        "Flights of the regulator and of the stacks' own position control, on the built-in vehicle and",
        "on real ArduCopter and PX4 SITLs, each row read from the flight's own MCAP log. This page is",
        "generated: `python -m gcs_regulator.replay.table rows LOG.mcap... --group G --title T --into",
        "docs/measurements/flights.json` reads the rows from the logs (replay's own analysis and the",
        "flight summary), `python -m gcs_regulator.replay.table render docs/measurements/flights.json >",
        "docs/measurements.md` writes the page, and a test fails when the page differs from its rows.",
        "Each row names the command, the UTC time and the commit that flew it.",
        "",
        "Errors in mm, in the vehicle's own estimate (what a ground station sees; how far each SITL's",
        "estimate is from its simulated truth: [autopilots.md](autopilots.md)); *after the dwell*: the",
        "tracking error once each segment's dwell time has passed (max / RMS); *agrees*: replay's",
        "judgement of the verdict (every segment within the verdict's time, every waypoint within ε_s).",
        "The verdict's own measurements: [verdict.md](verdict.md); the failsafes': [safety.md](safety.md);",
        "the links': [links.md](links.md).",
    ]
    for g, rs in groups.items():
        out += ["", f"## {g}", ""]
        out += [
            "| flight | stack | mission, ε_s (mm) | loop rate planned / flown (Hz) | waypoint errors | after the dwell max / RMS | result | agrees |",
            "|---|---|---|---|---|---|---|---|",
        ]  # fmt: skip
        for r in rs:
            planned = "—" if r["loop_rate_planned_hz"] is None else f"{r['loop_rate_planned_hz']:g}"
            flown = "—" if r["loop_rate_hz"] is None else f"{r['loop_rate_hz']:.1f}"
            wps = ", ".join(_mm(e) for e in r["waypoint_errors_m"]) or "—"
            after = f"{_mm(r['max_error_after_dwell_m'])} / {_mm(r['rms_error_after_dwell_m'])}"
            res = "completed" if r["completed"] else (r["reason"] or "—")
            agrees = {True: "yes", False: "no", None: "—"}[r["agrees"]]
            if r.get("setpoints") == "position":
                agrees = "— (the verdict is the regulator's)"
            elif not r["completed"]:
                agrees = "— (not completed)"
            out.append(
                f"| {r['title']} | {r['stack']} | {r['mission']}, {1000 * r['eps_s_m']:g} | {planned} / {flown} | "
                f"{wps} | {after} | {res} | {agrees} |"
            )
        out += ["", "Each flight: what was run, when, by which code."]
        out += [""] + [
            f"- **{r['title']}** (`{r['log']}`, {r['started_utc']}, commit `{r['commit']}`): `{r['command']}`"
            for r in rs
        ]
    return "\n".join(out + FIGURES) + "\n"


#: the page's last section: the figures reproduce --docs makes (stamped, checked current by a test)
FIGURES = [
    "",
    "## Figures",
    "",
    "Made by `gcs-regulator reproduce --docs`, which stamps them with the commit and a digest of the",
    "code that made them (`docs/figures.stamp.json`; a test fails when the code has changed since).",
    "The reproduction of the paper (its K and the default design):",
    "[reproduction/report.md](reproduction/report.md). A flight of the paper mission against the",
    "built-in vehicle (`fly missions/paper_example.toml --sim`) as `replay --plot` draws it, its text",
    "summary in [flight/summary.txt](flight/summary.txt):",
    "",
    "![flown vs planned path](flight/path3d.png)",
    "![per-axis tracking](flight/tracking.png)",
    "![error norm](flight/error.png)",
    "![loop timing](flight/timing.png)",
    "",
    "More in [flight/](flight/) (`timer.png`, `setpoints.png`).",
]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m gcs_regulator.replay.table", description=__doc__.split("\n")[0]
    )
    sub = p.add_subparsers(dest="what", required=True)
    r = sub.add_parser("rows", help="read logs into rows")
    r.add_argument("logs", nargs="+")
    r.add_argument("--into", required=True, help="the rows file (JSON), created or updated")
    r.add_argument("--group", required=True)
    r.add_argument("--title", action="append", help="one per log, in order (default: the log's name)")
    r.add_argument("--command", help="for a log without run metadata: the command that flew it")
    r.add_argument("--commit", help="for a log without run metadata: the commit that flew it")
    d = sub.add_parser("render", help="the page from the rows")
    d.add_argument("rows")
    a = p.parse_args(argv)
    if a.what == "render":
        with open(a.rows) as fh:
            sys.stdout.write(render(json.load(fh)))
        return 0
    titles = a.title or []
    rows = json.load(open(a.into)) if os.path.exists(a.into) else []
    for i, path in enumerate(a.logs):
        new = row(
            path, a.group, titles[i] if i < len(titles) else os.path.basename(path), a.command, a.commit
        )
        rows = [x for x in rows if x["log"] != new["log"]] + [new]
        print(f"table: {new['log']}: {new['title']}", file=sys.stderr)
    with open(a.into, "w") as fh:
        json.dump(rows, fh, indent=1)
        fh.write("\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
