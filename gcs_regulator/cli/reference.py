"""The CLI reference (docs/cli.md), generated from the argparse parser itself:

    python -m gcs_regulator.cli.reference > docs/cli.md

``tests/test_cli_reference.py`` fails when docs/cli.md is not what this prints.
"""

from __future__ import annotations

import argparse
import sys

from . import HelpFormatter, build_parser

WIDTH = 100


def _fixed(prog):
    return HelpFormatter(prog, width=WIDTH, max_help_position=32)


def markdown() -> str:
    """Every subcommand's ``--help`` (at a fixed width), under one heading each."""
    parser = build_parser()
    parser.formatter_class = _fixed
    out = [
        "# CLI reference",
        "",
        "Generated from the parser by `python -m gcs_regulator.cli.reference > docs/cli.md` "
        "(a test fails when this page is stale). Each command in depth: [commands.md](commands.md).",
        "",
        "```",
        parser.format_help().rstrip(),
        "```",
    ]
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    for name, p in sub.choices.items():
        p.formatter_class = _fixed
        out += ["", f"## {name}", "", "```", p.format_help().rstrip(), "```"]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    sys.stdout.write(markdown())
