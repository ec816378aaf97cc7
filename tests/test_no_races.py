"""Issue 34: no test waits for a duration to pass or compares wall-clock time.

A test that interrupts, kills or races a run holds it at a known point (``tests/gate.py``: the
``test_gate`` attack, ``take_ticket``) and waits for an event with ``gate.wait_for``, the one
place that polls a clock (for its generous timeout). This test reads every test module and fails
on a sleep or a clock read anywhere else, naming the file and line.
"""
from __future__ import annotations

import re
from pathlib import Path

TESTS = Path(__file__).resolve().parent
CLOCK = re.compile(r"\btime\.(sleep|time|monotonic|perf_counter)\s*\(|\bfrom time import\b|\bsleep\s+\d")
ALLOWED = {"gate.py"}  # wait_for (a generous timeout on an event) and test_gate's simulated slow cells


#: a line may say why it is no race: e.g. a tool that never answers, for a timeout to stop
EXEMPT = "# clock: ok ("


def clock_uses(text: str) -> list[int]:
    """Line numbers of ``text`` that sleep or read the clock (the shell's ``sleep N`` too), except
    those that say why they are no race (``EXEMPT``)."""
    return [i for i, line in enumerate(text.splitlines(), 1) if CLOCK.search(line) and EXEMPT not in line]


def test_the_pattern_finds_what_it_is_for():
    assert clock_uses("x = 1\n    time.sleep(0.5)\nt0 = time.monotonic()\n") == [2, 3]
    assert clock_uses("from time import sleep\n") == [1]
    assert clock_uses('{"extract": "sleep 5"}') == [1]
    assert clock_uses("wait_for(lambda: done, 'x')\nruntime = 3\n") == []
    assert clock_uses('{"extract": "sleep 600"},  # clock: ok (a tool that never answers)') == []


def test_no_test_sleeps_or_reads_the_clock_outside_the_gate():
    found = [f"{p.name}:{n}" for p in sorted(TESTS.glob("*.py")) if p.name not in ALLOWED
             for n in clock_uses(p.read_text()) if p.name != Path(__file__).name]
    assert not found, f"wait for an event with gate.wait_for instead: {found}"
