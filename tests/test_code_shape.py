"""No function over 100 lines (outside compiled numba kernels) and no module over 800 lines in
``pipeline/``, measured from the AST: a function or module that grows past them fails here.

A function's length is its ``def`` line to its last line (docstring and comments included: they
are read too); a nested function counts on its own and inside its parent. A compiled kernel
(``@njit`` / ``@numba.jit`` ...) is exempt: splitting one costs a call per sample, and numba
inlines nothing across the split.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "pipeline"
MAX_FUNCTION_LINES = 100
MAX_MODULE_LINES = 800
COMPILED = {"njit", "jit", "vectorize", "guvectorize", "cfunc"}

#: Functions allowed over the limit, each with its reason (none now: keep it that way).
ALLOWED_LONG_FUNCTIONS: set[tuple[str, str]] = set()


def _compiled(node: ast.FunctionDef | ast.AsyncFunctionDef) -> bool:
    for d in node.decorator_list:
        f = d.func if isinstance(d, ast.Call) else d
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        if name in COMPILED:
            return True
    return False


def function_lengths(path: Path) -> dict[str, int]:
    """Every (non-compiled) function of a module -> its length in lines."""
    out = {}
    for node in ast.walk(ast.parse(path.read_text(), filename=str(path))):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef) and not _compiled(node):
            n = node.end_lineno - node.lineno + 1
            out[node.name] = max(n, out.get(node.name, 0))
    return out


def _modules() -> list[Path]:
    return sorted(PACKAGE.rglob("*.py"))


def test_no_function_is_longer_than_the_limit() -> None:
    long = {
        (p.relative_to(ROOT).as_posix(), name): n
        for p in _modules()
        for name, n in function_lengths(p).items()
        if n > MAX_FUNCTION_LINES
    }
    unexpected = {k: n for k, n in long.items() if k not in ALLOWED_LONG_FUNCTIONS}
    assert not unexpected, f"functions over {MAX_FUNCTION_LINES} lines: {unexpected}"
    # An allowed entry that is short now (or gone) must leave the list, so it cannot hide a
    # function that grows back.
    stale = ALLOWED_LONG_FUNCTIONS - set(long)
    assert not stale, f"no longer over the limit, remove from ALLOWED_LONG_FUNCTIONS: {stale}"


def test_no_module_is_longer_than_the_limit() -> None:
    long = {
        p.relative_to(ROOT).as_posix(): n
        for p in _modules()
        if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES
    }
    assert not long, f"modules over {MAX_MODULE_LINES} lines: {long}"


def test_the_measure_sees_a_long_function_and_exempts_a_kernel(tmp_path: Path) -> None:
    body = "".join(f"    x{i} = {i}\n" for i in range(MAX_FUNCTION_LINES))
    src = tmp_path / "m.py"
    src.write_text(
        "import numba\n\n\ndef long():\n" + body + "\n\n@numba.njit(cache=True)\n"
        "def kernel():\n" + body + "\n\ndef short():\n    return 1\n"
    )
    lengths = function_lengths(src)
    assert lengths == {"long": MAX_FUNCTION_LINES + 1, "short": 2}
