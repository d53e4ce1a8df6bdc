"""Every number a reader of README.md and docs/ takes for a figure has a source.

A number in prose, in a table or in a pasted output block is *traced* when it is one of:

* **not a figure**: an index (equation, section, table, figure, segment, waypoint, row), a small
  count (an integer up to 10), a year, a version;
* **a definition**: a default or limit of the code (a module- or class-level constant, a
  function's default argument, an argparse ``default=``), or a value of a shipped mission or
  vehicle file — in the units it is stored in or in a prefix of them (mm for m, % for a share,
  degrees for radians);
* **a result**: a value in a kept result file the same page links or names (``.json``,
  ``.jsonl``, or a generated page), at the digits printed;
* **tested**: a value a test the page names (``tests/test_x.py::test_y``, or a whole
  ``tests/test_x.py``) asserts the code gives;
* **allowed** in ``tests/doc_numbers.toml``: computed by an expression the test evaluates
  (``tests/doc_values.py`` holds the longer computations), or a fact of another system with
  where it is stated.

What is inside a generated block (``<!-- generated ... -->`` … ``<!-- end ... -->``), a whole
generated page, a ``console`` block a test runs, or a block of commands, code or a mission file
is not scanned: its own test keeps it true.  A trace matches a value, not its meaning: a
hand-typed figure that happens to equal a default passes, so a page names its sources for the
figures it quotes.  ``python tests/doc_numbers.py`` lists what is not traced, page by page.
"""

from __future__ import annotations

import ast
import json
import math
import re
import sys
import tomllib
from dataclasses import dataclass
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
ALLOWED = ROOT / "tests" / "doc_numbers.toml"

#: pages written whole by a command, each kept true by its own test
GENERATED_PAGES = frozenset(
    {
        "docs/cli.md",  # python -m gcs_regulator.cli.reference (test_cli_reference)
        "docs/layout.md",  # python -m gcs_regulator.cli.layout_doc (test_layout_doc)
        "docs/measurements.md",  # python -m gcs_regulator.replay.table render (test_replay)
        "docs/campaign.md",  # python -m gcs_regulator.cli.campaign_doc (test_campaign_doc)
    }
)
#: the pages a reader reads; docs/reference and docs/reproduction are generated
PAGES = ("README.md", "docs/*.md", "docs/commands/*.md")
#: fenced blocks that are input (commands, code, a mission file), or run by tests/test_docs_examples.py
UNSCANNED_FENCES = ("sh", "bash", "python", "toml", "console", "json")
#: a word before a number that makes it an index or a name, not a figure
INDEX_WORDS = re.compile(
    r"(?:eqs?\.|equations?|§|sections?|table|fig\.|figs\.|figures?|segments?|seg|waypoints?|rows?|"
    r"columns?|items?|issues?|steps?|instances?|python|v|version|stop|mode|test|x|y|z)\s*\(?$",
    re.I,
)
#: the second equation of a range: eq. (25)–(31)
EQUATION_RANGE = re.compile(r"\(\d+\)\s*[–-]\s*\($")
NUMBER = re.compile(r"(?<![\w.§/#:+-])(\d{1,3}(?:[  ]\d{3})+|\d+)(?:\.(\d+))?(?![\w/]|\.\d)")
#: unit prefixes a stored value may be printed in: as is, milli, centi, percent, micro, kilo
SCALES = (1.0, 1e3, 1e2, 1e6, 1e-3, 180.0 / math.pi)


@dataclass(frozen=True)
class Number:
    page: str
    line: int
    text: str
    context: str

    @property
    def value(self) -> float:
        return float(self.text.replace(" ", "").replace(" ", ""))

    @property
    def decimals(self) -> int:
        return len(self.text.split(".")[1]) if "." in self.text else 0


def _numbers_in(obj, out: list[float]) -> None:
    if isinstance(obj, bool):
        return
    if isinstance(obj, (int, float)):
        out.append(float(obj))
    elif isinstance(obj, dict):
        for v in obj.values():
            _numbers_in(v, out)
    elif isinstance(obj, (list, tuple)):
        for v in obj:
            _numbers_in(v, out)
    elif isinstance(obj, str):
        out.extend(float(m) for m in re.findall(r"-?\d+(?:\.\d+)?(?:e-?\d+)?", obj))


def _literal_values(node, out: list[float]) -> None:
    for n in ast.walk(node):
        if (
            isinstance(n, ast.Constant)
            and isinstance(n.value, (int, float))
            and not isinstance(n.value, bool)
        ):
            out.append(float(n.value))


@cache
def definitions() -> tuple[float, ...]:
    """The code's defaults and limits, and the shipped missions' and vehicles' values."""
    out: list[float] = []
    for folder in ("gcs_regulator", "sim"):
        for f in sorted((ROOT / folder).rglob("*.py")):
            tree = ast.parse(f.read_text())
            for n in ast.walk(tree):
                if isinstance(n, (ast.Module, ast.ClassDef)):
                    for s in n.body:
                        if isinstance(s, (ast.Assign, ast.AnnAssign)) and s.value is not None:
                            _literal_values(s.value, out)
                elif isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef)):
                    for d in n.args.defaults + [d for d in n.args.kw_defaults if d is not None]:
                        _literal_values(d, out)
                elif isinstance(n, ast.keyword) and n.arg in ("default", "const", "choices"):
                    _literal_values(n.value, out)
    for f in sorted((ROOT / "missions").rglob("*.toml")):
        _numbers_in(tomllib.loads(f.read_text()), out)
    return tuple(sorted(set(out)))


def matches(n: Number, values) -> bool:
    """``n`` is one of ``values`` at its printed digits, in a unit prefix of theirs."""
    tol = 0.5 * 10.0**-n.decimals * (1 + 1e-9)
    x = n.value
    return any(abs(abs(v) * k - x) <= tol for k in SCALES for v in values)


def _strip(text: str) -> str:
    """The page with what is not scanned blanked (lines kept, so line numbers stay true)."""

    def blank(m):
        return re.sub(r"[^\n]", " ", m.group(0))

    text = re.sub(
        r"<!-- (?:generated|fault campaigns: generated).*?<!-- end[^>]*-->", blank, text, flags=re.S
    )
    fences = "|".join(UNSCANNED_FENCES)
    text = re.sub(rf"^```(?:{fences})\n.*?^```", blank, text, flags=re.S | re.M)
    text = re.sub(r"<!--.*?-->", blank, text, flags=re.S)
    text = re.sub(r"\$\$.*?\$\$", blank, text, flags=re.S)
    text = re.sub(r"\$[^$\n]+\$", blank, text)
    text = re.sub(r"`[^`\n]*`", blank, text)  # what is typed: flags, parameters, paths
    text = re.sub(r"\]\([^)]*\)", blank, text)  # link targets
    text = re.sub(r"https?://\S+", blank, text)
    return text


def numbers(page: str, text: str | None = None) -> list[Number]:
    """The figures a reader sees on ``page`` (a path from the repository's root; ``text``: its
    contents, read from the page if not given)."""
    out = []
    text = (ROOT / page).read_text() if text is None else text
    for i, line in enumerate(_strip(text).splitlines(), 1):
        for m in NUMBER.finditer(line):
            n = Number(page, i, m.group(0), line.strip())
            before = line[: m.start()]
            if INDEX_WORDS.search(before.rstrip(" ")) or EQUATION_RANGE.search(before):
                continue
            if n.decimals == 0 and (n.value <= 10 or 1900 <= n.value <= 2030):
                continue
            if re.match(r"\d+(?:\.\d+)+", line[m.start() :]) and line[m.end() : m.end() + 1] == ".":
                continue  # a version (1.16.0)
            out.append(n)
    return out


def _linked(page: str) -> list[Path]:
    """The result files ``page`` links or names: JSON, JSON lines and generated pages."""
    text = (ROOT / page).read_text()
    base = (ROOT / page).parent
    out = []
    for target in re.findall(r"\]\(([^)#\s]+)", text) + re.findall(r"`([\w./-]+\.(?:json|jsonl))`", text):
        for p in (base / target, ROOT / target):
            p = p.resolve()
            if p.is_file() and p.suffix in (".json", ".jsonl", ".md", ".txt") and ROOT in p.parents:
                rel = str(p.relative_to(ROOT))
                if p.suffix != ".md" or rel in GENERATED_PAGES or rel.startswith("docs/reproduction"):
                    out.append(p)
                break
    return out


def _tested(page: str, out: list[float]) -> None:
    """The literals of the tests ``page`` names (a function, or a whole file)."""
    text = (ROOT / page).read_text()
    for path, func in set(re.findall(r"(tests/[\w/]+\.py)(?:::(\w+))?", text)):
        f = ROOT / path
        if not f.is_file():
            continue
        tree = ast.parse(f.read_text())
        if not func:
            _literal_values(tree, out)
            continue
        for n in ast.walk(tree):
            if isinstance(n, ast.FunctionDef) and n.name == func:
                _literal_values(n, out)


@cache
def results(page: str) -> tuple[float, ...]:
    """The values of the result files ``page`` links or names, and of the tests it names."""
    out: list[float] = []
    _tested(page, out)
    for p in _linked(page):
        text = p.read_text()
        if p.suffix == ".json":
            _numbers_in(json.loads(text), out)
        elif p.suffix == ".jsonl":
            for line in text.splitlines():
                if line.strip():
                    _numbers_in(json.loads(line), out)
        else:
            _numbers_in(text, out)
    return tuple(sorted(set(out)))


@cache
def allowed() -> dict:
    return tomllib.loads(ALLOWED.read_text())


def _allowance(n: Number) -> dict | None:
    for a in allowed().get("computed", []) + allowed().get("external", []):
        if a["page"] == n.page and n.text in a["numbers"]:
            return a
    return None


def evaluate(expr: str) -> list[float]:
    """An allowance's expression, evaluated with the project importable; its numbers."""
    import importlib

    names = {
        "math": math,
        "np": importlib.import_module("numpy"),
        "imp": importlib.import_module,
        "v": importlib.import_module("doc_values"),
    }
    out: list[float] = []
    _numbers_in(_as_plain(eval(expr, names)), out)  # noqa: S307 - the repository's own file
    return out


def _as_plain(v):
    try:
        import numpy as np

        if isinstance(v, np.ndarray):
            return v.tolist()
        if isinstance(v, np.generic):
            return v.item()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(v, (list, tuple)):
        return [_as_plain(x) for x in v]
    return v


def pages() -> list[str]:
    out = []
    for pattern in PAGES:
        for p in sorted(ROOT.glob(pattern)):
            rel = str(p.relative_to(ROOT))
            if rel not in GENERATED_PAGES:
                out.append(rel)
    return out


def untraced(page: str, text: str | None = None) -> list[Number]:
    """The figures on ``page`` (or in ``text``, as if it were on ``page``) with no source."""
    defs = definitions()
    out = []
    for n in numbers(page, text):
        if matches(n, defs) or matches(n, results(page)):
            continue
        a = _allowance(n)
        if a is not None and ("expr" not in a or matches(n, evaluate(a["expr"]))):
            continue
        out.append(n)
    return out


if __name__ == "__main__":
    total = 0
    for page in pages():
        bad = untraced(page)
        total += len(bad)
        for n in bad:
            print(f"{n.page}:{n.line}: {n.text}  | {n.context[:110]}")
    print(f"{total} numbers without a source", file=sys.stderr)
    sys.exit(1 if total else 0)
