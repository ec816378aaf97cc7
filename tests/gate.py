"""Waiting for events, never for durations (issue 34): ``wait_for``, ``take_ticket``, and the
test-only attack ``test_gate`` that holds a run at a known point.

Imported by the tests for ``wait_for`` and ``take_ticket`` (no side effect). Named as a config's
plugin file (``plugins: [tests/gate.py]``), it also registers ``test_gate``:

``test_gate`` returns the mesh unchanged (so its rows are those of the ``none`` attack), after
taking a numbered ticket in the folder named by the environment variable ``MESHMARK_TEST_GATE``.
Ticket numbers are unique across the run's processes (a file created with ``O_EXCL`` each).
The first ``pass_first`` tickets pass; every later one writes ``held-NNNNNN`` beside its ticket
and waits until a file named ``open`` appears in that folder. A test that must interrupt a run
while cells are running therefore waits for a ``held-*`` file (an event), sends its signal, then
creates ``open`` before it resumes the run; it never depends on how fast the cells are.

``delay`` makes every passing cell take that long (a slow sweep, to show that the tests that use the
gate hold with slow cells as with instant ones); it simulates work, no test waits for it.
Without the environment variable the gate is open: a run that uses it outside such a test
behaves as with ``none``.
"""
from __future__ import annotations

import os
import time
from pathlib import Path

from attacks.registry import ATTACKS, attack
from watermark.params import Param

ENV = "MESHMARK_TEST_GATE"
#: a held cell gives up (an error row, not a hung suite) after this long without ``open``
PATIENCE_S = 600.0


def take_ticket(folder: Path) -> int:
    """The next free ticket number in ``folder`` (atomic across processes: ``O_CREAT | O_EXCL``)."""
    n = 0
    while True:
        try:
            os.close(os.open(folder / f"ticket-{n:06d}", os.O_CREAT | os.O_EXCL | os.O_WRONLY))
            return n
        except FileExistsError:
            n += 1



def wait_for(condition, what: str, timeout: float = 300.0, proc=None) -> None:
    """Return once ``condition()`` holds (a file appeared, a process ended): an event, polled.
    After a generous ``timeout`` raise ``TimeoutError`` naming ``what`` (a failed test or an error
    row, never a hung suite); with ``proc`` (a Popen), raise at once if that process ended first."""
    give_up = time.monotonic() + timeout
    while not condition():
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"{what}: the process ended first (exit {proc.returncode}): {proc.communicate()}")
        if time.monotonic() > give_up:
            raise TimeoutError(f"{what}: not within {timeout:g} s")
        time.sleep(0.01)


def wait_at_gate(folder: Path, n: int) -> None:
    """Say that ticket ``n`` is held, then wait until the gate opens; give up when this process is
    orphaned (the run that started it was killed: a failed test must not leave it waiting) or
    after ``PATIENCE_S``."""
    (folder / f"held-{n:06d}").touch()
    parent = os.getppid()
    wait_for(lambda: (folder / "open").exists() or os.getppid() != parent, f"test_gate: {folder}/open", PATIENCE_S)


def _gate(mesh, rng, pass_first: int, delay: float):
    folder = os.environ.get(ENV)
    if folder:
        folder = Path(folder)
        n = take_ticket(folder)
        if n >= pass_first and not (folder / "open").exists():
            wait_at_gate(folder, n)
    if delay:
        time.sleep(delay)
    return mesh


if __name__.startswith("meshmark_plugin_") and "test_gate" not in ATTACKS:  # loaded as a plugin file
    attack("test_gate", family="test", random=True, params=(
        Param("pass_first", "int", 0, "tickets that pass before the gate holds the cells", low=0),
        Param("delay", "float", 0.0, "seconds every passing cell takes (a slow sweep)", low=0),
    ))(_gate)
