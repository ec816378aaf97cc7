"""Speed of bench.metrics.msdm (MSDM 2006, MEPP v1): seconds per pair, after a warm-up call.

Each model is compared with a copy under uniform noise of 0.1 % of d̄ (a watermark-sized change:
the two windows hold the same samples, the covariance pairing is cheap) and with its 9-bit
quantization (windows of different sizes: the pairing tests 4 |n1 - n2| samples per sample).

    .venv/bin/python benchmarks/bench_msdm.py [--models a.off b.off ...]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
MODELS_DIR = ROOT.parent / "shared" / "models"
DEFAULT_MODELS = ["venus_jigsaw_remesh_14303v_28602f.stl", "bunny_holefilled_34835v_69666f_pmpdata.off",
                  "dragon_50000v_100000f_h005.off"]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--models", nargs="*", default=[str(MODELS_DIR / m) for m in DEFAULT_MODELS])
    args = ap.parse_args()
    sys.path.insert(0, str(ROOT))
    from attacks import apply_attack
    from bench.metrics.msdm import msdm
    from watermark.mesh import load_mesh

    for path in args.models:
        m = load_mesh(path)
        msdm(m.vertices[:], m.faces, m.vertices, m.faces)  # warm-up (numba compilation, caches)
        for label, attack, level in (("noise 0.1 %", "noise_uniform", {"amplitude": 0.001}),
                                     ("quantize 9 bits", "quantize", {"bits": 9})):
            a = apply_attack(attack, m, 1, **level)
            t0 = time.perf_counter()
            value = msdm(m.vertices, m.faces, a.vertices, a.faces)["msdm"]
            print(f"{Path(path).name:48s} {m.n_vertices:7d} v  {label:16s} msdm {value:.4f}  "
                  f"{time.perf_counter() - t0:6.2f} s", flush=True)


if __name__ == "__main__":
    main()
