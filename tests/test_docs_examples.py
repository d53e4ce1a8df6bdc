"""The command pages' examples run as shown: every ``console`` block's ``$ gcs-regulator ...``
command is run from the checkout (those needing a SITL or a vehicle are not written as console
blocks) and every line the page shows after it, but ``...``, is in its output."""

from __future__ import annotations

import re
import shlex
import subprocess
import sys

import pytest

from conftest import ROOT

PAGES = sorted((ROOT / "docs" / "commands").glob("*.md")) + [
    ROOT / "README.md",
    ROOT / "docs" / "getting-started.md",
    ROOT / "docs" / "verdict.md",
]


def examples() -> list[tuple[str, str, list[str]]]:
    """(page, command, the lines shown after it) of every console block."""
    out = []
    for page in PAGES:
        for block in re.findall(r"```console\n(.*?)```", page.read_text(), flags=re.S):
            cmd, shown = None, []
            for line in block.splitlines():
                if line.startswith("$ "):
                    if cmd:
                        out.append((page.name, cmd, shown))
                    cmd, shown = line[2:], []
                elif line.strip() and line.strip() != "...":
                    shown.append(line.rstrip())
            if cmd:
                out.append((page.name, cmd, shown))
    return out


def test_there_are_examples_to_run():
    assert len(examples()) >= 2


@pytest.mark.parametrize("page, command, shown", examples(), ids=lambda v: v if isinstance(v, str) else None)
def test_an_example_prints_what_its_page_shows(page, command, shown):
    argv = shlex.split(command)
    assert argv[0] == "gcs-regulator", command
    p = subprocess.run([sys.executable, "-m", "gcs_regulator.cli", *argv[1:]], cwd=ROOT, capture_output=True,
                       text=True, timeout=300)  # fmt: skip
    lines = [ln.rstrip() for ln in (p.stdout + p.stderr).splitlines()]
    missing = [s for s in shown if s not in lines]
    assert not missing, f"{page}: `{command}` no longer prints:\n" + "\n".join(missing)
