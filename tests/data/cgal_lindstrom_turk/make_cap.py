"""Writes cap.off: a bumpy open cap (one border loop) for the CGAL Lindstrom-Turk comparison.

An icosphere (trimesh, 3 subdivisions), its vertices moved radially by
r = 1 + 0.08 sin(3x) cos(2y) + 0.05 z, the faces whose centroid has z > -0.35 kept.
Run from the repository root: .venv/bin/python tests/data/cgal_lindstrom_turk/make_cap.py
"""
from pathlib import Path

import numpy as np
import trimesh

ico = trimesh.creation.icosphere(subdivisions=3)
v = np.asarray(ico.vertices, dtype=np.float64)
f = np.asarray(ico.faces, dtype=np.int64)
r = 1.0 + 0.08 * np.sin(3 * v[:, 0]) * np.cos(2 * v[:, 1]) + 0.05 * v[:, 2]
v = v * r[:, None]
f = f[v[f].mean(axis=1)[:, 2] > -0.35]
used = np.unique(f)
remap = np.full(len(v), -1)
remap[used] = np.arange(len(used))
v, f = v[used], remap[f]
out = Path(__file__).with_name("cap.off")
with open(out, "w") as fh:
    fh.write(f"OFF\n{len(v)} {len(f)} 0\n")
    np.savetxt(fh, v, fmt="%.17g")
    np.savetxt(fh, np.c_[np.full(len(f), 3), f], fmt="%d")
print(out, len(v), "vertices", len(f), "faces")
