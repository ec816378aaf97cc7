"""The one sweep driver below the API: every group of a plan, on an engine, through the cell store.

``execute`` takes a :class:`~bench.sweep.runner.Plan` (``bench.sweep.runner.make_plan``), skips the cells
already in the output folder's cell store (``bench.sweep.store``), hands the rest to an engine
(``bench.sweep.executors``: this process, a local process pool, or Dask) and returns the rows in plan
order, whatever the engine, the worker count or the split. ``bench.api.run_sweep`` (and through it
``meshmark run`` and ``meshmark paper``) is the only caller outside the tests.
"""
from __future__ import annotations

import os
from pathlib import Path

from watermark.errors import MeshmarkError


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal (SIGINT: Ctrl-C, SIGTERM): its finished cells are stored, its
    workers stopped. ``out``: the output folder (where a rerun resumes)."""

    def __init__(self, signum: int = 2, out: Path | None = None):
        super().__init__(signum)
        self.signum, self.out = signum, out

from . import executors
from .config import SweepConfig
from .results import COLUMNS
from .runner import Plan, _model, error_rows
from .store import CellStore, cell_key, group_hash, group_key_parts, rows_ok


def execute(plan: Plan, cfg: SweepConfig, jobs: int, progress: bool = True, out: Path | str | None = None,
            fresh: bool = False, executor: str | None = None, scheduler: str | None = None,
            threads: int | None = None, stats: dict | None = None) -> list[dict]:
    """Run every group (in ``jobs`` processes) and return the rows in plan order.

    ``out``: the output folder; its cell store (``OUT/cells``, ``bench.sweep.store``) receives every
    cell as soon as it finishes, and the cells already there are not run again (unless
    ``fresh``). A group whose cells are all stored is not embedded at all. Rows read back from
    the store hold their CSV text. ``executor``: ``local`` (a process pool) or ``dask`` (one task
    per group; ``scheduler`` an address, or none for a LocalCluster of ``jobs`` workers);
    default the config's. ``threads``: native threads per worker process (default: the config's
    ``threads``, else the cores shared out among the workers; in this process, with ``jobs`` 1:
    unlimited). ``stats`` (a dict) receives ``reused_cells``, ``run_cells``, ``embeddings`` and
    ``execution`` (what ran: executor, scheduler address, workers, threads)
    (also left in ``execute.last_stats``). See ``docs/scaling.md``.
    """
    from tqdm import tqdm

    executor = executor or ("dask" if scheduler or cfg.scheduler else cfg.executor)
    scheduler = scheduler or cfg.scheduler
    threads = threads or cfg.threads
    store = CellStore(Path(out) / "cells", COLUMNS) if out is not None else None
    if store is not None:
        store.remove_stale_temporaries()
    mesh_dir = str(Path(out) / "meshes") if out is not None and cfg.save_meshes else None
    bar = tqdm(total=plan.n_rows, unit="row", disable=None if progress else True, desc=cfg.name)
    embed_metrics, attack_metrics = list(cfg.metrics), list(cfg.attack_metrics)
    per_group: list[list[list[dict] | None]] = []
    tasks = []  # (group index, indices of the cells to run), then the task's arguments
    for g in plan.groups:
        cells = plan.cells_by_model[g.model]
        done: list[list[dict] | None] = [None] * len(cells)
        keys = None
        if store is not None:
            sha = plan.models.get(g.model, {}).get("sha256") or _model(g.model_path).sha256
            ghash = group_hash(group_key_parts(g, sha, embed_metrics, attack_metrics, COLUMNS))
            keys = [cell_key(ghash, c) for c in cells]
            if not fresh:
                for i, k in enumerate(keys):
                    done[i] = store.get(k, need_meshes=mesh_dir is not None)
                    if done[i] is not None:
                        bar.update(len(done[i]))
        per_group.append(done)
        todo = [i for i, d in enumerate(done) if d is None]
        if todo:
            tasks.append((g.index, todo, (g, [cells[i] for i in todo], [keys[i] for i in todo] if keys else None,
                                          embed_metrics, attack_metrics,
                                          str(store.root) if store else None, mesh_dir)))
    by_index = {g.index: n for n, g in enumerate(plan.groups)}

    def finished(t: int, rows: list[dict]) -> None:
        gi, todo, args = tasks[t]
        g = args[0]
        n = len(g.row_specs())
        for j, i in enumerate(todo):
            cell_rows = rows[j * n:(j + 1) * n]
            per_group[by_index[gi]][i] = cell_rows
            # a worker that could not reach the output folder (a remote dask worker) wrote nothing
            if store is not None and (not store.exists(args[2][j])
                                      or (rows_ok(cell_rows) and store.get(args[2][j]) is None)):
                store.put(args[2][j], cell_rows)
        bar.update(len(rows) - counted.pop(t, 0))

    counted: dict[int, int] = {}  # rows of a split task already shown by the progress bar

    def progress(t: int, n_rows: int) -> None:  # a chunk of task t came back
        counted[t] = counted.get(t, 0) + n_rows
        bar.update(n_rows)

    def failed(t: int, message: str) -> None:
        g, cells = tasks[t][2][0], tasks[t][2][1]
        finished(t, error_rows(g, cells, message))

    n_reused = sum(d is not None for ds in per_group for d in ds)
    n_todo = sum(len(t[1]) for t in tasks)
    ran = {"executor": executor, "scheduler": scheduler, "workers": 0, "threads": threads}  # nothing ran
    if tasks:
        if executor == "dask":
            executors.run_dask([t[2] for t in tasks], jobs, scheduler, finished, failed, threads, progress, info=ran)
        elif jobs <= 1 or n_todo <= 1:  # in this process
            ran.update(executor="in-process", workers=1)
            executors.limit_threads(threads)
            for t, task in enumerate(tasks):
                finished(t, executors.run_group_task(*task[2]))
        else:
            workers = min(jobs, n_todo)
            ran.update(executor="local", workers=workers, threads=executors.threads_per_worker(workers, threads))
            executors.run_local([t[2] for t in tasks], workers, finished, failed, threads, progress)
    bar.close()
    execute.last_stats = {"reused_cells": n_reused, "run_cells": n_todo,
                          "embeddings": len(tasks), "execution": ran}
    if stats is not None:
        stats.update(execute.last_stats)
    return [row for ds in per_group for d in ds for row in d]


execute.last_stats = {}


def check_output_dir(out: Path) -> None:
    if out.exists() and not out.is_dir():
        raise MeshmarkError(f"{out}: output folder is a file")
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise MeshmarkError(f"{out}: cannot create output folder: {exc.strerror}") from None
    if not os.access(out, os.W_OK):
        raise MeshmarkError(f"{out}: output folder is not writable")
