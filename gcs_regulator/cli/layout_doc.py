"""The layout page (docs/layout.md), generated from the packages themselves: each package's
``__init__`` paragraph and each module's first docstring sentence::

    python -m gcs_regulator.cli.layout_doc > docs/layout.md

``tests/test_layout_doc.py`` fails when docs/layout.md is not what this prints.
"""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
#: the packages shown, top of the import layers first (pyproject.toml [tool.importlinter])
PACKAGES = (
    "gcs_regulator",
    "gcs_regulator/cli",
    "sim",
    "gcs_regulator/fly",
    "gcs_regulator/replay",
    "gcs_regulator/scale",
    "gcs_regulator/link",
    "gcs_regulator/log",
    "gcs_regulator/verdict",
    "gcs_regulator/identify",
    "gcs_regulator/mission",
    "gcs_regulator/theory",
)


def _docstring(path: Path) -> str:
    return ast.get_docstring(ast.parse(path.read_text())) or ""


#: abbreviations whose full stop does not end a sentence
ABBREVIATIONS = ("e.g", "i.e", "Fig", "eq", "Eq", "cf", "vs")


def plain(text: str) -> str:
    """reStructuredText markup as Markdown: roles (``:mod:`~a.b```) as code, double back-quotes
    as single, a paragraph's closing ``::`` as a colon."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    text = text.replace("``", "`")
    return re.sub(r"::(\s|$)", r":\1", text)


def first_paragraph(text: str) -> str:
    """The docstring's first paragraph, on one line."""
    return plain(" ".join(text.strip().split("\n\n")[0].split()))


def first_sentence(text: str) -> str:
    """The docstring's first sentence, on one line (up to the first full stop before a space or
    the end of its first paragraph)."""
    para = first_paragraph(text)
    for i, ch in enumerate(para):
        if ch == "." and (i + 1 == len(para) or para[i + 1] == " ") and not para[:i].endswith(ABBREVIATIONS):
            return para[: i + 1]
    return para


def _cell(text: str) -> str:
    return text.replace("|", "\\|")


def markdown(root: Path = ROOT) -> str:
    """The page: the layers' rule, then a section per package with its modules' first sentences."""
    out = [
        "# Layout",
        "",
        "Generated from the code by `python -m gcs_regulator.cli.layout_doc > docs/layout.md` (a test",
        "fails when this page is stale). Packages are listed from the top of the import layers down:",
        "a package imports only the ones below it (`lint-imports` checks the contracts in",
        "`pyproject.toml`, `tests/test_layers.py`), and `theory/`, `verdict/`, `identify/` and",
        "`mission/core.py` do no I/O.",
    ]
    for pkg in PACKAGES:
        folder = root / pkg
        out += ["", f"## `{pkg}/`", "", first_paragraph(_docstring(folder / "__init__.py")), ""]
        out += ["| module | what it holds |", "|---|---|"]
        for path in sorted(folder.glob("*.py")):
            if path.name in ("__init__.py", "__main__.py"):
                continue
            out.append(f"| `{path.name}` | {_cell(first_sentence(_docstring(path)))} |")
    out += [
        "",
        'Benchmarks: `python -m pytest tests/benchmarks --benchmark-enable -m "slow or not slow"`',
        "(math), `python tests/benchmarks/bench_fly_loop.py --rate 200 [--live]`,",
        "`python tests/benchmarks/bench_sim.py`, `python tests/benchmarks/bench_replay.py`,",
        "`python tests/benchmarks/bench_start.py`.",
    ]
    return "\n".join(out) + "\n"


if __name__ == "__main__":
    sys.stdout.write(markdown())
