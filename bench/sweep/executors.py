"""Execution engines of the sweep (``docs/scaling.md``): a local process pool or Dask distributed.

The unit of work is a *task*: one group (one embedding) and the cells of it still to run. A task
runs whole in one worker (``run_group_task``: it loads and caches the model, embeds once, runs
its cells), except the last ``2 x workers`` tasks of a sweep run on several processes (with one):
an ``embed_task`` computes the embedding once (calibration included), then the cells run in
chunks that shrink towards the end (``guided_chunks``), each chunk a ``run_group_task`` given
that embedding (the watermarked mesh is sent once per chunk, never per cell; a worker keeps the
embeddings it was sent, ``_held``). Every finished cell is written to the cell store by the
worker, and with ``save_meshes`` the group's meshes and record.
Both engines call ``finished(task index, rows)`` (the task's rows in cell order) or
``failed(task index, message)`` in the parent for every task, in completion order, and
``progress(task index, rows)`` for each chunk of a split task as it comes back; the runner puts
rows back in plan order, so the CSV does not depend on the engine, the worker count or the split.

Native threads: a worker process gets ``threads_per_worker`` threads for the libraries that
start their own (libigl's distance queries, OpenMP/BLAS), ``cores // workers`` by default, so that
``--jobs N`` never runs more threads than the machine has cores (``limit_threads``).
"""
from __future__ import annotations

import math
import os
from pathlib import Path

from .config import cpu_cores
from .results import COLUMNS, safe_name, write_record
from .runner import Embedding, _one_line, embed_group, error_rows, run_cells

#: Environment variables read by the native libraries when they start their thread pools.
THREAD_VARIABLES = ("IGL_NUM_THREADS", "OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")
#: The last (this many x workers) tasks of a sweep are split into chunks of cells.
SPLIT_TASKS_PER_WORKER = 2


def threads_per_worker(workers: int, threads: int | None = None) -> int:
    """``threads`` if given, else the cores shared out among ``workers`` (at least 1)."""
    return int(threads) if threads else max(1, cpu_cores() // max(1, workers))


def limit_threads(n: int | None) -> None:
    """Cap the native thread pools of this process at ``n`` (None: leave them alone).

    Effective for the pools not yet started: libigl reads ``IGL_NUM_THREADS`` once, at its
    first parallel call in the process, so a worker calls this before any work."""
    if n:
        for name in THREAD_VARIABLES:
            os.environ[name] = str(int(n))


def guided_chunks(n_cells: int, workers: float) -> list[list[int]]:
    """Consecutive cell indices in chunks, largest first, each ``remaining / (2 * workers)`` cells
    (guided self-scheduling): workers take chunks as they free up, and the last chunks, single
    cells, even out the finish however unequal the cells' costs."""
    chunks, start = [], 0
    while start < n_cells:
        size = max(1, math.ceil((n_cells - start) / (2 * workers)))
        chunks.append(list(range(start, start + size)))
        start += size
    return chunks


def plan_chunks(n_cells: list[int], workers: int) -> list[list[list[int]] | None]:
    """Per task: None (run whole in one worker) or its chunks (``guided_chunks``).

    With one worker every task runs whole. Otherwise the last ``SPLIT_TASKS_PER_WORKER * workers``
    tasks are split (every task of a small sweep), each as if ``max(1, workers / split tasks)``
    workers shared it: the tasks before them keep every worker busy until the split ones fill
    the end, and at most that many embeddings wait in the parent at a time."""
    out: list[list[list[int]] | None] = [None] * len(n_cells)
    if workers <= 1:
        return out
    split = [t for t in range(len(n_cells)) if n_cells[t] > 1][-SPLIT_TASKS_PER_WORKER * workers:]
    share = max(1.0, workers / max(1, len(split)))
    for t in split:
        out[t] = guided_chunks(n_cells[t], share)
    return out


def group_mesh_dir(mesh_dir: str, group) -> Path:
    """``OUT/meshes/<model>-<label>-<hash>``: the hash is the group's own (the cell keys' common part)."""
    from .store import group_hash

    tag = group_hash({"model": group.model, "method": group.method, "params": group.method_params,
                      "calibrate": group.calibrate, "key": int(group.key)})[:12]
    name = Path(group.model.split(":")[-1]).stem
    return Path(mesh_dir) / f"{safe_name(name)}-{safe_name(group.method_label)}-{tag}"


def _save_embedding(gdir: Path, embedding: Embedding) -> None:
    from watermark.mesh import save_mesh

    save_mesh(embedding.watermarked, gdir / "watermarked.ply")
    write_record(gdir / "record.json", embedding.record)  # holds the key: owner-only


def embed_task(group, embed_metrics, mesh_dir=None, threads=None) -> Embedding:
    """The group's embedding (saved with ``save_meshes``): a split task's first part, and the
    start of a whole one."""
    limit_threads(threads)
    embedding = embed_group(group, embed_metrics)
    if mesh_dir and embedding.watermarked is not None:
        _save_embedding(group_mesh_dir(mesh_dir, group), embedding)
    return embedding


def run_group_task(group, cells, keys, embed_metrics, attack_metrics, store_root=None, mesh_dir=None,
                   threads=None, embedding: Embedding | None = None) -> list[dict]:
    """Run ``cells`` of ``group`` (embedding first unless ``embedding`` is given); store each
    finished cell under its key in ``keys`` in ``store_root``."""
    from watermark.mesh import save_mesh

    from .store import CellStore

    limit_threads(threads)
    store = CellStore(store_root, COLUMNS) if store_root and keys else None
    gdir = group_mesh_dir(mesh_dir, group) if mesh_dir else None
    out_root = Path(store_root).parent if store_root else None

    def on_cell(index, cell, rows, attacked):
        meshes = None
        if gdir is not None and attacked is not None:
            path = save_mesh(attacked, gdir / f"{safe_name(cell.attack)}-t{cell.trial}-{keys[index][:12] if keys else index}.ply")
            meshes = [str(path.relative_to(out_root)) if out_root else str(path),
                      str((gdir / "watermarked.ply").relative_to(out_root)) if out_root else str(gdir)]
        if store is not None:
            try:
                store.put(keys[index], rows, meshes)
            except OSError:  # a worker that cannot reach the output folder: the parent stores the rows
                pass

    embedding = embed_task(group, embed_metrics, mesh_dir) if embedding is None else _held(group, embedding)
    return run_cells(group, cells, embedding, attack_metrics,
                     on_cell=on_cell if (store is not None or gdir is not None) else None)


_HELD: dict[str, Embedding] = {}  # in a worker: the embeddings of the last groups it ran chunks of
HELD_GROUPS = 4


def _held(group, embedding: Embedding) -> Embedding:
    """The embedding this worker already holds for ``group`` when it is the same (its caches, the
    reference samples and AABB tree of the metric, stay warm from chunk to chunk), else
    ``embedding``, now held."""
    import dataclasses

    import numpy as np

    from .config import stable_json

    key = stable_json(dataclasses.asdict(group))
    held = _HELD.get(key)
    if held is embedding:
        return held
    if (held is not None and held.watermarked is not None and embedding.watermarked is not None
            and held.base_row == embedding.base_row
            and np.array_equal(held.watermarked.vertices, embedding.watermarked.vertices)
            and np.array_equal(held.watermarked.faces, embedding.watermarked.faces)):
        return held
    _HELD.pop(key, None)
    while len(_HELD) >= HELD_GROUPS:
        _HELD.pop(next(iter(_HELD)))
    _HELD[key] = embedding
    return embedding


BROKEN = "worker: BrokenProcessPool: the worker process died while running this group"


class _Driver:
    """Submits the tasks (whole, or embedding then chunks) and reports each task once, complete.

    ``submit(fn, *args)`` returns a future with ``result()``; ``wait_any(futures)`` returns the
    finished ones. ``broken`` is the exception type meaning "the pool died" (local pool only):
    the tasks it hits are returned by ``run`` instead of reported."""

    def __init__(self, tasks, workers, threads, finished, failed, broken=(), chain=False, progress=None):
        self.tasks, self.threads, self.finished, self.failed = tasks, threads, finished, failed
        self.progress = progress  # progress(task index, rows) after each chunk
        self.broken_type = broken
        self.chain = chain  # the engine takes a future as an argument (Dask): chunks wait there
        self.chunks = plan_chunks([len(t[1]) for t in tasks], workers)

    def run(self, indices, submit, wait_any) -> list[int]:
        pending, chunks, dead, broken = {}, {}, set(), []  # chunks: task -> {chunk: rows or None}
        for t in indices:
            args = self.tasks[t]
            if self.chunks[t] is None:
                pending[submit(run_group_task, *args[:7], self.threads)] = (t, None)
            else:
                group, embed_metrics = args[0], args[3]
                embedding = submit(embed_task, group, embed_metrics, args[6], self.threads)
                if self.chain:  # the chunks get the future: the worker holding it shares one embedding
                    self._submit_chunks(t, embedding, submit, pending, chunks)
                else:
                    pending[embedding] = (t, "embed")
        while pending:
            for fut in wait_any(list(pending)):
                t, part = pending.pop(fut)
                if t in dead:
                    continue
                try:
                    value = fut.result()
                except self.broken_type:
                    dead.add(t)
                    broken.append(t)
                    continue
                except Exception as exc:  # cannot happen in the tasks (they catch), but never lose the rows
                    dead.add(t)
                    self.failed(t, f"worker: {_one_line(exc)}")
                    continue
                if part is None:
                    self.finished(t, value)
                elif part == "embed":
                    self._submit_chunks(t, value, submit, pending, chunks)
                else:
                    done = chunks[t]
                    done[part] = value
                    if self.progress is not None:
                        self.progress(t, len(value))
                    if all(rows is not None for rows in done.values()):
                        self.finished(t, self._assemble(t, done))
        return sorted(broken)

    def _submit_chunks(self, t, embedding: Embedding, submit, pending, chunks) -> None:
        group, cells, keys, embed_metrics, attack_metrics, store_root, mesh_dir = self.tasks[t][:7]
        if isinstance(embedding, Embedding) and embedding.watermarked is None:  # the group fails: no worker needed
            self.finished(t, error_rows(group, cells, embedding.error, embedding.base_row))
            return
        chunks[t] = {j: None for j in range(len(self.chunks[t]))}
        for j, idx in enumerate(self.chunks[t]):
            fut = submit(run_group_task, group, [cells[i] for i in idx], [keys[i] for i in idx] if keys else None,
                         embed_metrics, attack_metrics, store_root, mesh_dir, self.threads, embedding)
            pending[fut] = (t, j)

    def _assemble(self, t, done: dict) -> list[dict]:
        group, cells = self.tasks[t][:2]
        n = len(group.row_specs())
        per_cell = [None] * len(cells)
        for j, idx in enumerate(self.chunks[t]):
            for pos, i in enumerate(idx):
                per_cell[i] = done[j][pos * n:(pos + 1) * n]
        return [row for rows in per_cell for row in rows]


def run_local(tasks: list[tuple], workers: int, finished, failed, threads: int | None = None,
              progress=None) -> None:
    """A ProcessPoolExecutor of ``workers`` processes with ``threads`` native threads each
    (default: the cores shared out); the tasks of a pool broken by a dying worker each run
    again whole and alone, so only a group that kills its own worker again ends as 'worker:'
    error rows."""
    from concurrent.futures.process import BrokenProcessPool

    threads = threads_per_worker(workers, threads)
    driver = _Driver(tasks, workers, threads, finished, failed, broken=BrokenProcessPool, progress=progress)
    broken = _run_pool(driver, list(range(len(tasks))), workers)
    alone = _Driver(tasks, 1, threads, finished, failed, broken=BrokenProcessPool)
    for t in broken:
        if _run_pool(alone, [t], 1):
            failed(t, BROKEN)


def _init_worker(threads: int | None) -> None:
    """A pool worker: its native thread cap, Ctrl-C left to the parent (which stops the workers
    itself: no traceback from every worker, no orphan), SIGTERM ending it at once."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)  # a forked worker must not inherit the CLI's handler
    limit_threads(threads)


def _run_pool(driver: _Driver, indices: list[int], workers: int) -> list[int]:
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    pool = ProcessPoolExecutor(max_workers=workers, initializer=_init_worker, initargs=(driver.threads,))
    try:
        return driver.run(indices, pool.submit, lambda fs: wait(fs, return_when=FIRST_COMPLETED).done)
    except BaseException:  # interrupted (SIGINT/SIGTERM) or failed: stop the workers now, not after their tasks
        stop_workers(pool)
        raise
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def stop_workers(pool) -> None:
    """Terminate a ProcessPoolExecutor's worker processes and reap them (Python 3.11 has no public
    call for it: ``_processes`` is the pool's own table of its workers)."""
    procs = list(getattr(pool, "_processes", {}).values())
    for proc in procs:
        if proc.is_alive():
            proc.terminate()
    for proc in procs:
        proc.join(timeout=5)
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=5)


def dask_worker_environ(threads: int) -> dict:
    """Dask config for the environment of LocalCluster workers: the thread cap from their start,
    and glibc's own malloc trimming. Dask's default ``MALLOC_TRIM_THRESHOLD_`` = 64 KiB also fixes
    glibc's mmap threshold, so every large numpy temporary is mapped and unmapped again: 3-4 % of a
    sweep's time here (``docs/performance.md``); None unsets it."""
    key = "distributed.nanny.pre-spawn-environ"
    environ = {f"{key}.{name}": str(int(threads)) for name in THREAD_VARIABLES}
    environ[f"{key}.MALLOC_TRIM_THRESHOLD_"] = None
    return environ


def run_dask(tasks: list[tuple], jobs: int, scheduler: str | None, finished, failed, threads: int | None = None,
             progress=None, info: dict | None = None) -> None:
    """The tasks on the cluster at ``scheduler`` (tcp://HOST:PORT), or on a LocalCluster of
    ``jobs`` single-threaded worker processes when there is none. ``threads``: native threads per
    task (default: the cores shared out on a LocalCluster; unlimited on a remote cluster, whose
    machines are not known here). ``info`` (a dict) receives what ran: the scheduler's address,
    the task slots (workers) and the threads."""
    try:
        from distributed import Client, LocalCluster, wait
    except ImportError:
        from watermark.errors import MeshmarkError

        raise MeshmarkError("executor dask needs the 'distributed' package: pip install 'dask[distributed]'") from None
    cluster = None
    if scheduler:
        client = Client(scheduler, timeout="30s")
        # task slots: the workers' threads (a worker started with --nthreads 4 runs 4 tasks at once)
        slots = sum(client.nthreads().values())
        workers = max(1, slots or jobs)
    else:
        import dask

        workers = max(1, min(jobs, sum(len(t[1]) for t in tasks)))
        threads = threads_per_worker(workers, threads)
        with dask.config.set(dask_worker_environ(threads)):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                                   host="127.0.0.1", dashboard_address=":0")  # any free port
        client = Client(cluster)
    if info is not None:
        info.update(executor="dask", scheduler=scheduler, workers=workers, threads=threads,
                    cluster="remote" if scheduler else "LocalCluster")
    try:
        n = iter(range(10 ** 9))

        def submit(fn, *args):
            return client.submit(fn, *args, pure=False, key=f"meshmark-{fn.__name__}-{next(n)}")

        _Driver(tasks, workers, threads, finished, failed, chain=True, progress=progress).run(
            list(range(len(tasks))), submit, lambda fs: wait(fs, return_when="FIRST_COMPLETED").done)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
