"""Issue 14: every built-in method reads the same after any similarity transform and the file attack.

Extreme transforms on the cow (2,903 vertices): a factor of 1e-3 and 1e3, a half turn, offsets of
1e5 model units (about 1e5 times the cow's size: coordinates that large once made
``wang2011_moments``' second moments cancel), the benchmark's random similarity, renumbering, and
a float64 PLY/OBJ/OFF round trip. The expectation is the mark's own reading without any attack:
no bit changes (for Cho 2007 at 64 bits some keys leave a sparse extreme bin unmarked on the cow,
which the sweep's self-check refuses; the transforms must not change even that reading).
"""
from __future__ import annotations

import numpy as np
import pytest

from attacks import apply_attack
from watermark.base import get_method
from watermark.mesh import load_mesh, load_mesh_as_given, save_mesh

METHODS = ["average_normal", "cho2007_mean", "cho2007_variance", "ohbuchi2002_spectral", "wang2011_moments"]
TRANSFORMS = [
    dict(factor=1e-3, axis=[0.3, -0.2, 0.9], degrees=179.9, offset=[1e3, -2e3, 5e2]),
    dict(factor=1e3, axis=[1.0, 0.0, 0.0], degrees=-90.0, offset=[0.0, 0.0, 0.0]),
    dict(factor=0.37, axis=[0.1, 0.7, -0.7], degrees=33.3, offset=[1e5, 1e5, -1e5]),
    dict(factor=2.5, axis=[0.0, 0.0, 1.0], degrees=180.0, offset=[-7.5, 3.25, 0.125]),
]


@pytest.fixture(scope="module")
def cow():
    return load_mesh("pymeshlab:cow")


@pytest.mark.parametrize("name", METHODS)
@pytest.mark.slow
def test_no_bit_changes_under_similarity_reorder_and_files(name, cow, tmp_path):
    method = get_method(name)
    wm, record = method.embed(cow, 7, n_bits=64)
    clean = method.extract(wm, record, cow)
    tested = [apply_attack("similarity", wm, seed) for seed in (11, 12)]
    tested += [apply_attack("similarity", wm, 0, units="absolute", **t) for t in TRANSFORMS]
    tested.append(apply_attack("reorder", wm, 5))
    for ext in (".ply", ".obj", ".off"):
        save_mesh(wm, tmp_path / f"wm{ext}")
        tested.append(load_mesh_as_given(tmp_path / f"wm{ext}"))
    for i, mesh in enumerate(tested):
        res = method.extract(mesh, record, cow)
        assert np.array_equal(res.bits, clean.bits), (name, i, res.rho, res.ber)
    if name not in ("cho2007_mean", "cho2007_variance"):
        assert clean.ber == 0 and clean.rho == 1.0
