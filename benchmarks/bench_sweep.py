"""Sweep throughput (cells per second) with 1 and N workers, Dask, a resumed run, and where the time goes.

    /work/venv/bin/python benchmarks/bench_sweep.py [CONFIG] [--jobs 1,2] [--threads 1|auto]
        [--dask] [--resume] [--repeat N] [--profile OUT.pstats] [--compare REV]

CONFIG defaults to configs/wang2010-quick.yaml. Every measurement runs in a fresh Python process
(nothing cached, native thread pools not started: each run loads its models and builds their
topology as ``meshmark run`` does) and times ``bench.sweep.runner.execute`` on the config's plan (no
CSV, tables or plots: the sweep itself); the figure kept is the best of ``--repeat``.

- ``--jobs 1,2``: worker processes. ``--threads`` native threads per worker (libigl's distance
  queries): ``1`` (default: a worker is one core, so that N workers can be compared with one) or
  ``auto`` (what ``meshmark run`` does: the cores shared out among the workers, so ``--jobs 1``
  uses every core for those queries). Cells per second = cells of the plan / wall time.
- ``--dask``: the same sweep on a Dask ``LocalCluster`` of the largest ``--jobs`` workers, cluster
  start-up included (``executor: dask`` without a scheduler), against the local pool: the two
  run in turns ``--repeat`` times and the best of each is compared.
- ``--compare REV`` (e.g. ``HEAD``): the same sweep with revision REV's code against the working
  tree's, in the same run: REV is checked out by ``git worktree add --detach`` into a temporary
  folder (removed again with ``git worktree remove``) and put first on ``PYTHONPATH`` of its child
  processes (the installed dependencies are the current ones). The two run in turns, the largest
  ``--jobs``, ``--repeat`` times each; prints both walls (best of each), the ratio, and whether the
  rows are identical apart from the timing columns (on the columns both revisions write).
- ``--resume``: ``meshmark run CONFIG --out TMP --quiet`` twice, each in its own process, timed
  from the outside (interpreter start-up, imports, CSV, report and plots included); the second
  run finds every cell stored.

Where the time goes (the ``--jobs 1`` run, in its own process): embed, attack and extract from
the CSV's timing columns (``t_embed_s`` once per embedding, minus the metric time of the strength
calibration, which is reported apart); every metric call is wrapped with a timer: an embedding
metric, a calibration metric (``bench.sweep.calibrate``) or an attack metric (a mesh returned by the
runner's ``apply_attack``), and so are ``surface_distance`` and ``msdm2``; rest = wall time minus
all of that. ``--profile`` also writes a cProfile of one ``--jobs 1`` pass. The 1-minute load
average (``os.getloadavg``) is printed with each figure: the machine may be shared.
"""
from __future__ import annotations

import argparse
import contextlib
import cProfile
import json
import os
import subprocess
import sys
import tempfile
import time
import weakref
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
STAGES = ("embed", "calibration metrics", "embed metrics", "attack", "extract", "attack metrics", "rest")


def _layout_module(name: str):
    """``bench.sweep.<name>`` / ``bench.report.<name>``, or ``bench.<name>`` in a revision from
    before the layered layout (issue 26; ``--compare`` may run such a revision's code)."""
    import importlib

    new = {"calibrate": "bench.sweep.calibrate", "runner": "bench.sweep.runner", "config": "bench.sweep.config",
           "driver": "bench.sweep.driver"}[name]
    try:
        return importlib.import_module(new)
    except ImportError:
        return importlib.import_module({"driver": "bench.sweep"}.get(name, f"bench.{name}"))


@contextlib.contextmanager
def timers(acc: dict):
    """Wrap the metric functions with timers adding into ``acc`` (seconds)."""
    from bench import metrics as metric_lib
    from bench.metrics import distance, msdm2

    calibrate_mod, runner = _layout_module("calibrate"), _layout_module("runner")

    attacked = weakref.WeakSet()  # meshes the runner's attacks returned (no id reuse after GC)
    saved = [(metric_lib, "measure", metric_lib.measure), (calibrate_mod, "measure", calibrate_mod.measure),
             (distance, "surface_distance", distance.surface_distance), (msdm2, "msdm2", msdm2.msdm2),
             (runner, "apply_attack", runner.apply_attack)]

    def timed(fn, key):
        def wrapper(*args, **kw):
            t = time.perf_counter()
            try:
                return fn(*args, **kw)
            finally:
                acc[key(*args)] += time.perf_counter() - t
        return wrapper

    raw_attack = runner.apply_attack

    def attack(*args, **kw):
        out = raw_attack(*args, **kw)
        attacked.add(out)
        return out

    metric_lib.measure = timed(saved[0][2], lambda names, ref, other: "attack metrics" if other in attacked
                               else "embed metrics")
    calibrate_mod.measure = timed(saved[1][2], lambda *a: "calibration metrics")
    distance.surface_distance = timed(saved[2][2], lambda *a: "surface_distance (mrms, hausdorff)")
    msdm2.msdm2 = timed(saved[3][2], lambda *a: "msdm2")
    runner.apply_attack = attack
    try:
        yield
    finally:
        for mod, name, fn in saved:
            setattr(mod, name, fn)


def stage_sums(rows: list[dict]) -> dict[str, float]:
    """Embed (once per embedding), attack and extract seconds from the rows' timing columns."""
    out = {"embed": 0.0, "attack": 0.0, "extract": 0.0}
    seen = set()
    for r in rows:
        group = (r.get("model"), r.get("method"), r.get("method_params"), r.get("key"))
        if group not in seen and r.get("t_embed_s") is not None:
            seen.add(group)
            out["embed"] += float(r["t_embed_s"])
        for col, stage in (("t_attack_s", "attack"), ("t_extract_s", "extract")):
            if r.get(col) is not None:
                out[stage] += float(r[col])
    return out


def child(spec: dict) -> dict:
    """One measurement in this (fresh) process: make_plan, then execute, timed."""
    load_config = _layout_module("config").load_config
    make_plan = _layout_module("runner").make_plan
    execute = _layout_module("driver").execute

    cfg_path = Path(spec["config"])
    cfg, _ = load_config(cfg_path)
    t = time.perf_counter()
    plan = make_plan(cfg, cfg_path)
    t_plan = time.perf_counter() - t
    acc = defaultdict(float)
    load0 = os.getloadavg()[0]
    with timers(acc) if spec.get("timers") else contextlib.nullcontext():
        t = time.perf_counter()
        rows = execute(plan, cfg, spec["jobs"], progress=False, executor=spec.get("executor", "local"),
                       threads=spec.get("threads"))
        wall = time.perf_counter() - t
    if spec.get("rows_out"):  # every column but the timing ones, for --compare
        with open(spec["rows_out"], "w") as fh:
            json.dump([{k: v for k, v in r.items() if not _timing(k)} for r in rows], fh, default=str)
    out = {"wall": wall, "make_plan": t_plan, "cells": plan.n_cells, "rows": len(rows),
           "errors": sum(r.get("status") != "ok" for r in rows), "load": [load0, os.getloadavg()[0]]}
    if spec.get("timers"):
        sums = stage_sums(rows)
        sums["embed"] -= acc.get("calibration metrics", 0.0)
        sums.update({k: acc.get(k, 0.0) for k in ("calibration metrics", "embed metrics", "attack metrics")})
        sums["rest"] = wall - sum(sums.values())
        out["stages"] = sums
        out["functions"] = {k: v for k, v in acc.items() if k not in STAGES}
    if spec.get("profile"):
        _MODELS, run_group = _layout_module("runner")._MODELS, _layout_module("runner").run_group

        _MODELS.clear()
        plan = make_plan(cfg, cfg_path)
        prof = cProfile.Profile()
        prof.enable()
        for g in plan.groups:
            run_group(g, plan.cells_by_model[g.model], list(cfg.metrics), list(cfg.attack_metrics))
        prof.disable()
        prof.dump_stats(spec["profile"])
    return out


def _timing(column: str) -> bool:
    return column.startswith("t_") and column.endswith("_s")


def measure(config: str, jobs: int, threads: str, repeat: int, pythonpath: str | None = None, **extra) -> dict:
    """The best of ``repeat`` child runs (fresh processes); ``pythonpath``: the code to run."""
    from bench.sweep.executors import THREAD_VARIABLES

    best = None
    for _ in range(repeat):
        spec = dict(config=config, jobs=jobs, threads=None if threads == "auto" else int(threads), **extra)
        env = dict(os.environ)
        if pythonpath:
            env["PYTHONPATH"] = os.pathsep.join([pythonpath] + [p for p in [env.get("PYTHONPATH")] if p])
        if jobs == 1 and extra.get("executor", "local") == "local":  # the sweep runs in the child itself
            n = spec["threads"] or (len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count())
            env.update({v: str(n) for v in THREAD_VARIABLES})
        proc = subprocess.run([sys.executable, __file__, "--child", json.dumps(spec)], env=env, cwd=ROOT,
                              capture_output=True, text=True)
        if proc.returncode != 0:
            sys.exit(f"measurement {spec} failed:\n{proc.stderr}")
        result = json.loads(proc.stdout.strip().splitlines()[-1])
        if best is None or result["wall"] < best["wall"]:
            best = result
    return best


def line(label: str, r: dict) -> str:
    return (f"  {label:<34} {r['wall']:7.1f} s  {r['cells'] / r['wall']:6.2f} cells/s  {r['errors']} errors  "
            f"(+ make_plan {r['make_plan']:.1f} s; load average {r['load'][0]:.2f} -> {r['load'][1]:.2f})")


def resume(config: str, jobs: int, threads: str) -> tuple[float, float]:
    """Wall seconds of a first ``meshmark run`` into an empty folder, and of the same run again."""
    with tempfile.TemporaryDirectory() as tmp:
        cmd = [sys.executable, "-m", "bench", "run", config, "--out", str(Path(tmp) / "out"), "--quiet",
               "--jobs", str(jobs)] + ([] if threads == "auto" else ["--threads", threads])
        walls = []
        for _ in range(2):
            t = time.perf_counter()
            proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            walls.append(time.perf_counter() - t)
            if proc.returncode != 0:
                sys.exit(f"{' '.join(cmd)} failed:\n{proc.stderr}")
        return walls[0], walls[1]


WARM_UP = """
import numpy as np, trimesh
from watermark.mesh import Mesh
from bench.metrics.distance import surface_distance
s = trimesh.creation.icosphere(subdivisions=2)
a = Mesh(s.vertices, s.faces)
surface_distance(a, a.with_vertices(a.vertices * 1.01))
"""


def compare(config: str, rev: str, jobs: int, threads: str, repeat: int) -> None:
    """Revision ``rev``'s code against the working tree's, in turns, in this run (``--compare``)."""
    from revision import checkout

    with checkout(rev) as (tree, commit), tempfile.TemporaryDirectory() as tmp_name:
        tmp = Path(tmp_name)
        # the working tree's compiled kernels (numba, cached on disk) are built once before timing,
        # as any install does on its first run
        t = time.perf_counter()
        subprocess.run([sys.executable, "-c", WARM_UP], cwd=ROOT, check=True, capture_output=True, text=True)
        print(f"  compile/cache warm-up of the working tree: {time.perf_counter() - t:.1f} s", flush=True)
        best: dict[str, dict] = {}
        rows: dict[str, list] = {}
        for i in range(repeat):
            for label, path in ((f"{rev} ({commit})", str(tree)), ("working tree", str(ROOT))):
                rows_out = tmp / f"rows-{len(rows)}.json"
                r = measure(config, jobs, threads, 1, pythonpath=path, rows_out=str(rows_out))
                rows.setdefault(label, json.loads(rows_out.read_text()))
                print(line(f"{label}, --jobs {jobs}", r), flush=True)
                if label not in best or r["wall"] < best[label]["wall"]:
                    best[label] = r
        (old_label, old), (new_label, new) = best.items()
        print(f"  {old_label}: {old['wall']:.1f} s; working tree: {new['wall']:.1f} s; "
              f"ratio {old['wall'] / new['wall']:.2f}x (best of {repeat} each, in turns)")
        a, b = rows[old_label], rows[new_label]
        cols_a, cols_b = set().union(*map(set, a)) if a else set(), set().union(*map(set, b)) if b else set()
        common = sorted(cols_a & cols_b)
        moved = {k: sum(x.get(k) != y.get(k) for x, y in zip(a, b)) for k in common}
        moved = {k: n for k, n in moved.items() if n}
        same = len(a) == len(b) and not moved
        print(f"  rows identical apart from the timing columns: {'yes' if same else 'NO'} ({len(a)} and {len(b)} "
              f"rows, {len(common)} common columns"
              + (f"; columns that differ (rows): {', '.join(f'{k} ({n})' for k, n in moved.items())}" if moved else "")
              + (f"; only in {rev}: {', '.join(sorted(cols_a - cols_b))}" if cols_a - cols_b else "")
              + (f"; only in the working tree: {', '.join(sorted(cols_b - cols_a))}" if cols_b - cols_a else "")
              + ")")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config", nargs="?", default=str(ROOT / "configs" / "wang2010-quick.yaml"))
    ap.add_argument("--jobs", default="1,2", help="comma-separated worker counts (default 1,2)")
    ap.add_argument("--threads", default="1", help="native threads per worker: a number or 'auto' (default 1)")
    ap.add_argument("--dask", action="store_true", help="also run on a Dask LocalCluster")
    ap.add_argument("--resume", action="store_true", help="also time a first and a resumed 'meshmark run'")
    ap.add_argument("--repeat", type=int, default=1, help="runs per measurement; the best is kept")
    ap.add_argument("--profile", metavar="OUT", help="also profile one --jobs 1 pass with cProfile into OUT")
    ap.add_argument("--compare", metavar="REV", help="time git revision REV's code against the working tree's, in turns, at the "
                    "largest --jobs (instead of the --jobs runs)")
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(json.loads(args.child))))
        return 0

    config = str(Path(args.config).resolve())
    jobs_list = [int(j) for j in args.jobs.split(",")]
    print(f"{args.config}: {os.cpu_count()} CPUs; load average {os.getloadavg()[0]:.2f}; "
          f"threads per worker: {args.threads}", flush=True)
    walls = {}
    if args.compare:  # only the comparison (and --resume), at the largest --jobs
        compare(config, args.compare, max(jobs_list), args.threads, args.repeat)
        jobs_list = []
    for jobs in jobs_list:
        r = measure(config, jobs, args.threads, args.repeat, timers=jobs == 1,
                    profile=args.profile if jobs == 1 else None)
        walls[jobs] = r
        print(line(f"local --jobs {jobs}", r), flush=True)
    if 1 in walls:
        for jobs, r in walls.items():
            if jobs != 1:
                print(f"  speed-up --jobs {jobs} / --jobs 1: {walls[1]['wall'] / r['wall']:.2f}x")
    if args.dask and jobs_list:  # local and dask in turns (the machine's speed drifts), the best of each
        jobs = max(jobs_list)
        local, dask = walls.get(jobs), None
        for i in range(args.repeat):
            if i or local is None:
                r = measure(config, jobs, args.threads, 1)
                print(line(f"local --jobs {jobs} (again)", r), flush=True)
                local = r if local is None or r["wall"] < local["wall"] else local
            r = measure(config, jobs, args.threads, 1, executor="dask")
            print(line(f"dask LocalCluster, {jobs} workers", r), flush=True)
            dask = r if dask is None or r["wall"] < dask["wall"] else dask
        print(f"  dask / local pool, {jobs} workers (best of each): {dask['wall'] / local['wall']:.3f}")
    if args.resume:
        jobs = max(int(j) for j in args.jobs.split(","))
        first, again = resume(config, jobs, args.threads)
        print(f"  meshmark run, first: {first:.1f} s; resumed (every cell stored): {again:.2f} s = "
              f"{100 * again / first:.1f} % of the first (load average {os.getloadavg()[0]:.2f})")

    if 1 in walls and "stages" in walls[1]:
        r = walls[1]
        print(f"\nwhere the --jobs 1 time goes ({r['wall']:.1f} s wall):")
        for stage in STAGES:
            sec = r["stages"][stage]
            print(f"  {stage:<20} {sec:7.2f} s  {100 * sec / r['wall']:5.1f} %")
        total = sum(r["stages"][k] for k in ("calibration metrics", "embed metrics", "attack metrics"))
        if r["functions"] and total > 0:
            print("  metric time by function (all metric calls):")
            for name, sec in sorted(r["functions"].items(), key=lambda kv: -kv[1]):
                print(f"    {name:<36} {sec:7.2f} s  {100 * sec / total:5.1f} % of the metric time")
    if args.profile:
        import pstats

        print(f"\ncProfile of one --jobs 1 pass -> {args.profile}; top 15 by cumulative time:")
        pstats.Stats(args.profile, stream=sys.stdout).sort_stats("cumulative").print_stats(15)
    return 0


if __name__ == "__main__":
    sys.exit(main())
