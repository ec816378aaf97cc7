"""Tests of ``ohbuchi2002_spectral`` (mesh-spectral spread spectrum, non-blind).

Independent expectations: the Kirchhoff matrix and its spectrum are rebuilt here from the faces
with dense numpy (``np.linalg.eigh``), the displacement energy follows from Parseval's identity
(orthonormal eigenvectors), and wrong keys are checked against the binomial spread of a fair coin.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from attacks import apply_attack
from conftest import SIMILARITIES, shared_path
from watermark.base import get_method, payload_from_key
from watermark.errors import ParameterError
from watermark.mesh import Mesh, load_mesh
from watermark.ohbuchi2002 import partition

NAME = "ohbuchi2002_spectral"
VENUS = ("models", "venus_jigsaw_remesh_14303v_28602f.stl")


@pytest.fixture(scope="module")
def method():
    return get_method(NAME)


#: a small mesh and setting for the tests that need no full model: the cow simplified to 726
#: vertices (irregular connectivity: no symmetric graph, so no degenerate Kirchhoff spectrum), 4 patches
SMALL = {"n_bits": 16, "chip_rate": 8, "patch_size": 200}


@pytest.fixture(scope="module")
def small(cow):
    m = apply_attack("simplify", cow, seed=0, edges_removed=0.75)
    return Mesh(m.vertices, m.faces, "small_cow")


@pytest.fixture(scope="module")
def marked(method, cow, small):
    """Watermarked bunny, cow, small mesh and (when ../shared is there) Venus, with their records."""
    out = {}

    def get(which):
        if which not in out:
            if which == "venus":
                mesh = load_mesh(shared_path(*VENUS))
            else:
                mesh = {"cow": cow, "small": small}.get(which) or load_mesh(f"pymeshlab:{which}")
            wm, rec = method.embed(mesh, 3, **(SMALL if which == "small" else {}))
            out[which] = (mesh, wm, rec)
        return out[which]

    return get


def test_registered_non_blind_with_float_strength(method):
    assert method.blind is False
    alpha = {p.name: p for p in method.params}["alpha"]
    assert alpha.kind == "float"


@pytest.mark.slow
def test_record_is_small_json_and_complete(marked):
    mesh, _, rec = marked("bunny")
    text = json.dumps(rec)
    assert len(text) < 4000  # no per-vertex arrays
    back = json.loads(text)
    assert back["method"] == NAME and back["key"] == 3
    assert back["payload"] == payload_from_key(3, 64).tolist()
    assert back["original"]["sha256"] == mesh.sha256
    assert back["params"]["alpha"] == 0.001


@pytest.mark.slow
def test_displacement_lies_in_the_low_spectrum_of_every_patch(marked, method):
    """R3: X' - X is the same on x, y, z and, per patch, a combination of eigenvectors 1..n_coeffs of
    K_p = D_p - A_p (rebuilt here densely), with no constant (patch-mean) part."""
    mesh, wm, rec = marked("small")
    d = wm.vertices - mesh.vertices
    tol = 1e-12 * mesh.bbox_diagonal  # (X + d) - X rounds differently per coordinate
    assert np.allclose(d[:, 0], d[:, 1], rtol=0, atol=tol) and np.allclose(d[:, 0], d[:, 2], rtol=0, atol=tol)
    label = partition(mesh, rec["params"]["patch_size"])
    n_p = label.max() + 1
    n_coeffs = int(np.ceil(SMALL["n_bits"] * SMALL["chip_rate"] / n_p))
    assert np.bincount(label).min() > n_coeffs  # every patch holds the whole band here
    e = mesh.edges_unique
    for p in range(n_p):
        ids = np.flatnonzero(label == p)
        local = -np.ones(mesh.n_vertices, dtype=int)
        local[ids] = np.arange(len(ids))
        inside = (local[e[:, 0]] >= 0) & (local[e[:, 1]] >= 0)
        a = np.zeros((len(ids), len(ids)))
        a[local[e[inside, 0]], local[e[inside, 1]]] = 1
        a = a + a.T
        k = np.diag(a.sum(axis=1)) - a
        _, vecs = np.linalg.eigh(k)
        x = d[ids, 0]
        coeff = vecs.T @ x
        assert abs(coeff[0]) < 1e-9 * np.linalg.norm(x)            # patch mean untouched
        assert np.linalg.norm(coeff[n_coeffs + 1:]) < 1e-6 * np.linalg.norm(x)  # nothing above the band


def test_displacement_energy_is_parseval(marked):
    """Orthonormal eigenvectors: sum_v d_v^2 = n_slots (alpha x diagonal)^2 per coordinate."""
    mesh, wm, rec = marked("bunny")
    p = rec["params"]
    d = (wm.vertices - mesh.vertices)[:, 0]
    expected = p["n_bits"] * p["chip_rate"] * (p["alpha"] * mesh.bbox_diagonal) ** 2
    assert float(d @ d) == pytest.approx(expected, rel=1e-6)


@pytest.mark.parametrize("which", ["bunny", "cow", "venus", "small"])
@pytest.mark.slow
def test_ber_zero_without_attack_and_after_similarities_and_reorder(which, marked, method):
    mesh, wm, rec = marked(which)
    for seed, (name, kw) in enumerate([("none", {})] + SIMILARITIES):
        tested = apply_attack(name, wm, seed=seed, **kw)
        r = method.extract(tested, rec, mesh)
        assert (r.ber, r.rho) == (0.0, 1.0), (which, name, kw, r)
        assert r.bits == rec["payload"]


def test_reorder_is_resynchronised_exactly(marked, method):
    mesh, wm, rec = marked("cow")
    r = method.extract(apply_attack("reorder", wm, seed=5), rec, mesh)
    assert r.extra["resample"] == "permutation" and r.ber == 0.0


def test_wrong_keys_read_about_half_the_bits(marked, method):
    mesh, wm, rec = marked("bunny")
    bers = [method.extract(wm, {**rec, "key": k}, mesh).ber for k in range(100, 110)]
    # 640 fair coin flips: mean 0.5, sd 0.02; 0.5 +- 0.1 is 5 sd
    assert abs(np.mean(bers) - 0.5) < 0.1
    assert max(bers) < 0.85 and min(bers) > 0.15


def test_noise_degrades_ber_monotonically_over_keys(method, cow):
    levels = [0.0, 0.01, 0.03, 0.1]
    ber = np.zeros((3, len(levels)))
    for i, key in enumerate((11, 12, 13)):
        wm, rec = method.embed(cow, key)
        for j, a in enumerate(levels):
            ber[i, j] = method.extract(apply_attack("noise_uniform", wm, seed=100 + key, amplitude=a), rec, cow).ber
    mean = ber.mean(axis=0)
    assert mean[0] == 0.0
    assert np.all(np.diff(mean) >= -0.03), mean
    assert mean[-1] > 0.2 and mean[-1] > mean[1] + 0.15, mean


def test_explicit_payload_round_trips(method, small):
    payload = [1, 0, 0, 1] * 4
    wm, rec = method.embed(small, 9, payload=payload, **SMALL)
    assert rec["payload"] == payload
    r = method.extract(apply_attack("rotate", wm, seed=1), rec, small)
    assert r.bits == payload and r.ber == 0.0


def test_simplification_is_survived_through_resampling(marked, method):
    mesh, wm, rec = marked("bunny")
    tested = apply_attack("simplify", wm, seed=0, edges_removed=0.5)
    r = method.extract(tested, rec, mesh)
    assert r.extra["resample"] == "closest"
    assert r.ber <= 0.1


def test_embedding_is_deterministic(method, small):
    a, ra = method.embed(small, 4, **SMALL)
    b, rb = method.embed(Mesh(small.vertices.copy(), small.faces.copy()), 4, **SMALL)  # no cached basis
    assert np.array_equal(a.vertices, b.vertices) and ra == rb


@pytest.mark.parametrize("bad", [{"alpha": 0.0}, {"alpha": -1e-3}, {"n_bits": 0}, {"chip_rate": 0},
                                 {"bit_map": "random"}, {"eigensolver": "lobpcg"}, {"alhpa": 0.1},
                                 {"patch_size": 5}])
def test_bad_parameters_are_refused(method, small, bad):
    with pytest.raises(ParameterError):
        method.embed(small, 1, **bad)


def test_bad_payload_missing_or_wrong_original_are_refused(method, small, marked):
    with pytest.raises(ParameterError):
        method.embed(small, 1, payload=[1, 0, 1], **SMALL)
    mesh, wm, rec = marked("small")
    with pytest.raises(ParameterError, match="non-blind"):
        method.extract(wm, rec)
    with pytest.raises(ParameterError, match="original"):
        method.extract(wm, rec, Mesh(mesh.vertices * 2, mesh.faces))


def test_too_few_coefficient_slots_are_refused_clearly(method, small):
    with pytest.raises(ParameterError, match="slots"):
        method.embed(small, 1, n_bits=64, chip_rate=16, patch_size=200)  # 1024 slots, 726 vertices


def test_a_small_separate_component_carries_fewer_coefficients(method, small):
    """A 4-vertex tetrahedron beside the mesh is its own patch with 3 non-constant vectors: the
    embedding still fits the slots (and reads back) instead of refusing the mesh."""
    tet_v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]) * 0.05 + small.vertices.max(axis=0) + 0.1
    tet_f = np.array([[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]) + small.n_vertices
    mesh = Mesh(np.r_[small.vertices, tet_v], np.r_[small.faces, tet_f], "small_plus_tet")
    wm, rec = method.embed(mesh, 5, **SMALL)
    assert method.extract(apply_attack("rotate", wm, seed=0), rec, mesh).ber == 0.0


@pytest.mark.parametrize("solver", ["eigsh", "dense"])
def test_keyed_bit_map_and_both_solvers_round_trip(method, small, solver):
    wm, rec = method.embed(small, 2, **SMALL, bit_map="keyed", alpha_unit="patch", eigensolver=solver)
    assert method.extract(apply_attack("similarity", wm, seed=2), rec, small).ber == 0.0


def test_eigsh_and_dense_give_the_same_basis(small):
    """The sign convention makes both solvers return the same vectors (no degenerate eigenvalues here)."""
    from watermark.ohbuchi2002 import Basis

    label = partition(small, 200)
    a, b = Basis(small, label, 12, "eigsh"), Basis(small, label, 12, "dense")
    for va, vb in zip(a.vectors, b.vectors):
        assert np.allclose(va, vb, atol=1e-8)
