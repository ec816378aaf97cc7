"""Speed benchmark of bench.metrics.msdm2: seconds per direction and peak memory.

Each model is compared with a noisy copy of itself (uniform noise of 0.1 % of the mean distance to
the centroid, the Wang et al. 2010 definition, fixed seed); both directions are timed (best of
``--repeat`` runs). Every model runs in a fresh subprocess so that its peak RSS is its own.

    /work/venv/bin/python benchmarks/bench_msdm2.py [--repeat 3] [--models a.off b.off ...]

``--compare REV`` (e.g. ``main``) times instead the call a sweep makes (``bench.metrics.measure``
during a strength calibration: ``msdm2(X, Y, prep_y=prep)``, symmetric, the reference ``Y``
prepared once and kept, a new ``X`` every call) with git revision REV's code and the working
tree's, in turns, each in a fresh process (``benchmarks/revision.py``): the first call of a
process is untimed (compilation, the reference's preparation), then ``--calls`` calls on noisy
copies (uniform noise of 0.1 % of the mean distance to the centroid, seeds 1, 2, ...). Prints
every turn's best and median seconds per call, the ratio, and whether every global and local
value is identical bit for bit (sha256 of the arrays). ``--models`` names one model for it
(default the Bunny).

    /work/venv/bin/python benchmarks/bench_msdm2.py --compare main [--calls 4] [--repeat 2]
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

ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = ROOT.parent / "shared" / "models"
DEFAULT_MODELS = [
    ("Bimba", "bimba_8857v_17710f_mepp2.off", 0.4),
    ("Bunny", "bunny_holefilled_34835v_69666f_pmpdata.off", 2.4),
    ("Dragon", "dragon_50000v_100000f_h005.off", None),
]


def _peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # KiB on Linux


def run_one(path: str, repeat: int) -> dict:
    import numpy as np

    sys.path.insert(0, str(ROOT))
    from bench.metrics import msdm2 as M
    from watermark.mesh import load_mesh

    m = load_mesh(path)
    v, f = m.vertices, m.faces
    rng = np.random.default_rng(12345)
    dbar = np.linalg.norm(v - v.mean(axis=0), axis=1).mean()
    vn = v + rng.uniform(-1e-3 * dbar, 1e-3 * dbar, v.shape)
    import igl  # noqa: F401  (import cost out of the timing)

    base_rss = _peak_rss_mb()
    out = {"n_vertices": int(len(v)), "n_faces": int(len(f))}
    for name, args in (("deg_to_orig", (vn, f, v, f)), ("orig_to_deg", (v, f, vn, f))):
        walls, cpus = [], []
        for _ in range(repeat):
            t0, c0 = time.perf_counter(), time.process_time()
            value, _ = M.msdm2_directed(*args)
            walls.append(time.perf_counter() - t0)
            cpus.append(time.process_time() - c0)
        out[name] = {"value": value, "wall_s": min(walls), "cpu_s": min(cpus)}
    out["peak_rss_mb"] = _peak_rss_mb()
    out["rss_before_mb"] = base_rss
    return out


def _noisy(v, seed):
    import numpy as np

    rng = np.random.default_rng(seed)
    dbar = np.linalg.norm(v - v.mean(axis=0), axis=1).mean()
    return v + rng.uniform(-1e-3 * dbar, 1e-3 * dbar, v.shape)


def calls_child(spec: dict) -> dict:
    """``spec['calls']`` sweep-like calls (see the module docstring) with the code on ``sys.path``."""
    import hashlib

    import numpy as np

    from bench.metrics import msdm2 as M
    from watermark.mesh import load_mesh_as_given

    m = load_mesh_as_given(spec["model"])
    v, f = m.vertices, m.faces
    prep = M.prepare(v, f)
    M.msdm2(_noisy(v, 0), f, v, f, prep_y=prep)  # compiles, prepares the reference
    walls, cpus, digest, values = [], [], hashlib.sha256(), []
    for k in range(1, spec["calls"] + 1):
        x = _noisy(v, k)
        t, c = time.perf_counter(), time.process_time()
        r = M.msdm2(x, f, v, f, prep_y=prep)
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
        values.append(r["msdm2"])
        for key in ("local_x", "local_y", "local_x_copies", "local_y_copies"):
            digest.update(np.ascontiguousarray(r[key]).tobytes())
        digest.update(np.array([r["msdm2"], r["x_to_y"], r["y_to_x"]]).tobytes())
    return {"walls": walls, "cpus": cpus, "values": values, "digest": digest.hexdigest(), "load": os.getloadavg()[0]}


def compare(rev: str, model: str, calls: int, repeat: int) -> None:
    import numpy as np

    from revision import checkout, run_child

    print(f"msdm2 per sweep call, {Path(model).name}: {calls} calls a turn, {repeat} turns each; "
          f"load average {os.getloadavg()[0]:.2f}", flush=True)
    spec = {"model": model, "calls": calls}
    with checkout(rev) as (tree, commit):
        best, cpu, out = {}, {}, {}
        for i in range(repeat):
            for label, path in ((f"{rev} ({commit})", tree), ("working tree", ROOT)):
                r = run_child(__file__, ["--child", json.dumps(spec)], path)
                out.setdefault(label, r)
                print(f"  turn {i + 1}, {label}: best {min(r['walls']):.3f} s, median "
                      f"{float(np.median(r['walls'])):.3f} s a call; CPU best {min(r['cpus']):.3f} s "
                      f"(load {r['load']:.2f})", flush=True)
                best[label] = min(best.get(label, np.inf), min(r["walls"]))
                cpu[label] = min(cpu.get(label, np.inf), min(r["cpus"]))
    (old_label, old), (new_label, new) = best.items()
    same = out[old_label]["digest"] == out[new_label]["digest"]
    print(f"  {old_label}: {old:.3f} s; working tree: {new:.3f} s; ratio {old / new:.2f}x (best call of each); "
          f"CPU {cpu[old_label]:.3f} s / {cpu[new_label]:.3f} s = {cpu[old_label] / cpu[new_label]:.2f}x")
    print(f"  every global and local value identical: {'yes' if same else 'NO'} "
          f"(msdm2 of the calls: {', '.join(f'{x:.6f}' for x in out[new_label]['values'])})")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--models", nargs="*", help="mesh files (default: Bimba, Bunny, Dragon)")
    ap.add_argument("--compare", metavar="REV", help="sweep-like calls, REV's code against the working tree's")
    ap.add_argument("--calls", type=int, default=4, help="timed calls a turn with --compare")
    ap.add_argument("--_child", help=argparse.SUPPRESS)
    ap.add_argument("--child", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(calls_child(json.loads(args.child))))
        return 0
    if args.compare:
        compare(args.compare, (args.models or [str(MODELS_DIR / DEFAULT_MODELS[1][1])])[0], args.calls, args.repeat)
        return 0
    if args._child:
        print(json.dumps(run_one(args._child, args.repeat)))
        return 0

    if args.models:
        models = [(Path(p).stem, p, None) for p in args.models]
    else:
        models = [(name, str(MODELS_DIR / fn), ref) for name, fn, ref in DEFAULT_MODELS]
    missing = [p for _, p, _ in models if not Path(p).is_file()]
    if missing:
        print(f"missing model files: {missing}", file=sys.stderr)
        return 2

    print(f"msdm2 benchmark: {os.cpu_count()} cores, load average "
          f"{' '.join(f'{x:.2f}' for x in os.getloadavg())}, best of {args.repeat}")
    hdr = (f"{'model':8s} {'vertices':>8s} {'direction':12s} {'value':>9s} {'wall s':>7s} "
           f"{'cpu s':>7s} {'MEPP2 s':>8s} {'peak RSS MB':>11s} {'(+ over loaded)':>15s}")
    print(hdr)
    print("-" * len(hdr))
    for name, path, ref in models:
        cp = subprocess.run([sys.executable, __file__, "--_child", path, "--repeat", str(args.repeat)],
                            capture_output=True, text=True, check=True)
        r = json.loads(cp.stdout.strip().splitlines()[-1])
        for d in ("deg_to_orig", "orig_to_deg"):
            x = r[d]
            refs = f"{ref:8.1f}" if ref is not None else f"{'-':>8s}"
            mem = (f"{r['peak_rss_mb']:11.0f} {r['peak_rss_mb'] - r['rss_before_mb']:+15.0f}"
                   if d == "deg_to_orig" else "")
            print(f"{name:8s} {r['n_vertices']:8d} {d:12s} {x['value']:9.5f} {x['wall_s']:7.2f} "
                  f"{x['cpu_s']:7.2f} {refs} {mem}")
    print("(single-threaded; MEPP2 s: the reference's wall time per direction on a 2-core machine; "
          "peak RSS of a fresh process per model)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
