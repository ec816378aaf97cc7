"""Peak memory and time of a sweep against vertex count (issue 27, item 4; ``docs/performance.md``).

    python benchmarks/bench_memory.py [--sizes 0,1,2,3] [--torus] [--cells noise,smooth,simplify,midpoint]
        [--compare REV]

Models: the benchmark's Bunny (``../shared/models``, else ``pymeshlab:bunny``) and its midpoint
subdivisions (``--sizes``: 0 = the Bunny, 1 = once, 139 k vertices, 2 = twice, 557 k, 3 = three
times, 2.2 M), written to ``results/scale/`` first; ``--torus`` adds the 1 M-vertex bumpy torus of
``benchmarks/million.yaml``. Each model runs ``meshmark run`` (in its own process, ``--jobs 1
--fresh --quiet``) on a config of ``million.yaml``'s setting: ``average_normal`` at a fixed
strength, one key, embedding MRMS and Hausdorff, and one cell per ``--cells`` entry (uniform noise
0.1 %, 10 Laplacian smoothing steps, 50 % quadric simplification, midpoint subdivision, each with
its attack MRMS). Printed per model: vertices, faces, wall time, and the peak resident memory of
the run's process (``ru_maxrss`` from ``wait4``: the interpreter, the libraries and every cell),
also per vertex. ``--compare REV`` runs the same models with revision REV's code first
(``benchmarks/revision.py``) and prints both.
"""
from __future__ import annotations

import argparse
import contextlib
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import yaml

sys.path.insert(0, str(Path(__file__).resolve().parent))
import revision  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]
SCALE = ROOT / "results" / "scale"
SHARED_BUNNY = ROOT.parent / "shared" / "models" / "bunny_holefilled_34835v_69666f_pmpdata.off"
CELLS = {
    "noise": {"name": "noise_uniform", "levels": {"amplitude": 0.001}},
    "smooth": {"name": "smooth_laplacian", "levels": {"lambda_": 0.1, "iterations": 10}},
    "simplify": {"name": "simplify", "levels": {"edges_removed": 0.5}},
    "midpoint": {"name": "subdivide_midpoint"},
}


def models(sizes: list[int], torus: bool) -> list[Path]:
    """The model files, written on first use (subdivisions of the Bunny, the torus)."""
    from attacks import apply_attack
    from watermark.mesh import load_mesh, save_mesh

    SCALE.mkdir(parents=True, exist_ok=True)
    out = []
    if sizes:
        mesh = load_mesh(SHARED_BUNNY if SHARED_BUNNY.is_file() else "pymeshlab:bunny")
        for level in range(max(sizes) + 1):
            path = SCALE / f"bunny_midpoint{level}.ply"
            if not path.is_file():
                save_mesh(mesh, path)
            if level in sizes:
                out.append(path)
            if level < max(sizes):
                mesh = apply_attack("subdivide_midpoint", mesh, 0)
    if torus:
        path = SCALE / "torus1m.ply"
        if not path.is_file():
            from bench_methods import bumpy_torus

            save_mesh(bumpy_torus(), path)
        out.append(path)
    return out


def run(model: Path, cells: list[str], code: Path | None) -> dict:
    """``meshmark run`` of the model's config in a child process: wall seconds, peak RSS, counts."""
    with tempfile.TemporaryDirectory(prefix="meshmark-memory-") as tmp:
        config = {"name": "memory", "seed": 2010, "trials": 1, "models": [str(model)], "keys": 1,
                  "methods": [{"name": "average_normal", "params": {"n_bits": 64, "capacity": 0.05, "alpha": 0.002}}],
                  "attacks": [CELLS[c] for c in cells], "metrics": ["mrms", "hausdorff"],
                  "attack_metrics": ["mrms"], "plots": False}
        path = Path(tmp) / "memory.yaml"
        path.write_text(yaml.safe_dump(config))
        cmd = [sys.executable, "-c", "import sys; from bench.cli import main; sys.exit(main())",
               "run", str(path), "--out", str(Path(tmp) / "out"), "--jobs", "1", "--fresh", "--quiet"]
        env = revision.env_with(code, {"OMP_NUM_THREADS": "1", "IGL_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"})
        log = Path(tmp) / "stderr.txt"
        t0 = time.perf_counter()
        with open(log, "w") as err:  # a file, not a pipe: nothing to read before the child ends
            proc = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL, stderr=err)
            _, status, usage = os.wait4(proc.pid, 0)
        wall = time.perf_counter() - t0
        if os.waitstatus_to_exitcode(status) != 0:
            sys.exit(f"meshmark run on {model.name} failed:\n{log.read_text()}")
        import pandas as pd

        rows = pd.read_csv(Path(tmp) / "out" / "results.csv")
        if (rows["status"] != "ok").any():
            sys.exit(f"{model.name}: error rows: {rows.loc[rows['status'] != 'ok', 'error'].tolist()}")
        return {"wall": wall, "peak_gib": usage.ru_maxrss / 2**20, "vertices": int(rows["n_vertices"].iloc[0]),
                "faces": int(rows["n_faces"].iloc[0]), "rows": len(rows)}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="0,1,2,3", help="midpoint subdivisions of the Bunny, comma-separated ('' none)")
    ap.add_argument("--torus", action="store_true", help="also the 1 M-vertex torus of million.yaml")
    ap.add_argument("--cells", default="noise,smooth,simplify,midpoint", help=f"cells, of {', '.join(CELLS)}")
    ap.add_argument("--compare", metavar="REV", help="also run revision REV's code, first")
    args = ap.parse_args(argv)
    cells = [c for c in args.cells.split(",") if c]
    unknown = sorted(set(cells) - set(CELLS))
    if unknown:
        ap.error(f"unknown cell {unknown[0]!r} (known: {', '.join(CELLS)})")
    sizes = [int(s) for s in args.sizes.split(",") if s]
    paths = models(sizes, args.torus)
    print(f"cells: {', '.join(cells)}; one process per model, one thread; load {os.getloadavg()[0]:.2f}", flush=True)
    print("| model | vertices | faces | revision | wall (s) | peak RSS (GiB) | KiB a vertex |")
    print("| --- | ---: | ---: | --- | ---: | ---: | ---: |")
    with revision.checkout(args.compare) if args.compare else contextlib.nullcontext() as rev:
        codes = ([(rev[1], rev[0])] if rev is not None else []) + [("working tree", None)]
        for path in paths:
            for name, code in codes:
                r = run(path, cells, code)
                print(f"| {path.stem} | {r['vertices']:,} | {r['faces']:,} | {name} | {r['wall']:.1f} | "
                      f"{r['peak_gib']:.2f} | {r['peak_gib'] * 2**20 / r['vertices']:.1f} |", flush=True)


if __name__ == "__main__":
    main()
