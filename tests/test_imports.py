"""No import cycles, and the layering holds: a module imports only from its own layer or below.

Layers, bottom up (see ARCHITECTURE.md): frames / errors / progress < core < io < sim <
campaign / runs / paths < report < stages < workflow / config < cli / archive / init_campaign.

The graph is read with ``ast`` (every ``import`` in the file, also those inside functions, which
run later but still make a loop); each module is also imported alone in a fresh interpreter, which
catches a loop that only bites in one import order.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "pipeline"

#: Top-level module or subpackage of ``pipeline`` -> layer (lower may not import higher).
LAYERS = {
    "": 0,  # pipeline/__init__.py: the conventions and __version__
    "frames": 0,
    "frames_kernel": 0,  # rot_nb's compiled loop, imported by frames on demand
    "jit": 0,  # numba without scipy.linalg
    "errors": 0,
    "progress": 0,
    "core": 1,
    "io": 2,
    "sim": 3,
    "campaign": 4,
    "runs": 4,
    "paths": 4,
    "input_checks": 4,
    "campaign_sim": 4,
    "field_log": 4,  # real-like logs from campaign_sim's in-memory runs
    "report": 5,
    "stages": 6,
    "workflow": 7,
    "config": 7,
    "coverage": 7,  # the ±'s Monte-Carlo check: field_log's logs through the stages' estimators
    "cli": 8,
    "archive": 8,
    "init_campaign": 8,
}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(PACKAGE.rglob("*.py")):
        parts = p.relative_to(ROOT).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


MODULES = _modules()


def _imports(path: Path) -> set[str]:
    """The ``pipeline`` modules a file imports (``from pipeline.x import y`` names ``x.y`` when
    ``y`` is a module)."""
    deps = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
        elif isinstance(node, ast.Import):
            names = [a.name for a in node.names]
        else:
            continue
        deps.update(n for n in names if n in MODULES)
    return deps


GRAPH = {m: _imports(p) - {m} for m, p in MODULES.items()}


def _layer(module: str) -> int:
    top = module.split(".")[1] if "." in module else ""
    assert top in LAYERS, f"{module}: give its layer in tests/test_imports.py LAYERS"
    return LAYERS[top]


def test_every_module_has_a_layer() -> None:
    for m in MODULES:
        _layer(m)


def test_layering() -> None:
    upward = [
        f"{m} (layer {_layer(m)}) imports {d} (layer {_layer(d)})"
        for m, deps in GRAPH.items()
        for d in sorted(deps)
        if _layer(d) > _layer(m)
    ]
    assert not upward, "\n".join(upward)


def test_no_import_cycle() -> None:
    state: dict[str, int] = {}  # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> None:
        state[m] = 1
        stack.append(m)
        for d in sorted(GRAPH[m]):
            if state.get(d) == 1:
                loop = [*stack[stack.index(d) :], d]
                pytest.fail("import cycle: " + " -> ".join(loop))
            if d not in state:
                visit(d)
        stack.pop()
        state[m] = 2

    for m in sorted(GRAPH):
        if m not in state:
            visit(m)


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_alone(module: str) -> None:
    res = subprocess.run(
        [sys.executable, "-c", f"import {module}"],
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        capture_output=True,
        text=True,
        check=False,
    )
    assert res.returncode == 0, res.stderr


@pytest.mark.parametrize("module", ["pipeline.campaign_sim", "pipeline.core.conditioning"])
def test_simulator_and_conditioning_do_without_scipy_signal(module):
    """scipy.signal costs a job 0.7-1.3 s to import (#28): the simulator's and the estimator's
    filters are pipeline.core.iir's, so neither imports it."""
    code = f"import sys, {module}; print('scipy.signal' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"
