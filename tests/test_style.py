"""The tree is formatted and linted by ruff (pyproject.toml [tool.ruff]: line length 110)."""

import shutil
import subprocess

import pytest

from conftest import ROOT


@pytest.mark.parametrize("args", [["check", "."], ["format", "--check", "."]])
def test_ruff_is_clean(args):
    ruff = shutil.which("ruff") or pytest.fail("ruff is not installed (pip install -e '.[test]')")
    proc = subprocess.run([ruff, *args], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-1000:]


MAX_FUNCTION_LINES = 80


def test_no_long_function_without_a_reason():
    """A function over 80 lines says why in a ``# long:`` comment at its top (an argparse
    builder, a compiled kernel, one validation per key…); the rest are split into named steps."""
    import ast

    unexplained = []
    for path in sorted(list((ROOT / "gcs_regulator").rglob("*.py")) + list((ROOT / "sim").rglob("*.py"))):
        text = path.read_text()
        lines = text.splitlines()
        for node in ast.walk(ast.parse(text)):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                length = node.end_lineno - node.lineno + 1
                if length <= MAX_FUNCTION_LINES:
                    continue
                first = node.body[0]
                doc = isinstance(first, ast.Expr) and isinstance(getattr(first, "value", None), ast.Constant)
                top = (first.end_lineno if doc else node.lineno) + 3  # the comment right under the docstring
                head = lines[node.lineno - 1 : top]
                if not any(ln.strip().startswith("# long:") for ln in head):
                    unexplained.append(f"{path.relative_to(ROOT)}:{node.lineno} {node.name} ({length} lines)")
    assert not unexplained, "split these, or say why in a '# long:' comment at their top:\n" + "\n".join(
        unexplained
    )


def test_the_flight_reads_as_a_short_script_of_its_phases():
    """fly/session.py orders the phases; each phase's detail lives with its concept (opening,
    connect, protections, gate, handover, summary), so it stays short and so do its functions."""
    import ast

    path = ROOT / "gcs_regulator" / "fly" / "session.py"
    text = path.read_text()
    assert len(text.splitlines()) <= 250
    long = [
        f"{n.name} ({n.end_lineno - n.lineno + 1} lines)"
        for n in ast.walk(ast.parse(text))
        if isinstance(n, ast.FunctionDef) and n.end_lineno - n.lineno + 1 > 60
    ]
    assert not long, long
