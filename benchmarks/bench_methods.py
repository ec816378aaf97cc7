"""Embed and extract time and peak memory of the watermarking methods, per model, one process each.

    /work/venv/bin/python benchmarks/bench_methods.py [--models bunny,igea,torus1m] \
        [--methods average_normal,cho2007_mean] [--repeat 5] [--rounds 1] [--json out.json]

Models: ``bunny`` = ../shared/models/bunny_holefilled_34835v_69666f_pmpdata.off (34,835 vertices),
``igea`` = ../shared/models/igea_134345v_268686f_derived_from_tristrips.ply (134,345 vertices),
``torus1m`` = a synthetic bumpy torus of 1000 x 1000 = 1,000,000 vertices and 2,000,000 faces
(:func:`bumpy_torus`: closed, valence 6 everywhere, radius modulated by a sine bump and 0.2 % noise
so that sin(beta) is nowhere zero), or any mesh path / built-in name (``pymeshlab:bunny``).

Every (model, method) runs in a fresh Python process (``--worker``), so that its peak resident
memory (``resource.getrusage(RUSAGE_SELF).ru_maxrss``) is its own; the process also reports its
resident memory after loading (the baseline the peak includes: interpreter, numpy/scipy, mesh).
Timings, each the best of ``--repeat`` calls with the method's defaults:

- ``embed``: ``method.embed(mesh, key)`` on a fresh :class:`Mesh` each call (nothing cached: the
  topology, normals and areas are part of the time);
- ``embed_warm``: a second embed on the same Mesh object (the sweep runner's case: every key and
  method setting of a model embeds the same cached original, whose topology is then cached);
- ``extract``: ``method.extract(watermarked, record, original)``, the watermarked mesh itself (same
  connectivity: index correspondence, the case of every attack that keeps the vertices);
- ``check``: the self-check that ``meshmark embed`` and the sweep run after every embedding
  (``watermark.selfcheck.check_embedding``, storage float32: one rounding and one extraction; the
  embed figures above do not include it);
- ``tracemalloc`` peaks of one cold embed and one extract (a separate pass: tracing slows the
  code, so these calls are not timed).

With ``--rounds R`` every (model, method) runs in R processes, round after round, and the table
keeps the best time and the largest memory of them. The load average (``os.getloadavg``, range
over the rounds) is printed with every figure: the machine is shared.
"""
from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SHARED = ROOT.parent / "shared" / "models"
MODELS = {
    "bunny": str(SHARED / "bunny_holefilled_34835v_69666f_pmpdata.off"),
    "igea": str(SHARED / "igea_134345v_268686f_derived_from_tristrips.ply"),
    "torus1m": "synthetic:torus:1000x1000",
}
DEFAULT_METHODS = ("average_normal", "cho2007_mean")
KEY = 2024


def bumpy_torus(nu: int = 1000, nv: int = 1000, seed: int = 0, major: float = 1.0, minor: float = 0.35):
    """A closed torus grid of ``nu * nv`` vertices and ``2 nu nv`` faces with a bumpy, noisy radius."""
    from watermark.mesh import Mesh

    u = np.arange(nu) * (2 * np.pi / nu)
    v = np.arange(nv) * (2 * np.pi / nv)
    uu, vv = np.meshgrid(u, v, indexing="ij")
    rng = np.random.default_rng(seed)
    r = minor * (1 + 0.08 * np.sin(7 * uu) * np.sin(5 * vv) + 0.002 * rng.standard_normal(uu.shape))
    ring = major + r * np.cos(vv)
    verts = np.c_[(ring * np.cos(uu)).ravel(), (ring * np.sin(uu)).ravel(), (r * np.sin(vv)).ravel()]
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a = i * nv + j
    b = ((i + 1) % nu) * nv + j
    c = ((i + 1) % nu) * nv + (j + 1) % nv
    d = i * nv + (j + 1) % nv
    faces = np.r_[np.c_[a.ravel(), b.ravel(), c.ravel()], np.c_[a.ravel(), c.ravel(), d.ravel()]]
    return Mesh(verts, faces, f"bumpy_torus_{nu}x{nv}")


def load_model(spec: str):
    from watermark.mesh import load_mesh

    if spec.startswith("synthetic:torus:"):
        nu, nv = (int(x) for x in spec.rsplit(":", 1)[1].split("x"))
        return bumpy_torus(nu, nv)
    return load_mesh(spec)


def _rss_mib() -> float:
    """Current resident set size (Linux /proc), MiB."""
    try:
        with open("/proc/self/statm") as fh:
            return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20
    except OSError:
        return float("nan")


def _best(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def worker(spec: str, method_name: str, repeat: int) -> dict:
    import tracemalloc

    from watermark.base import get_method
    from watermark.mesh import Mesh

    base = load_model(spec)
    method = get_method(method_name)
    rss_loaded = _rss_mib()
    load0 = os.getloadavg()[0]

    def fresh():
        return Mesh(base.vertices, base.faces, base.name)

    t_embed, (wm, record) = _best(lambda: method.embed(fresh(), KEY), repeat)
    warm_mesh = fresh()
    method.embed(warm_mesh, KEY)
    t_warm, _ = _best(lambda: method.embed(warm_mesh, KEY), repeat)
    original = fresh()
    method.extract(wm, record, original)  # the original's cached properties, as in a sweep
    t_extract, res = _best(lambda: method.extract(wm, record, original), repeat)
    from watermark.selfcheck import check_embedding

    t_check, _ = _best(lambda: check_embedding(method, original, wm, record, "float32"), repeat)
    peak_rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # KiB on Linux
    load1 = os.getloadavg()[0]

    tracemalloc.start()
    method.embed(fresh(), KEY)
    embed_peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.reset_peak()
    method.extract(wm, record, original)
    extract_peak = tracemalloc.get_traced_memory()[1] / 2**20
    tracemalloc.stop()
    return {
        "model": base.name, "spec": spec, "method": method_name,
        "n_vertices": base.n_vertices, "n_faces": base.n_faces,
        "embed_s": t_embed, "embed_warm_s": t_warm, "extract_s": t_extract, "check_s": t_check, "rho": float(res.rho),
        "rss_loaded_mib": rss_loaded, "peak_rss_mib": peak_rss,
        "tracemalloc_embed_mib": embed_peak, "tracemalloc_extract_mib": extract_peak,
        "loadavg_start": load0, "loadavg_end": load1, "repeat": repeat,
    }


def run_one(spec: str, method: str, repeat: int) -> dict:
    cmd = [sys.executable, __file__, "--worker", spec, method, "--repeat", str(repeat)]
    out = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    if out.returncode != 0:
        return {"spec": spec, "method": method, "error": out.stderr.strip().splitlines()[-1:]}
    return json.loads(out.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", default="bunny,igea,torus1m",
                    help=f"comma-separated: {', '.join(MODELS)}, or mesh paths / built-in names")
    ap.add_argument("--methods", default=",".join(DEFAULT_METHODS))
    ap.add_argument("--repeat", type=int, default=5, help="calls per figure in one process (the best is kept)")
    ap.add_argument("--rounds", type=int, default=1,
                    help="processes per (model, method), interleaved; each time the best, each memory the largest")
    ap.add_argument("--json", help="also write the rows as JSON here")
    ap.add_argument("--worker", nargs=2, metavar=("SPEC", "METHOD"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        print(json.dumps(worker(args.worker[0], args.worker[1], args.repeat)))
        return 0

    specs = [(MODELS.get(name, name), method) for name in args.models.split(",")
             for method in args.methods.split(",")]
    runs: dict[tuple, list[dict]] = {k: [] for k in specs}
    for rnd in range(args.rounds):  # rounds interleave the models: a burst of load hits one round
        for spec, method in specs:
            r = run_one(spec, method, args.repeat)
            runs[(spec, method)].append(r)
            if args.rounds > 1:
                print(f"  round {rnd + 1}: {r.get('model', spec)[:40]} {method}: "
                      + (f"embed {r['embed_s']:.4f} s, extract {r['extract_s']:.4f} s, load average "
                         f"{r['loadavg_start']:.2f}" if "error" not in r else f"ERROR {r['error']}"), flush=True)
    print(f"{'model':>40} {'method':>15} {'vertices':>9} {'embed s':>8} {'warm s':>7} {'extract s':>9} "
          f"{'check s':>8} {'peak RSS':>9} {'(loaded)':>9} {'tm embed':>9} {'tm extr':>8}  load avg")
    rows = []
    for (spec, method), rs in runs.items():
        good = [r for r in rs if "error" not in r]
        if not good:
            rows.append(rs[-1])
            print(f"{spec[-40:]:>40} {method:>15} ERROR {rs[-1]['error']}")
            continue
        r = dict(good[0])
        for k in ("embed_s", "embed_warm_s", "extract_s", "check_s"):
            r[k] = min(x[k] for x in good)  # best of every call of every round
        for k in ("peak_rss_mib", "rss_loaded_mib", "tracemalloc_embed_mib", "tracemalloc_extract_mib"):
            r[k] = max(x[k] for x in good)
        r["loadavg_start"] = min(x["loadavg_start"] for x in good)
        r["loadavg_end"] = max(x["loadavg_end"] for x in good)
        r["rounds"] = len(good)
        rows.append(r)
        print(f"{r['model'][:40]:>40} {method:>15} {r['n_vertices']:>9} {r['embed_s']:>8.4f} "
              f"{r['embed_warm_s']:>7.4f} {r['extract_s']:>9.4f} "
              f"{r['check_s']:>8.4f} {r['peak_rss_mib']:>7.0f}Mi "
              f"{r['rss_loaded_mib']:>7.0f}Mi {r['tracemalloc_embed_mib']:>7.0f}Mi "
              f"{r['tracemalloc_extract_mib']:>6.0f}Mi  {r['loadavg_start']:.2f}-{r['loadavg_end']:.2f}",
              flush=True)
    ok = [r for r in rows if "error" not in r]
    for method in args.methods.split(","):
        mine = [r for r in ok if r["method"] == method]
        if len(mine) < 2:
            continue
        ref = mine[0]
        for r in mine[1:]:
            size = r["n_vertices"] / ref["n_vertices"]
            print(f"{method}: {r['model']} / {ref['model']}: {size:.1f}x the vertices, embed "
                  f"{r['embed_s'] / ref['embed_s']:.1f}x, extract {r['extract_s'] / ref['extract_s']:.1f}x")
    if args.json:
        Path(args.json).write_text(json.dumps(rows, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
