"""meshmark's benchmark harness. The public API (``bench.api``; README, "Python API"):

- ``run_sweep(config, out=None, jobs=None, progress=False, **options) -> pandas.DataFrame`` and
  ``run(...) -> SweepResult``: a sweep from a YAML path, a mapping or a ``SweepConfig``;
- ``write_report(results_csv, out, plots=True)``, ``read_results(results_csv)``: the report of
  any results CSV (Wang et al. 2010 tables, detection statistics, plots);
- ``write_attack_set(config, {model: path}, out)``, ``score(index_csv, detections_csv, out, payload)``:
  the offline protocol;
- ``check_method(method, params=None, models=None, plugins=()) -> Conformance``: a method's
  conformance verdict (``meshmark check``; ``bench.conformance``).

The package is in layers, one subpackage each (``docs/architecture.md``): ``bench.metrics``
(distortion between two meshes), ``bench.sweep`` (config, plan, cells, executors, store, the CSV),
``bench.report`` (tables, plots, statistics, leaderboard, renderings, the paper's figures), and at
the top the entry points ``bench.api``, ``bench.offline``, ``bench.paper`` and ``bench.cli``.

Names are imported on first use, so ``import bench`` (and the command line) stays fast; only
``watermark`` is imported at once, so that numpy comes with its AVX-512 loops off
(``watermark.portable_floats``: the same floats on every x86-64 machine).
"""
from __future__ import annotations

import watermark  # noqa: F401 (first, before anything imports numpy)

_API = {
    "run_sweep": "api", "run": "api", "SweepResult": "api",
    "write_report": "report.run_report", "read_results": "sweep.results",
    "load_config": "sweep.config", "load_sweep_config": "sweep.config",
    "write_attack_set": "offline", "score": "offline", "check_method": "conformance",
}

__all__ = sorted(_API)


def __getattr__(name: str):
    if name in _API:
        import importlib

        return getattr(importlib.import_module(f"{__name__}.{_API[name]}"), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
