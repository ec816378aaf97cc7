"""Issues 12 and 26: one-way layering, checked by import-linter's contracts in ``pyproject.toml``.

watermark <- attacks <- bench.metrics <- bench.sweep <- bench.report <- bench.api, bench.offline <-
bench.paper <- bench.cli, and inside ``bench.sweep`` and ``bench.report`` their own order: a module
imports only what lies below it (function-local imports included), so nothing imports the command
line, which calls the same API a notebook does. No two modules import each other, directly or
through others, and no module grows past the size at which the style guide splits it.
"""
from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _lint_imports() -> str | None:
    exe = Path(sys.executable).parent / "lint-imports"
    return str(exe) if exe.exists() else shutil.which("lint-imports")


def test_import_linter_layers_contract_is_kept():
    exe = _lint_imports()
    if exe is None:
        pytest.skip("import-linter is not installed (it is in the test extras: pip install -e '.[test]')")
    done = subprocess.run([exe, "--config", str(ROOT / "pyproject.toml")], cwd=ROOT, capture_output=True, text=True)
    assert done.returncode == 0, done.stdout[-3000:] + done.stderr[-2000:]
    assert "3 kept, 0 broken" in done.stdout


@pytest.mark.slow
def test_no_module_imports_the_cli():
    """Independently of import-linter: read every import (top-level or in a function) of the packages."""
    offenders = []
    for pkg in ("watermark", "attacks", "bench"):
        for path in (ROOT / pkg).rglob("*.py"):
            if path.name in ("cli.py", "__main__.py") and pkg == "bench":
                continue
            tree = ast.parse(path.read_text(), filename=str(path))
            for node in ast.walk(tree):
                names = []
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom):
                    base = node.module or ""
                    if node.level:  # relative: resolve against the module's package
                        parts = path.relative_to(ROOT).with_suffix("").parts[:-node.level]
                        base = ".".join(parts + ((node.module,) if node.module else ()))
                    names = [base] + [f"{base}.{a.name}" for a in node.names]
                if any(n == "bench.cli" or n.startswith("bench.cli.") for n in names):
                    offenders.append(f"{path.relative_to(ROOT)}:{node.lineno}")
    assert not offenders, offenders


def _import_graph():
    grimp = pytest.importorskip("grimp", reason="grimp comes with import-linter (the test extras)")
    return grimp.build_graph("watermark", "attacks", "bench", include_external_packages=False)


def test_no_import_cycle_between_modules():
    """Every direct import a -> b: b does not reach a again (through any chain of imports)."""
    graph = _import_graph()
    cycles = []
    for a in sorted(graph.modules):
        for b in sorted(graph.find_modules_directly_imported_by(a)):
            chain = graph.find_shortest_chain(importer=b, imported=a)
            if chain:
                cycles.append(" -> ".join((a,) + tuple(chain)))
    assert not cycles, cycles


#: The style guide splits a module that passes about 500 lines into its concepts.
MAX_MODULE_LINES = 550


def test_no_module_past_the_split_size():
    long = {str(p.relative_to(ROOT)): n for pkg in ("watermark", "attacks", "bench")
            for p in (ROOT / pkg).rglob("*.py") if (n := len(p.read_text().splitlines())) > MAX_MODULE_LINES}
    assert not long, long


def _diagram_edges() -> set[tuple[str, str]]:
    """The arrows of the Mermaid picture in docs/architecture.md, as (importer, imported) names."""
    import re

    text = (ROOT / "docs" / "architecture.md").read_text()
    block = text.split("```mermaid", 1)[1].split("```", 1)[0]
    labels = dict(re.findall(r"(\w+)\[([\w.]+)\]", block))
    name = lambda tok: labels.get(re.sub(r"\[.*\]", "", tok.strip()), re.sub(r"\[.*\]", "", tok.strip()))
    edges = set()
    for line in block.splitlines():
        if "-->" in line:
            left, right = line.split("-->")
            edges |= {(name(left), name(r)) for r in right.split("&")}
    return edges


def test_architecture_picture_is_the_import_graph():
    graph = _import_graph()
    nodes = ["bench.__main__", "bench.cli", "bench.paper", "bench.api", "bench.offline", "bench.conformance", "bench.report",
             "bench.sweep", "bench.metrics", "attacks", "watermark"]

    def node(module):
        return next((n for n in nodes if module == n or module.startswith(n + ".")), module)

    real = {(node(a), node(b)) for a in graph.modules for b in graph.find_modules_directly_imported_by(a)}
    real = {(a, b) for a, b in real if a != b}
    assert _diagram_edges() == real
