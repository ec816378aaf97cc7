"""Speed of ``simplify_lindstrom_turk`` beside pymeshlab's quadric ``simplify`` and CGAL itself.

Models: the Venus of ``../shared/models`` and its Loop refinements (1 and 2 levels, about 57 k and
229 k vertices, made with meshmark's own ``subdivide_loop`` and cached under ``--cache``). Each
attack removes the same share of edges; the time is the best of ``--repeat`` runs after one
warm-up (the numba kernels are compiled and cached on disk on the first call), wall clock and
process CPU (the machine may be shared). The CGAL reference program (``--cgal``, the
``edge_collapse`` driver of ``tests/data/cgal_lindstrom_turk/README.md``, built outside the
repository) is timed by its own clock around ``edge_collapse`` when it exists.

    .venv/bin/python benchmarks/bench_simplify.py [--share 0.9] [--levels 0 1 2] [--repeat 3] [--venus STL]
"""
from __future__ import annotations

import argparse
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

VENUS = ROOT.parent / "shared" / "models" / "venus_jigsaw_remesh_14303v_28602f.stl"


def _model(level: int, cache: Path, venus: Path):
    from attacks.registry import apply_attack
    from watermark.mesh import Mesh, load_mesh

    if level == 0:
        m = load_mesh(venus)
        return Mesh(m.vertices, m.faces, "venus")
    path = cache / f"venus_loop{level}.npz"
    if not path.exists():
        m = apply_attack("subdivide_loop", load_mesh(venus), seed=0, iterations=level)
        np.savez(path, v=m.vertices, f=m.faces)
    z = np.load(path)
    return Mesh(z["v"], z["f"], f"venus_loop{level}")


def _time(fn, repeat: int) -> tuple[float, float, object]:
    out = fn()  # warm-up (compiles or loads the numba cache)
    best_wall = best_cpu = float("inf")
    for _ in range(repeat):
        w, c = time.perf_counter(), time.process_time()
        out = fn()
        best_wall = min(best_wall, time.perf_counter() - w)
        best_cpu = min(best_cpu, time.process_time() - c)
    return best_wall, best_cpu, out


def _write_off(path: Path, mesh) -> None:
    with open(path, "w") as fh:
        fh.write(f"OFF\n{mesh.n_vertices} {mesh.n_faces} 0\n")
        np.savetxt(fh, mesh.vertices, fmt="%.17g")
        np.savetxt(fh, np.c_[np.full(mesh.n_faces, 3), mesh.faces], fmt="%d")


def _cgal(program: Path, mesh, share: float, cache: Path) -> str:
    if not program.exists():
        return "absent"
    src, dst = cache / f"{mesh.name}.off", cache / f"{mesh.name}_cgal.off"
    if not src.exists():
        _write_off(src, mesh)
    target = int(round((1 - share) * len(mesh.edges_unique)))
    out = subprocess.run([str(program), str(src), str(dst), str(target)], capture_output=True, text=True, check=True)
    fields = out.stdout.split()
    return f"{float(fields[fields.index('seconds') + 1]):.2f} s, {fields[fields.index('final_edges') + 1]} edges"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--share", type=float, default=0.9, help="edges_removed (default 0.9)")
    ap.add_argument("--levels", type=int, nargs="+", default=[0, 1, 2], help="Loop refinements of the Venus")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cache", type=Path, default=Path("/tmp/meshmark_bench_simplify"))
    ap.add_argument("--venus", type=Path, default=VENUS, help="the Venus STL (default ../shared/models)")
    ap.add_argument("--cgal", type=Path, default=Path("/work/ref/cgal-lt/lt"), help="CGAL reference program")
    args = ap.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    from attacks.registry import apply_attack

    print(f"edges_removed = {args.share}; best of {args.repeat} (wall / process CPU seconds)")
    print(f"{'model':>12} {'vertices':>9} {'edges':>8} | {'lindstrom_turk':>22} | {'quadric':>22} | CGAL 5.5")
    for level in args.levels:
        mesh = _model(level, args.cache, args.venus)
        e0 = len(mesh.edges_unique)
        w1, c1, lt = _time(lambda: apply_attack("simplify_lindstrom_turk", mesh, edges_removed=args.share),
                           args.repeat)
        w2, c2, qd = _time(lambda: apply_attack("simplify", mesh, edges_removed=args.share), args.repeat)
        cg = _cgal(args.cgal, mesh, args.share, args.cache)
        print(f"{mesh.name:>12} {mesh.n_vertices:>9} {e0:>8} | {w1:7.2f} / {c1:5.2f} ({len(lt.edges_unique):>6} e) "
              f"| {w2:7.2f} / {c2:5.2f} ({len(qd.edges_unique):>6} e) | {cg}")


if __name__ == "__main__":
    main()
