"""The public Python API: what ``meshmark run``, ``meshmark paper`` and a notebook all call.

>>> import bench
>>> df = bench.run_sweep("configs/quick.yaml", out="results/quick", jobs=2)   # doctest: +SKIP
>>> df[df.hypothesis == "h1"].groupby(["method_label", "attack"]).rho.mean()  # doctest: +SKIP

:func:`run` is the one sweep driver: it loads and validates the config (its ``plugins:``
first), lays out the plan, runs the cheap conformance checks of every method that is not built-in
(``bench.conformance.preflight``: a fail stops it before any cell), runs it through the cell store (``bench.sweep.driver``), writes
``results.csv``, the report (``bench.report.run_report``) and ``manifest.json``, and returns a
:class:`SweepResult`. :func:`run_sweep` is the same returning the CSV as a ``pandas.DataFrame``.
A config is a YAML path, a mapping (paths in it relative to the current folder) or a validated
:class:`~bench.sweep.config.SweepConfig`.
"""
from __future__ import annotations

import hashlib
import io
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from watermark.errors import ConfigError, MeshmarkError

from .conformance import check_method, preflight
from .sweep.config import SweepConfig, load_sweep_config
from .sweep.declared import plan_settings
from .report.run_report import write_report
from .sweep.results import atomic_write, git_revision, read_results, rows_to_csv, write_manifest
from .sweep.runner import Plan, make_plan
from .sweep.store import OutputLock, package_version
from .sweep.driver import Interrupted, check_output_dir, execute

__all__ = ["SweepResult", "check_method", "load_sweep_config", "run", "run_sweep", "read_results", "write_report"]


@dataclass
class SweepResult:
    """What :func:`run` did: the rows (plan order), the CSV text, and where things went."""

    config: SweepConfig
    plan: Plan
    rows: list[dict]
    csv_text: str
    out: Path
    elapsed_s: float
    stats: dict = field(default_factory=dict)  # reused_cells, run_cells, embeddings
    files: list[Path] = field(default_factory=list)  # results.csv, the report's files, manifest.json
    unchanged: bool = False  # a resumed run that ran nothing found its CSV and report current

    @property
    def n_errors(self) -> int:
        return sum(r.get("status") != "ok" for r in self.rows)

    def frame(self):
        """The CSV as a DataFrame (the same types as reading ``results.csv`` back)."""
        import pandas as pd

        return pd.read_csv(io.StringIO(self.csv_text), keep_default_na=True)


def run(config: str | Path | dict | SweepConfig, out: str | Path | None = None, jobs: int | None = None,
        progress: bool = False, fresh: bool = False, executor: str | None = None, scheduler: str | None = None,
        threads: int | None = None, log: Callable[[str], Any] | None = None,
        config_path: str | Path | None = None, models_dir: str | Path | None = None) -> SweepResult:
    """Run a sweep and write its results (module docstring).

    ``out``: the output folder (default: the config's ``output``, relative to the current folder);
    its cell store makes a rerun skip the finished cells unless ``fresh``. ``jobs``, ``threads``,
    ``executor`` (``local`` | ``dask``), ``scheduler`` (``tcp://HOST:PORT``): as ``meshmark run``.
    ``log(line)`` receives the plan line before the work starts. ``models_dir``: the folder the
    config's model paths are relative to (default: the config's own folder).
    """
    cfg, text, cfg_path = load_sweep_config(config, config_path)
    plan = make_plan(cfg, cfg_path if models_dir is None else Path(models_dir) / cfg_path.name)
    preflight(plan, log)  # the cheap conformance checks of every plugin method (none for the built-ins)
    out_dir = Path(out if out is not None else cfg.output)
    try:
        check_output_dir(out_dir)
    except MeshmarkError as exc:
        if out is not None:
            raise
        raise ConfigError(f"{cfg_path}: output: {exc}") from None
    jobs = jobs or cfg.workers
    with OutputLock(out_dir) as lock:  # one run per output folder
        if log is not None:
            if lock.took_over:
                log(f"{out_dir}: took over the lock of a run that ended without releasing it ({lock.took_over})")
            log(f"{cfg.name}: {len(plan.groups)} embeddings, {plan.n_cells} cells, {jobs} job(s) -> {out_dir}")
        try:
            return _run_locked(cfg, text, cfg_path, plan, out_dir, jobs, progress, fresh, executor, scheduler, threads)
        except KeyboardInterrupt as exc:  # SIGINT, or SIGTERM turned into Interrupted by the command line
            raise Interrupted(getattr(exc, "signum", 2), out_dir) from None


def _run_locked(cfg, text, cfg_path, plan, out_dir, jobs, progress, fresh, executor, scheduler, threads):
    t0 = time.perf_counter()
    stats: dict = {}
    rows = execute(plan, cfg, jobs, progress=progress, out=out_dir, fresh=fresh, executor=executor,
                   scheduler=scheduler, threads=threads, stats=stats)
    elapsed = time.perf_counter() - t0
    csv_text = rows_to_csv(rows)
    settings = plan_settings(plan)  # what each setting declares (the report and leaderboard read it)
    report_key = {"results_sha256": hashlib.sha256(csv_text.encode()).hexdigest(), "plots": cfg.plots,
                  "version": package_version(), "git_revision": git_revision(),
                  "settings_sha256": hashlib.sha256(json.dumps(settings, sort_keys=True).encode()).hexdigest()}
    current = _current_report(out_dir, report_key) if stats.get("run_cells") == 0 else None
    result = SweepResult(cfg, plan, rows, csv_text, out_dir, elapsed, stats, unchanged=current is not None)
    csv_path = out_dir / "results.csv"
    if current is None:  # a resumed run that ran nothing and finds its CSV and report in place skips both
        atomic_write(csv_path, csv_text)
        written = write_report(csv_path, out_dir, plots=cfg.plots, settings=settings)
        report = dict(report_key, files=sorted(str(p.relative_to(out_dir)) for p in written))
    else:
        report = current
        written = [out_dir / f for f in current["files"]]
    summary = {"cells": len(rows), "errors": result.n_errors, "embeddings": len(plan.groups),
               "reused_cells": stats.get("reused_cells", 0)}
    ran = dict(stats.get("execution") or {})
    config = cfg.model_dump(mode="json")
    # what ran, not what the config asked for (a --scheduler or --executor given on the command line)
    config.update(executor="dask" if ran.get("executor") == "dask" else "local", scheduler=ran.get("scheduler"))
    write_manifest(out_dir / "manifest.json", config, text, cfg_path, plan.models, summary, report=report,
                   execution=dict(ran, jobs=jobs, run_cells=stats.get("run_cells", 0)), settings=settings)
    result.files = [csv_path, *written, out_dir / "manifest.json"]
    return result


def run_sweep(config: str | Path | dict | SweepConfig, out: str | Path | None = None, jobs: int | None = None,
              progress: bool = False, **options):
    """:func:`run`, returning the results CSV as a ``pandas.DataFrame`` (one row per cell and
    hypothesis; ``status`` says which cells failed)."""
    return run(config, out=out, jobs=jobs, progress=progress, **options).frame()


def _current_report(out: Path, key: dict) -> dict | None:
    """The manifest's ``report`` entry when ``out`` holds this very CSV and the report made from
    it (same CSV bytes, plots setting, meshmark version and git revision; every file present),
    else None."""
    try:
        report = json.loads((out / "manifest.json").read_text()).get("report")
        on_disk = hashlib.sha256((out / "results.csv").read_bytes()).hexdigest()
    except (OSError, ValueError, AttributeError):  # no manifest or CSV, not JSON, not an object
        return None
    if not isinstance(report, dict) or any(report.get(k) != v for k, v in key.items()):
        return None
    files = report.get("files")
    if on_disk != key["results_sha256"] or not isinstance(files, list):
        return None
    return report if all((out / f).is_file() for f in files) else None
