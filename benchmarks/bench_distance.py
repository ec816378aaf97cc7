"""Time ``surface_distance`` (MRMS + Hausdorff) on the hole-filled bunny against a noised copy.

    /work/venv/bin/python benchmarks/bench_distance.py [model] [--repeat N]

Noise: every coordinate offset by U[-a, a], a = 0.1 % of the bounding-box diagonal, seed 0.
Prints the seconds of each call, with the reference's samples and AABB tree cached (the same
``Mesh``, as for the cells of one group) and with a new reference ``Mesh`` each call, in turns;
then the split between Metro sampling and distance queries (pymeshlab engine), and the values.
``IGL_NUM_THREADS=1`` in the environment times one core.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from bench.metrics.distance import METRO_SAMPLES_PER_FACE, _two_way_distances, metro_sample_points, surface_distance
from watermark.mesh import Mesh, load_mesh

DEFAULT_MODEL = (
    Path(__file__).resolve().parents[1].parent / "shared" / "models" / "bunny_holefilled_34835v_69666f_pmpdata.off"
)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default=str(DEFAULT_MODEL))
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()

    mesh = load_mesh(args.model)
    rng = np.random.default_rng(0)
    a = 1e-3 * mesh.bbox_diagonal
    noised = mesh.with_vertices(mesh.vertices + rng.uniform(-a, a, mesh.vertices.shape))
    print(f"{mesh.name}: {mesh.n_vertices} vertices, {mesh.n_faces} faces; noise U[-{a:.3g}, {a:.3g}]")

    # in turns: the same reference mesh (its samples and AABB tree cached after the first call, as
    # for the cells of one group) and a new Mesh of the same arrays (nothing cached) each call
    times = {"reference cached": [], "new reference": []}
    d = surface_distance(mesh, noised)
    for i in range(args.repeat):
        for label in times:
            ref = mesh if label == "reference cached" else Mesh(mesh.vertices, mesh.faces, mesh.name)
            t = time.perf_counter()
            d_i = surface_distance(ref, noised)
            times[label].append(time.perf_counter() - t)
            assert d_i == d
            print(f"  surface_distance call {i + 1}, {label}: {times[label][-1]:.3f} s")
    for label, ts in times.items():
        print(f"surface_distance, {label}: min {min(ts):.3f} s, median {float(np.median(ts)):.3f} s")

    n_target = int(METRO_SAMPLES_PER_FACE * max(mesh.n_faces, noised.n_faces))
    t0 = time.perf_counter()
    s1, s2 = metro_sample_points(mesh, n_target), metro_sample_points(noised, n_target)
    t1 = time.perf_counter()
    _two_way_distances(mesh, noised, s1, s2)
    t2 = time.perf_counter()
    print(f"  split: sampling {t1 - t0:.3f} s ({len(s1)} + {len(s2)} samples), distances {t2 - t1:.3f} s")
    print("values: " + ", ".join(f"{k}={v:.6e}" for k, v in d.items()))


if __name__ == "__main__":
    main()
