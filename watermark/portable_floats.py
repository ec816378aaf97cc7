"""The same floats on every x86-64 machine: numpy's AVX-512 loops switched off.

On a CPU with AVX-512, numpy dispatches float64 ``exp``, ``log``, ``power``, ``arccos``,
``arctan2`` and others to AVX-512 loops whose results differ from the C library's in the last
bit for 0.2-9 % of arguments (numpy 2.4 on an AMD EPYC: exp 9,017, arccos 18,655, ``x ** 3``
10,591 of 200,001 arguments in [0.1, 3]). Elsewhere numpy calls the C library, and numba's compiled
kernels always do. Without this, a watermarked mesh, an MSDM value, a detection score, every
number of a sweep, would depend on whether the machine has AVX-512. The MEPP v1 reference pairs of
``tests/test_msdm.py``, made on a machine without it, would not be reproduced either.

``disable_avx512_loops()`` sets ``NPY_DISABLE_CPU_FEATURES`` to numpy's AVX-512 dispatch targets
when numpy is not imported yet and the variable is not set (the user's own setting wins). numpy
reads it once, at import, and child processes inherit it. ``watermark``'s ``__init__`` calls it
first; ``attacks`` and ``bench`` import ``watermark`` before anything else. Then every
numpy loop is the one a machine without AVX-512 runs (the other SIMD loops give the same floats).
When numpy was imported before and its AVX-512 loops are on, a warning says so once.
Other architectures are left alone.
"""
from __future__ import annotations

import os
import platform
import sys
import warnings

ENV = "NPY_DISABLE_CPU_FEATURES"
#: numpy 2.4 groups its x86 dispatch targets (X86_V3, X86_V4, ...); before, one name per feature
TARGETS_SINCE_2_4 = "X86_V4 AVX512_ICL AVX512_SPR"
TARGETS_BEFORE_2_4 = "AVX512F AVX512CD AVX512_KNL AVX512_KNM AVX512_SKX AVX512_CLX AVX512_CNL AVX512_ICL AVX512_SPR"


def _x86() -> bool:
    return platform.machine().lower() in ("x86_64", "amd64")


def _targets() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        major, minor = (int(p) for p in version("numpy").split(".")[:2])
    except (PackageNotFoundError, ValueError):
        return TARGETS_SINCE_2_4
    return TARGETS_SINCE_2_4 if (major, minor) >= (2, 4) else TARGETS_BEFORE_2_4


def avx512_loops_on() -> bool:
    """Whether the imported numpy dispatches to its AVX-512 loops (False before numpy is imported)."""
    np = sys.modules.get("numpy")
    if np is None:
        return False
    try:
        umath = np._core._multiarray_umath if hasattr(np, "_core") else np.core._multiarray_umath
        features = umath.__cpu_features__
    except AttributeError:
        return False
    return bool(features.get("X86_V4") or features.get("AVX512_SKX"))


def portable_setting() -> dict[str, str]:
    """The environment variable that keeps a process's numpy off its AVX-512 loops: for a child
    process started with another environment (``benchmarks/revision.py``); empty off x86-64."""
    return {ENV: _targets()} if _x86() else {}


def disable_avx512_loops() -> None:
    """Set ``NPY_DISABLE_CPU_FEATURES`` before numpy's import (see the module docstring); warn
    once when numpy was imported first with its AVX-512 loops on."""
    if not _x86() or ENV in os.environ:
        return
    if "numpy" not in sys.modules:
        os.environ.update(portable_setting())
    elif avx512_loops_on():
        warnings.warn(f"meshmark: numpy was imported before meshmark on a CPU with AVX-512, and its AVX-512 "
                      f"loops differ in the last bit from other machines' (exp, log, power, arccos): import "
                      f"watermark, attacks or bench first, or set {ENV}='{_targets()}'", RuntimeWarning, stacklevel=3)
