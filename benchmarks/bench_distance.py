"""Time ``surface_distance`` (MRMS + Hausdorff) of a model against an attacked copy, per engine.

    /work/venv/bin/python benchmarks/bench_distance.py [model] [--attack NAME] [--param k=v ...]
        [--repeat N] [--engines grid,igl] [--split] [--compare REV]

Default model: the hole-filled Stanford Bunny (34,835 vertices) of ``../shared/models/``;
default attack: every coordinate offset by U[-a, a], a = 0.1 % of the bounding-box diagonal,
seed 0 (``--attack noise_uniform --param amplitude=0.003`` etc. runs a registered attack
instead). The reference mesh is the same object in every call, so its Metro samples, grid and
AABB tree are cached after the first call, as for the cells of one group (the "cached-reference
call"); the engines run in turns (the machine's speed drifts) and must return the same dict.
Prints every call's wall and CPU seconds, the best of each engine, the ratio to the first
engine, and the 1-minute load average. ``IGL_NUM_THREADS=1`` in the environment times one core
(both engines read it). ``--split`` also times the parts of one ``grid`` call.

``--compare REV`` (e.g. ``main``) times instead the default engine of git revision REV's code
against the working tree's (``benchmarks/revision.py``: a detached worktree of REV first on
``PYTHONPATH``), in turns, each turn a fresh process that makes the same attacked copy, makes
one untimed call (compilation, the reference's cache) and then ``--repeat`` timed calls; prints
every turn's best wall and CPU seconds, the ratios of the best calls, and whether the two
revisions return the same floats (every value of the returned dict).
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from bench.metrics import distance as D
from bench.metrics.closest_point import CellGrid
from bench.metrics.distance import METRO_SAMPLES_PER_FACE, metro_sample_points, surface_distance
from watermark.mesh import load_mesh

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_MODEL = (
    Path(__file__).resolve().parents[1].parent / "shared" / "models" / "bunny_holefilled_34835v_69666f_pmpdata.off"
)


def _value(text: str):
    import json

    try:
        return json.loads(text)
    except ValueError:
        return text


def _pair(args):
    mesh = load_mesh(args.model)
    if args.attack:
        from attacks import apply_attack

        params = dict(p.split("=", 1) for p in args.param)
        other = apply_attack(args.attack, mesh, seed=args.seed, **{k: _value(v) for k, v in params.items()})
        what = f"{args.attack} {params or ''}".strip()
    else:
        rng = np.random.default_rng(args.seed)
        a = 1e-3 * mesh.bbox_diagonal
        other = mesh.with_vertices(mesh.vertices + rng.uniform(-a, a, mesh.vertices.shape))
        what = f"noise U[-{a:.3g}, {a:.3g}]"
    return mesh, other, what


def child(args) -> dict:
    """``--repeat`` timed default-engine calls with the code on ``sys.path`` (for ``--compare``)."""
    mesh, other, _ = _pair(args)
    first = surface_distance(mesh, other)  # compiles, caches the reference
    walls, cpus = [], []
    for _ in range(args.repeat):
        t, c = time.perf_counter(), time.process_time()
        d = surface_distance(mesh, other)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        assert d == first
    return {"walls": walls, "cpus": cpus, "values": first, "load": os.getloadavg()[0]}


def compare(args, argv: list[str]) -> None:
    from revision import checkout, run_child

    mesh, other, what = _pair(args)
    print(f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; {what}; "
          f"IGL_NUM_THREADS={os.environ.get('IGL_NUM_THREADS', 'unset')}; load average {os.getloadavg()[0]:.2f}")
    spec = [a for a in argv if a != "--compare" and a != args.compare]
    best, cpu, values = {}, {}, {}
    with checkout(args.compare) as (tree, commit):
        for turn in range(args.turns):
            for label, path in ((f"{args.compare} ({commit})", tree), ("working tree", ROOT)):
                r = run_child(__file__, spec + ["--child"], path)
                values.setdefault(label, r["values"])
                print(f"  turn {turn + 1}, {label}: best {min(r['walls']):.3f} s wall, {min(r['cpus']):.3f} s CPU "
                      f"of {len(r['walls'])} calls (load {r['load']:.2f})", flush=True)
                best[label] = min(best.get(label, np.inf), min(r["walls"]))
                cpu[label] = min(cpu.get(label, np.inf), min(r["cpus"]))
    (old, a), (new, b) = best.items()
    print(f"surface_distance, {old}: {a:.3f} s; working tree: {b:.3f} s; ratio {a / b:.2f}x wall, "
          f"{cpu[old] / cpu[new]:.2f}x CPU (best calls)")
    same = values[old] == values[new]
    print(f"same floats in both revisions: {'yes' if same else 'NO'} "
          + ", ".join(f"{k}={v:.6e}" for k, v in values[new].items()))


def main(argv=None) -> None:
    import json
    import sys

    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default=str(DEFAULT_MODEL))
    ap.add_argument("--attack", help="a registered attack (default: uniform noise of 0.1 %% of the diagonal)")
    ap.add_argument("--param", action="append", default=[], metavar="K=V", help="attack parameter")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--engines", default="igl,grid", help="comma-separated, in turns (default igl,grid)")
    ap.add_argument("--split", action="store_true", help="also time the parts of one grid call")
    ap.add_argument("--compare", metavar="REV", help="REV's code against the working tree's, in turns")
    ap.add_argument("--turns", type=int, default=3, help="turns of each revision with --compare")
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args)))
        return
    if args.compare:
        compare(args, argv)
        return

    mesh, other, what = _pair(args)
    engines = args.engines.split(",")
    print(f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; {what}; "
          f"IGL_NUM_THREADS={os.environ.get('IGL_NUM_THREADS', 'unset')}; load average {os.getloadavg()[0]:.2f}")

    first = {e: surface_distance(mesh, other, engine=e) for e in engines}  # caches, compiles
    for e in engines[1:]:
        assert first[e] == first[engines[0]], (e, first[e], first[engines[0]])
    walls = {e: [] for e in engines}
    for i in range(args.repeat):
        for e in engines:
            t, c = time.perf_counter(), time.process_time()
            d = surface_distance(mesh, other, engine=e)
            walls[e].append(time.perf_counter() - t)
            assert d == first[e]
            print(f"  call {i + 1}, {e}: {walls[e][-1]:.3f} s wall, {time.process_time() - c:.3f} s CPU "
                  f"(load {os.getloadavg()[0]:.2f})", flush=True)
    base = min(walls[engines[0]])
    for e in engines:
        print(f"surface_distance, {e}: best {min(walls[e]):.3f} s, median {float(np.median(walls[e])):.3f} s; "
              f"{engines[0]} / {e} = {base / min(walls[e]):.2f}x")
    print("values (identical for every engine): " + ", ".join(f"{k}={v:.6e}" for k, v in first[engines[0]].items()))

    if args.split:
        n_target = int(METRO_SAMPLES_PER_FACE * max(mesh.n_faces, other.n_faces))
        samples = metro_sample_points(mesh, n_target)
        grid_a = D._grid(mesh)
        order_a = D._sample_order(mesh, samples, grid_a)
        parts = {}
        t = time.perf_counter()
        samples_b = metro_sample_points(other, n_target)
        parts["Metro sampling of the attacked mesh"] = time.perf_counter() - t
        t = time.perf_counter()
        grid_b = CellGrid(other.vertices, other.faces)
        parts["grid of the attacked mesh"] = time.perf_counter() - t
        t = time.perf_counter()
        fwd = grid_b.squared_distances(samples, order_a)
        parts[f"forward search ({len(samples)} samples)"] = time.perf_counter() - t
        t = time.perf_counter()
        order_b = grid_a.order(samples_b)
        parts["cell order of the attacked samples"] = time.perf_counter() - t
        t = time.perf_counter()
        bwd = grid_a.squared_distances(samples_b, order_b)
        parts[f"backward search ({len(samples_b)} samples)"] = time.perf_counter() - t
        for k, v in parts.items():
            print(f"  split: {k}: {v:.3f} s")
        print(f"  handed to the face tree: {int(np.isnan(fwd).sum())} forward, {int(np.isnan(bwd).sum())} backward")


if __name__ == "__main__":
    main()
