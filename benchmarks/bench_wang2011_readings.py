"""What each reading of ``wang2011_moments`` costs under the attacks it should survive (issue 23).

    .venv/bin/meshmark attack ../shared/models/venus_jigsaw_remesh_14303v_28602f.stl subdivide_loop \
        --seed 0 --out results/wang2011-readings/venus_loop1.ply
    .venv/bin/python benchmarks/bench_wang2011_readings.py [--models PATH,PATH] [--no-embed] [--all-readings]

For every reading (the method's defaults with the parameters named changed) and every model, the
method's own functions (``Wang2011.analyse``, ``select``'s candidate rule, ``cell_moments``) give
the moments of the candidate cells (at least ``min_faces`` faces: every cell a key can give a bit)
on the model and on each attacked model, in the cells of the same ids, each model normalised on
its own as extraction does. Printed: the RMS change in units of the step Delta = ``alpha`` = 1e-4
(bits start to flip at about 0.15-0.25 Delta with ``alpha_scs`` = 0.8), the tilt of the cylinder
axis (degrees, largest over the attacks), and, from one embedding of key 1 at ``alpha`` = 1e-4
on the first model, d_MRMS and the RMS change in units of the step that gives the Geometric
protocol's d_MRMS of 0.018 % (distortion is proportional to ``alpha``: ``docs/wang2011-method.md``),
the figure that compares readings at equal distortion. The moments are read on the unmarked model:
the embedding moves vertices by about 2e-4 of the diagonal, and an attack's change of a cell moment
is the same to first order. ``alpha_scs`` and ``mask`` do not change the cells, only what an
embedding costs (and, for ``alpha_scs``, the margin: a bit flips at (2 alpha_scs - 1) / 4 Delta
from the worst-placed moment).

Attacks (``attacks.apply_attack``, seed 0): Laplacian smoothing 5 and 10 steps at lambda 0.03 (the
benchmark tool's default, ``../shared/docs/wang2010-tool.md``) and 0.1 (our configs), Loop, sqrt3,
midpoint subdivision, uniform noise 0.1 %. Run time: about 6 CPU-minutes with every reading on
both Venus meshes (1341 s wall for the 14.3 k part alone at a load average of 13-15 on 2 cores);
the 57 k mesh runs the readings in ``LATER`` unless ``--all-readings``.
"""
from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from attacks import apply_attack
from watermark.base import get_method
from watermark.cylinder_cells import cell_moments
from watermark.mesh import load_mesh

ROOT = Path(__file__).resolve().parents[1]
VENUS = ROOT.parent.parent / "shared" / "models" / "venus_jigsaw_remesh_14303v_28602f.stl"
VENUS57K = ROOT / "results" / "wang2011-readings" / "venus_loop1.ply"
GEOMETRIC = 1.8e-4   # d_MRMS of the published Wang Geometric row (configs/wang2010-venus.yaml)
ATTACKS = [
    ("sm5 .03", "smooth_laplacian", {"lambda_": 0.03, "iterations": 5}),
    ("sm10 .03", "smooth_laplacian", {"lambda_": 0.03, "iterations": 10}),
    ("sm5 .1", "smooth_laplacian", {"lambda_": 0.1, "iterations": 5}),
    ("sm10 .1", "smooth_laplacian", {"lambda_": 0.1, "iterations": 10}),
    ("Loop", "subdivide_loop", {}),
    ("sqrt3", "subdivide_sqrt3", {}),
    ("midpoint", "subdivide_midpoint", {}),
    ("noise .1%", "noise_uniform", {"amplitude": 0.001}),
]
MOM = {"z_range": "moments"}
READINGS = [
    ("extent (before)", {"z_range": "extent"}),
    ("moments 2.5 sd", {**MOM, "z_sigmas": 2.5}),
    ("moments 1.5 sd", {**MOM, "z_sigmas": 1.5}),
    ("moments 2.0 sd", {**MOM, "z_sigmas": 2.0}),
    ("moments 3.0 sd", {**MOM, "z_sigmas": 3.0}),
    ("moments, axis minor", {**MOM, "axis": "minor"}),
    ("moments, grid 8x8", {**MOM, "n_theta": 8, "n_z": 8}),
    ("moments, grid 16x4", {**MOM, "n_theta": 16, "n_z": 4}),
    ("moments, grid 32x8", {**MOM, "n_theta": 32, "n_z": 8}),
    ("moments, grid 16x16", {**MOM, "n_theta": 16, "n_z": 16}),
    ("moments, min_faces 5", {**MOM, "min_faces": 5}),
    ("moments, min_faces 100", {**MOM, "min_faces": 100}),
    ("moments, mask flat", {**MOM, "mask": "flat"}),
    ("moments, alpha_scs 0.7", {**MOM, "alpha_scs": 0.7}),
    ("moments, alpha_scs 0.9", {**MOM, "alpha_scs": 0.9}),
]


# on the models after the first, only these (the others read as the default there, to +-0.01 on the
# 57 k Venus: docs/wang2011-method.md); --all-readings runs every reading on every model
LATER = ("extent (before)", "moments 2.5 sd", "moments, axis minor", "moments, grid 32x8")


def candidate_moments(method, mesh, p, ids=None):
    """(frame, cell ids, moments of those cells); ids None: every candidate cell of this mesh."""
    frame, u, cells = method.analyse(mesh.vertices, mesh.faces, p)
    if ids is None:
        ids = method.candidate_cells(frame, cells, u, mesh.faces, p)
    return frame, ids, cell_moments(u, mesh.faces, cells, frame.sign)[ids]


def tilt_degrees(a, b) -> float:
    return float(np.degrees(np.arccos(min(1.0, abs(float(a.axes[2] @ b.axes[2]))))))


def table(method, mesh, attacked, embed_cost: dict | None, readings) -> list[str]:
    head = ["reading", *[a[0] for a in ATTACKS], "tilt deg"]
    if embed_cost is not None:
        head += ["d_MRMS @1e-4", "mean @geo"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for label, params in readings:
        p = method.validate(params)
        f0, ids, m0 = candidate_moments(method, mesh, p)
        rms, tilt = [], 0.0
        for name, _, _ in ATTACKS:
            f1, _, m1 = candidate_moments(method, attacked[name], p, ids)
            rms.append(float(np.sqrt(np.mean((m1 - m0) ** 2))) / p["alpha"])
            tilt = max(tilt, tilt_degrees(f0, f1))
        row = [label, *[f"{r:.2f}" for r in rms], f"{tilt:.3f}"]
        if embed_cost is not None:
            d = embed_cost[label]
            # in units of the step that reaches the Geometric d_MRMS (d proportional to alpha)
            row += [f"{d:.2e}", f"{np.mean(rms) * d / GEOMETRIC:.2f}"]
        lines.append("| " + " | ".join(row) + f" |  ({len(ids)} cells)")
    return lines


def embed_costs(method, mesh) -> dict:
    from bench.metrics import measure
    from watermark.errors import ParameterError

    out = {}
    for label, params in READINGS:
        try:
            wm, rec = method.embed(mesh, 1, alpha=1e-4, **params)
        except ParameterError:  # fewer than 64 candidate cells
            out[label] = float("nan")
            continue
        # not converged: some bit outside its SCS zone (nan: the reading cannot carry 64 bits here)
        out[label] = measure(["mrms"], mesh, wm)["mrms"] if rec["converged"] else float("nan")
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default=f"{VENUS},{VENUS57K}")
    ap.add_argument("--no-embed", action="store_true", help="skip the embeddings (distortion columns)")
    ap.add_argument("--all-readings", action="store_true", help="every reading on every model (slow)")
    ap.add_argument("--readings", default="", help="comma-separated substrings: only the readings whose label has one")
    args = ap.parse_args()
    method = get_method("wang2011_moments")
    if args.readings:
        keep = args.readings.split(",")
        READINGS[:] = [r for r in READINGS if any(k in r[0] for k in keep)]
    for i, path in enumerate(args.models.split(",")):
        t0 = time.time()
        mesh = load_mesh(path)
        attacked = {label: apply_attack(name, mesh, seed=0, **kw) for label, name, kw in ATTACKS}
        cost = None if args.no_embed or i > 0 else embed_costs(method, mesh)
        print(f"\n{Path(path).name}: {mesh.n_vertices} vertices. RMS change of the candidate cell moments, "
              f"units of Delta = 1e-4 (smoothing: steps, lambda)")
        readings = READINGS if i == 0 or args.all_readings else [r for r in READINGS if r[0] in LATER]
        print("\n".join(table(method, mesh, attacked, cost, readings)))
        print(f"({time.time() - t0:.0f} s)", flush=True)


if __name__ == "__main__":
    main()
