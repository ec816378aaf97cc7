"""Issue 12: one-way layering, checked by import-linter's layers contract in ``pyproject.toml``.

watermark <- attacks <- bench.metrics <- config, results <- runner <- executors <- sweep <- report
<- offline <- api <- paper <- cli: a module imports only what lies below it (function-local imports
included), so nothing imports the command line, which calls the same API a notebook does.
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
    assert "1 kept, 0 broken" in done.stdout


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
