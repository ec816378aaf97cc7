"""Far samples: the face tree against libigl's AABB search, and ``surface_distance`` per attack.

    python benchmarks/bench_far_samples.py [MODEL] [--threads 1]

1. For attacked copies of MODEL (the protocol's similarity transform, uniform noise of 0.3 %, a
   translation by 0.3 diagonals): the Metro samples of MODEL against the copy, by
   ``FaceTree.squared_distances`` alone (build and query timed apart) and by libigl's
   ``igl.AABB`` (build and query), and whether the floats are identical.
2. ``surface_distance(MODEL, attacked)`` for the attacks of ``configs/quick.yaml`` and
   ``configs/wang2010.yaml`` that differ in cost (after one call that loads the kernels and
   caches MODEL's samples and grid, as a sweep's first cell does).

``--threads`` sets ``IGL_NUM_THREADS`` (the query threads of both engines), default 1.
"""
from __future__ import annotations

import argparse
import os
import sys
import time


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default="pymeshlab:bunny")
    ap.add_argument("--threads", default="1")
    args = ap.parse_args()
    os.environ["IGL_NUM_THREADS"] = args.threads

    import igl
    import numpy as np

    from attacks import apply_attack
    from bench.metrics.closest_point import CellGrid, FaceTree
    from bench.metrics.distance import metro_sample_points, surface_distance
    from watermark.mesh import load_mesh

    mesh = load_mesh(args.model)
    print(f"{args.model}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; IGL_NUM_THREADS={args.threads}; "
          f"load average {os.getloadavg()[0]:.2f}")
    pts = metro_sample_points(mesh, 10 * mesh.n_faces)
    order = CellGrid(mesh.vertices, mesh.faces).order(pts)
    FaceTree(mesh.vertices, mesh.faces).squared_distances(pts[:10], threads=1)  # load the kernels
    for name, params in (("similarity", {}), ("noise_uniform", {"amplitude": 0.003}),
                         ("translate", {"offset": [0.3, 0.0, 0.0]})):
        other = apply_attack(name, mesh, seed=3, **params)
        t = time.perf_counter()
        tree = FaceTree(other.vertices, other.faces)
        build = time.perf_counter() - t
        t = time.perf_counter()
        d2 = tree.squared_distances(pts, order)
        query = time.perf_counter() - t
        t = time.perf_counter()
        aabb = igl.AABB()
        aabb.init(other.vertices, other.faces)
        ref = aabb.squared_distance(other.vertices, other.faces, pts)[0]
        libigl = time.perf_counter() - t
        print(f"  {name:14s} {len(pts)} samples: tree build {build:.3f} s, query {query:.3f} s; "
              f"igl.AABB build + query {libigl:.3f} s; floats identical: {bool(np.array_equal(d2, ref))}")
    surface_distance(mesh, apply_attack("noise_uniform", mesh, seed=1, amplitude=0.001))
    for name, params in (("similarity", {}), ("rotate", {"degrees": 5.0, "axis": "random"}),
                         ("scale", {"factor": 0.9}), ("translate", {"offset": [0.3, 0.0, 0.0]}),
                         ("noise_uniform", {"amplitude": 0.003}), ("smooth_laplacian", {"iterations": 10}),
                         ("quantize", {"bits": 9}), ("simplify", {"faces_removed": 0.2}),
                         ("subdivide_loop", {}), ("reorder", {})):
        other = apply_attack(name, mesh, seed=3, **params)
        t = time.perf_counter()
        d = surface_distance(mesh, other)
        print(f"  surface_distance, {name:16s} {time.perf_counter() - t:7.3f} s  mrms={d['mrms']:.4e}  "
              f"(load {os.getloadavg()[0]:.2f})")
    sys.stdout.flush()


if __name__ == "__main__":
    main()
