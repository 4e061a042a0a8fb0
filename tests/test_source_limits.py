"""Issue 11's limits on the source: no file of the packages over 700 lines, no function (kernel
bodies included) over 120 lines, so that a change that grows one past them fails here."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("quad_env", "policies", "train", "evaluate")
SOURCES = sorted(p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py"))


@pytest.mark.parametrize("path", SOURCES, ids=[str(p.relative_to(ROOT)) for p in SOURCES])
def test_source_file_and_its_functions_stay_within_the_limits(path):
    text = path.read_text(encoding="utf-8")
    assert text.count("\n") <= 700, f"{path.relative_to(ROOT)}: {text.count(chr(10))} lines"
    long = [(n.name, n.end_lineno - n.lineno + 1) for n in ast.walk(ast.parse(text))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
            and n.end_lineno - n.lineno + 1 > 120]
    assert not long, f"{path.relative_to(ROOT)}: functions over 120 lines: {long}"


def test_the_packages_are_found():
    assert len(SOURCES) > 50
