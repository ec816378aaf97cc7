"""Native threads for the compiled closest-point queries (``watermark.aabb``, ``bench.metrics.closest_point``).

The kernels release the GIL, so a thread pool runs them on several cores. Each query's answer does
not depend on the others, so any split into ranges gives the same floats.
"""
from __future__ import annotations

import os

import numpy as np


def default_threads() -> int:
    """``IGL_NUM_THREADS`` (what libigl reads; set per worker by ``bench.sweep.executors``), else
    the cores this process may use."""
    value = os.environ.get("IGL_NUM_THREADS", "")
    if value.isdigit() and int(value) > 0:
        return int(value)
    try:
        return len(os.sched_getaffinity(0)) or 1
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def run_in_ranges(kernel, args: tuple, n: int, threads: int | None, serial_below: int) -> None:
    """``kernel(*args, i0, i1)`` over [0, n): at once below ``serial_below`` items or on one
    thread, else in ``4 x threads`` consecutive ranges on a pool of ``threads`` (default
    :func:`default_threads`)."""
    threads = default_threads() if threads is None else threads
    if threads <= 1 or n < serial_below:
        kernel(*args, 0, n)
        return
    from concurrent.futures import ThreadPoolExecutor

    cuts = np.linspace(0, n, 4 * threads + 1).astype(np.int64)
    with ThreadPoolExecutor(threads) as pool:
        list(pool.map(lambda k: kernel(*args, cuts[k], cuts[k + 1]), range(len(cuts) - 1)))
