"""numpy without its AVX-512 loops, so that every x86-64 machine gives the same floats
(``watermark.portable_floats``). Each case runs in a fresh interpreter: numpy reads the setting
once, at its import."""
from __future__ import annotations

import json
import os
import platform
import subprocess
import sys

import pytest

pytestmark = pytest.mark.skipif(platform.machine().lower() not in ("x86_64", "amd64"),
                                reason="the AVX-512 loops are numpy's on x86-64 only")

# numpy's float64 loops against the C library's (math), argument by argument
PROBE = """
import json, math, os, sys, warnings
warnings.simplefilter("always")
caught = []
warnings.showwarning = lambda message, *a, **k: caught.append(str(message))
if sys.argv[1] == "numpy-first":
    import numpy
import watermark
import numpy as np
from watermark.portable_floats import avx512_loops_on
x = np.linspace(0.1, 3.0, 20001)
same = {name: bool((f(x) == np.array([g(v) for v in x])).all()) for name, f, g in (
    ("exp", np.exp, math.exp), ("log", np.log, math.log), ("arccos", lambda a: np.arccos(a / 3), lambda a: math.acos(a / 3)),
    ("power", lambda a: a ** 3, lambda a: a ** 3), ("arctan2", lambda a: np.arctan2(a, 1.3), lambda a: math.atan2(a, 1.3)))}
print(json.dumps({"env": os.environ.get("NPY_DISABLE_CPU_FEATURES"), "on": avx512_loops_on(), "same": same,
                  "warnings": [w for w in caught if "AVX-512" in w]}))
"""


def _probe(mode: str, **env) -> dict:
    environ = {k: v for k, v in os.environ.items() if k != "NPY_DISABLE_CPU_FEATURES"}
    environ.update(env)
    done = subprocess.run([sys.executable, "-c", PROBE, mode], env=environ, capture_output=True, text=True, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_importing_watermark_first_gives_the_c_librarys_floats():
    out = _probe("watermark-first")
    assert out["env"] and not out["on"]
    assert all(out["same"].values()), out["same"]
    assert out["warnings"] == []


def test_numpy_imported_first_warns_exactly_when_its_avx512_loops_are_on():
    out = _probe("numpy-first")
    assert out["env"] is None  # too late to set it
    assert bool(out["warnings"]) == out["on"]
    if not out["on"]:  # a machine without AVX-512: numpy calls the C library anyway
        assert all(out["same"].values())


def test_the_users_own_setting_is_kept():
    out = _probe("watermark-first", NPY_DISABLE_CPU_FEATURES="")
    assert out["env"] == "" and out["warnings"] == []


def test_a_compared_revision_runs_with_the_same_setting():
    sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "benchmarks"))
    try:
        import revision
    finally:
        sys.path.pop(0)
    from watermark.portable_floats import portable_setting

    env = revision.env_with("/nowhere")
    assert env["PYTHONPATH"].startswith("/nowhere")
    for key, value in portable_setting().items():
        assert env[key] == os.environ.get(key, value)
