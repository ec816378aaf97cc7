"""A git revision's code beside the working tree's, for the benchmarks' ``--compare REV``.

``checkout(rev)`` adds a detached worktree of ``rev`` in a temporary folder (``git worktree add
--detach``), yields its path and short commit, and removes it again; ``env_with(path)`` is the
environment of a child process that runs that code (``path`` first on ``PYTHONPATH``; the
installed dependencies are the current ones). ``run_child(script, args, path)`` runs ``script
--child JSON`` so and returns the JSON object its last output line holds.
"""
from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def checkout(rev: str):
    tmp = Path(tempfile.mkdtemp(prefix="meshmark-compare-"))
    tree = tmp / "rev"
    subprocess.run(["git", "-C", str(ROOT), "worktree", "add", "--detach", str(tree), rev], check=True,
                   capture_output=True, text=True)
    try:
        commit = subprocess.run(["git", "-C", str(tree), "rev-parse", "--short", "HEAD"], check=True,
                                capture_output=True, text=True).stdout.strip()
        yield tree, commit
    finally:
        subprocess.run(["git", "-C", str(ROOT), "worktree", "remove", "--force", str(tree)], check=False,
                       capture_output=True)
        shutil.rmtree(tmp, ignore_errors=True)


def env_with(path: str | Path | None, extra: dict | None = None) -> dict:
    """The child's environment. It keeps numpy off its AVX-512 loops (``watermark.portable_floats``)
    for every revision, also one from before that module, so that both run the same loops."""
    from watermark.portable_floats import portable_setting

    env = dict(portable_setting(), **os.environ)
    if path:
        env["PYTHONPATH"] = os.pathsep.join([str(path)] + [p for p in [env.get("PYTHONPATH")] if p])
    env.update(extra or {})
    return env


def run_child(script: str | Path, args: list[str], path: str | Path | None) -> dict:
    proc = subprocess.run([sys.executable, str(script), *args], env=env_with(path),
                          cwd=ROOT, capture_output=True, text=True)
    if proc.returncode != 0:
        sys.exit(f"{Path(script).name} {' '.join(args)} failed:\n{proc.stderr}")
    return json.loads(proc.stdout.strip().splitlines()[-1])
