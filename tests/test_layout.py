"""Layout rules of the package: no module over 600 lines, no function over 120 lines (small
modules and functions are easier to read, test and review)."""

import ast
from pathlib import Path

PKG = Path(__file__).resolve().parents[1] / "meshtwin"
MAX_MODULE_LINES = 600
MAX_FUNCTION_LINES = 120


def _sources():
    return sorted(PKG.rglob("*.py"))


def test_no_module_is_too_long():
    long = {
        str(p.relative_to(PKG.parent)): n
        for p in _sources()
        if (n := len(p.read_text(encoding="utf-8").splitlines())) > MAX_MODULE_LINES
    }
    assert long == {}


def test_no_function_is_too_long():
    long = {}
    for p in _sources():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long[f"{p.relative_to(PKG.parent)}:{node.name}"] = n
    assert long == {}
