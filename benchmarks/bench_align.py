"""Time of the extraction's refined alignment (``watermark.align.refine_alignment``, issue 27 item 3).

    python benchmarks/bench_align.py [MODEL] [--attacks simplify,subdivide_midpoint,subdivide_loop]
        [--repeat 3] [--compare REV] [--turns 2]

For every attack (defaults: 50 % quadric simplification, midpoint and Loop subdivision, seed 1)
of MODEL (default: the benchmark's Bunny, else ``pymeshlab:bunny``): the coarse alignment
``align_to_original``, then ``refine_alignment`` of every second original vertex against the
attacked copy, one thread, the best of ``--repeat`` calls. Printed per attack: faces, the best
time, and the SHA-256 of the refined matrix's bytes (the same prefix in two revisions: the same
matrix). ``--compare REV`` runs the same in turns with revision REV's code
(``benchmarks/revision.py``) and the working tree's, and says whether the matrices agree.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import revision  # noqa: E402

DEFAULT_MODEL = revision.ROOT.parent / "shared" / "models" / "bunny_holefilled_34835v_69666f_pmpdata.off"
ATTACKS = {"simplify": {"edges_removed": 0.5}, "subdivide_midpoint": {}, "subdivide_loop": {}}


def child(args) -> dict:
    """In this process's code: {attack: [faces, best seconds, matrix hash]}."""
    os.environ["IGL_NUM_THREADS"] = "1"
    from attacks import apply_attack
    from watermark import align
    from watermark.mesh import load_mesh

    mesh = load_mesh(args.model if Path(args.model).is_file() or ":" in args.model else "pymeshlab:bunny")
    out = {}
    for name in args.attacks.split(","):
        tested = apply_attack(name, mesh, 1, **ATTACKS.get(name, {}))
        coarse = align.align_to_original(tested, mesh, "icp")
        points = mesh.vertices[::2]
        align.refine_alignment(tested, coarse, points)  # compiled kernels loaded
        best = float("inf")
        for _ in range(args.repeat):
            t = time.perf_counter()
            matrix = align.refine_alignment(tested, coarse, points)
            best = min(best, time.perf_counter() - t)
        out[name] = [tested.n_faces, best, hashlib.sha256(matrix.tobytes()).hexdigest()[:12]]
    return out


def main(argv=None) -> None:
    argv = sys.argv[1:] if argv is None else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("model", nargs="?", default=str(DEFAULT_MODEL))
    ap.add_argument("--attacks", default=",".join(ATTACKS))
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--compare", metavar="REV", help="REV's code against the working tree's, in turns")
    ap.add_argument("--turns", type=int, default=2)
    ap.add_argument("--child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(args)))
        return
    child_args = [a for a in argv if a != "--compare" and a != args.compare] + ["--child"]
    runs = {}
    with revision.checkout(args.compare) if args.compare else _no_checkout() as (tree, commit):
        names = ([f"{args.compare} ({commit})"] if args.compare else []) + ["working tree"]
        paths = ([tree] if args.compare else []) + [None]
        for turn in range(args.turns if args.compare else 1):
            for name, path in zip(names, paths):
                got = revision.run_child(__file__, child_args, path)
                for attack, (faces, best, sha) in got.items():
                    keep = runs.setdefault(name, {}).get(attack)
                    runs[name][attack] = [faces, min(best, keep[1]) if keep else best, sha]
                    print(f"  turn {turn + 1}, {name}: {attack} ({faces} faces) {best:.3f} s, matrix {sha} "
                          f"(load {os.getloadavg()[0]:.2f})", flush=True)
    for attack in args.attacks.split(","):
        line = "; ".join(f"{name} {runs[name][attack][1]:.3f} s" for name in names)
        shas = {runs[name][attack][2] for name in names}
        ratio = f"; ratio {runs[names[0]][attack][1] / runs[names[-1]][attack][1]:.2f}x" if args.compare else ""
        same = f"; the same matrix: {'yes' if len(shas) == 1 else 'NO'}" if args.compare else ""
        print(f"refine_alignment, {attack}: {line}{ratio}{same}")


class _no_checkout:
    def __enter__(self):
        return None, None

    def __exit__(self, *exc):
        return False


if __name__ == "__main__":
    main()
