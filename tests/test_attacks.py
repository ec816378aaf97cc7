"""The attack library: registry contents, parameter checks, determinism, and each attack against an
expectation computed independently of its implementation (small meshes, hand computations)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from attacks import apply_attack, get_attack, list_attacks, validate_attack_params
from watermark.errors import MeshmarkError, ParameterError
from watermark.mesh import Mesh
from watermark.mesh_arrays import drop_unreferenced

EXPECTED = {
    "none": "identity",
    "translate": "similarity",
    "rotate": "similarity",
    "scale": "similarity",
    "similarity": "similarity",
    "reorder": "reordering",
    "noise_uniform": "noise",
    "noise_gaussian": "noise",
    "quantize": "quantization",
    "smooth_laplacian": "smoothing",
    "smooth_taubin": "smoothing",
    "simplify": "simplification",
    "simplify_fast": "simplification",
    "simplify_lindstrom_turk": "simplification",
    "remesh": "remeshing",
    "subdivide_midpoint": "subdivision",
    "subdivide_loop": "subdivision",
    "subdivide_sqrt3": "subdivision",
    "crop": "cropping",
    "chain": "chain",
}


# -- meshes --------------------------------------------------------------------------------------
def _ico(subdivisions=3) -> Mesh:
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    return Mesh(s.vertices, s.faces, f"ico{subdivisions}")


@pytest.fixture(scope="module")
def ico():
    return _ico(3)


@pytest.fixture(scope="module")
def ico4():
    return _ico(4)


@pytest.fixture(scope="module")
def noisy_ico():
    m = _ico(3)
    return m.with_vertices(m.vertices + np.random.default_rng(7).normal(scale=0.01, size=m.vertices.shape))


@pytest.fixture(scope="module")
def open_cap():
    """An icosphere with the cap z > 0.5 removed: one boundary loop."""
    s = trimesh.creation.icosphere(subdivisions=3)
    keep = s.vertices[s.faces][:, :, 2].mean(axis=1) <= 0.5
    m = Mesh(*drop_unreferenced(s.vertices, s.faces[keep]), "cap")
    assert m.boundary_vertices.sum() > 10
    return m


def _pairwise(v: np.ndarray) -> np.ndarray:
    return np.linalg.norm(v[:, None, :] - v[None, :, :], axis=-1)


def _volume(m: Mesh) -> float:
    p = m.vertices[m.faces]
    return float(np.einsum("ij,ij->i", p[:, 0], np.cross(p[:, 1], p[:, 2])).sum() / 6.0)


def _d_bar(v: np.ndarray) -> float:
    c = v.sum(axis=0) / len(v)
    return float(np.mean(np.sqrt(((v - c) ** 2).sum(axis=1))))


def _triangle_set(m: Mesh) -> set:
    """Faces as point triples, each rotated cyclically to start at its smallest point (orientation kept)."""
    out = set()
    for tri in m.vertices[m.faces]:
        pts = [tuple(p) for p in tri]
        k = pts.index(min(pts))
        out.add(tuple(pts[k:] + pts[:k]))
    return out


# -- registry ------------------------------------------------------------------------------------
def test_every_attack_is_registered_with_its_family_and_documented():
    got = {a.name: a for a in list_attacks()}
    assert set(EXPECTED) <= set(got)
    for name, family in EXPECTED.items():
        a = got[name]
        assert a.family == family, name
        assert len(a.doc) > 40, f"{name}: docstring too short"
        for p in a.params:
            assert p.doc, f"{name}.{p.name} has no doc"


# the attacks that know the method need the sweep's AttackerView: tests/test_adversary.py
BLIND = [a for a in list_attacks() if a.knows == "nothing"]
RANDOM = sorted(a.name for a in BLIND if a.random and a.name != "chain")
DETERMINISTIC = sorted(a.name for a in BLIND if not a.random)


@pytest.mark.parametrize("name", RANDOM)
@pytest.mark.slow
def test_random_attack_is_deterministic_for_a_seed_and_varies_with_it(ico, name):
    a = apply_attack(name, ico, seed=3)
    b = apply_attack(name, ico, seed=3)
    c = apply_attack(name, ico, seed=4)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    differs = a.vertices.shape != c.vertices.shape or not np.array_equal(a.vertices, c.vertices)
    differs = differs or a.faces.shape != c.faces.shape or not np.array_equal(a.faces, c.faces)
    assert differs, f"{name}: seeds 3 and 4 gave the same output"


@pytest.mark.parametrize("name", DETERMINISTIC)
@pytest.mark.slow
def test_deterministic_attack_ignores_the_seed(ico, name):
    a = apply_attack(name, ico, seed=0)
    b = apply_attack(name, ico, seed=12345)
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)


@pytest.mark.slow
def test_every_attack_runs_with_its_defaults_and_leaves_the_input_alone(noisy_ico):
    before = noisy_ico.vertices.copy()
    for a in BLIND:
        out = apply_attack(a.name, noisy_ico, seed=1)
        assert out.name == noisy_ico.name
    assert np.array_equal(noisy_ico.vertices, before)


BAD_PARAMS = [
    ("noise_uniform", {"amplitude": -0.001}),
    ("noise_uniform", {"amplitude": 2.0}),
    ("noise_uniform", {"amplitud": 0.001}),
    ("noise_gaussian", {"sigma": -1.0}),
    ("noise_gaussian", {"relative_to": "bbox"}),
    ("quantize", {"bits": 0}),
    ("quantize", {"bits": 9.5}),
    ("smooth_laplacian", {"lambda_": 0.0}),
    ("smooth_laplacian", {"lambda_": 1.5}),
    ("smooth_laplacian", {"iterations": -1}),
    ("smooth_taubin", {"mu": -0.53, "k_pb": 0.1}),
    ("smooth_taubin", {"mu": -0.3}),  # |mu| < lambda
    ("smooth_taubin", {"k_pb": 2.5}),  # >= 1/lambda
    ("simplify", {"edges_removed": 0.5, "faces_removed": 0.5}),
    ("simplify", {"edges_removed": 1.0}),
    ("simplify", {"faces_removed": -0.1}),
    ("simplify_fast", {"faces_removed": 1.0}),
    ("simplify_lindstrom_turk", {"edges_removed": 1.0}),
    ("simplify_lindstrom_turk", {"boundary_weight": -0.5}),
    ("scale", {"factor": 0.0}),
    ("scale", {"center": "middle"}),
    ("rotate", {"axis": "w"}),
    ("rotate", {"axis": [0, 0, 0]}),
    ("rotate", {"axis": [1, 0]}),
    ("rotate", {"degrees": 400.0}),
    ("translate", {"offset": [1, 2]}),
    ("translate", {"offset": [1, "a", 2]}),
    ("similarity", {"offset": [0.1, 0.2]}),
    ("similarity", {"factor": -1.0}),
    ("crop", {"keep": 0.0}),
    ("crop", {"keep": 1.5}),
    ("crop", {"axis": "up"}),
    ("subdivide_sqrt3", {"iterations": 0}),
    ("remesh", {"target_edge": 0.0}),
    ("chain", {"steps": [{"attack": "nosie_uniform"}]}),
    ("chain", {"steps": [{"attack": "noise_uniform", "amplitude": 5.0}]}),
    ("chain", {"steps": [{"amplitude": 0.001}]}),
    ("chain", {"steps": ["noise_uniform"]}),
    ("chain", {"steps": [{"attack": "chain", "steps": [{"attack": "quantize", "bits": 0}]}]}),
]


@pytest.mark.parametrize("name,params", BAD_PARAMS)
def test_bad_parameters_raise_parameter_error_at_validation(ico, name, params):
    with pytest.raises(ParameterError):
        validate_attack_params(name, params)
    with pytest.raises(ParameterError):
        apply_attack(name, ico, seed=0, **params)


def test_cross_parameter_checks_are_idempotent():
    for a in list_attacks():
        full = validate_attack_params(a.name, {})
        assert validate_attack_params(a.name, full) == full, a.name
    steps = [{"attack": "noise_uniform", "amplitude": 0.002}, {"name": "quantize", "params": {"bits": 8}}]
    full = validate_attack_params("chain", {"steps": steps})
    assert validate_attack_params("chain", full) == full


# -- similarity transforms -----------------------------------------------------------------------
def test_identity(ico):
    out = apply_attack("none", ico)
    assert np.array_equal(out.vertices, ico.vertices) and np.array_equal(out.faces, ico.faces)


def test_translate_moves_every_vertex_by_the_offset(ico):
    d = ico.bbox_diagonal
    out = apply_attack("translate", ico, offset=[0.1, -0.2, 0.3])
    np.testing.assert_allclose(out.vertices - ico.vertices, np.tile([0.1 * d, -0.2 * d, 0.3 * d], (ico.n_vertices, 1)))
    out = apply_attack("translate", ico, offset=[1, 2, 3], units="absolute")
    np.testing.assert_allclose(out.vertices - ico.vertices, np.tile([1.0, 2.0, 3.0], (ico.n_vertices, 1)))
    assert np.array_equal(out.faces, ico.faces)


def test_rotate_about_z_by_90_degrees_maps_x_to_y():
    v = np.array([[1.0, 0, 0], [0, 1, 0], [0, 0, 1], [1, 1, 1]])
    m = Mesh(v, [[0, 1, 2], [0, 2, 3]])
    out = apply_attack("rotate", m, axis="z", degrees=90.0)
    np.testing.assert_allclose(out.vertices, [[0, 1, 0], [-1, 0, 0], [0, 0, 1], [-1, 1, 1]], atol=1e-15)


@pytest.mark.parametrize("axis", ["x", [1.0, 2.0, -0.5], "random"])
def test_rotate_is_a_rigid_motion_about_the_origin(ico, axis):
    moved = ico.with_vertices(ico.vertices + [2.0, -1.0, 0.5])
    out = apply_attack("rotate", moved, seed=5, axis=axis, degrees=33.0)
    np.testing.assert_allclose(_pairwise(out.vertices), _pairwise(moved.vertices), atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(out.vertices, axis=1), np.linalg.norm(moved.vertices, axis=1))
    # the map is linear: R recovered by least squares is orthogonal with det +1 and a 33 degree angle
    r, *_ = np.linalg.lstsq(moved.vertices, out.vertices, rcond=None)
    np.testing.assert_allclose(r.T @ r, np.eye(3), atol=1e-12)
    assert np.linalg.det(r) == pytest.approx(1.0)
    assert np.degrees(np.arccos((np.trace(r) - 1) / 2)) == pytest.approx(33.0)


def test_rotate_about_centroid_keeps_the_centroid(ico):
    moved = ico.with_vertices(ico.vertices + [2.0, -1.0, 0.5])
    out = apply_attack("rotate", moved, axis="y", degrees=50.0, center="centroid")
    np.testing.assert_allclose(out.vertices.mean(axis=0), moved.vertices.mean(axis=0), atol=1e-12)
    np.testing.assert_allclose(_pairwise(out.vertices), _pairwise(moved.vertices), atol=1e-12)


def test_scale_multiplies_distances_by_the_factor(ico):
    moved = ico.with_vertices(ico.vertices + [2.0, -1.0, 0.5])
    out = apply_attack("scale", moved, factor=1.009)
    np.testing.assert_allclose(out.vertices, 1.009 * moved.vertices)
    out = apply_attack("scale", moved, factor=0.9, center="centroid")
    np.testing.assert_allclose(_pairwise(out.vertices), 0.9 * _pairwise(moved.vertices), atol=1e-12)
    np.testing.assert_allclose(out.vertices.mean(axis=0), moved.vertices.mean(axis=0), atol=1e-12)


def test_similarity_with_given_values_is_scale_then_rotate_then_translate(ico):
    p = dict(factor=1.5, axis=[0.0, 1.0, 1.0], degrees=-70.0, offset=[0.1, 0.0, -0.2])
    out = apply_attack("similarity", ico, **p)
    by_hand = apply_attack("scale", ico, factor=1.5)
    by_hand = apply_attack("rotate", by_hand, axis=[0.0, 1.0, 1.0], degrees=-70.0)
    by_hand = apply_attack("translate", by_hand, offset=[0.1, 0.0, -0.2], units="absolute")
    np.testing.assert_allclose(
        out.vertices, by_hand.vertices - [0.1, 0.0, -0.2] + np.multiply([0.1, 0.0, -0.2], ico.bbox_diagonal),
        atol=1e-12,
    )


def test_random_similarity_scales_all_distances_by_one_factor(ico):
    for seed in range(5):
        out = apply_attack("similarity", ico, seed=seed)
        d0, d1 = _pairwise(ico.vertices), _pairwise(out.vertices)
        mask = d0 > 0
        ratio = d1[mask] / d0[mask]
        assert np.ptp(ratio) < 1e-9
        assert 0.5 <= ratio[0] <= 2.0
        assert np.array_equal(out.faces, ico.faces)


def test_reorder_keeps_the_triangles_and_changes_the_numbering(ico):
    out = apply_attack("reorder", ico, seed=11)
    assert _triangle_set(out) == _triangle_set(ico)
    assert {tuple(p) for p in out.vertices} == {tuple(p) for p in ico.vertices}
    assert not np.array_equal(out.vertices, ico.vertices)
    assert not np.array_equal(out.faces, ico.faces)
    assert out.n_faces == ico.n_faces


# -- noise and quantization ----------------------------------------------------------------------
def test_uniform_noise_stays_within_its_bound_and_has_the_uniform_spread(ico4):
    amp = 0.003
    level = amp * _d_bar(ico4.vertices)
    out = apply_attack("noise_uniform", ico4, seed=2, amplitude=amp)
    d = (out.vertices - ico4.vertices).ravel()
    assert np.abs(d).max() <= level * (1 + 1e-12)
    assert np.abs(d).max() > 0.99 * level
    assert d.std() == pytest.approx(level / np.sqrt(3), rel=0.03)
    assert abs(d.mean()) < 0.05 * level
    # independent coordinates: correlation between x and y offsets is small
    dd = (out.vertices - ico4.vertices)
    assert abs(np.corrcoef(dd[:, 0], dd[:, 1])[0, 1]) < 0.06


def test_uniform_noise_can_keep_the_boundary(open_cap):
    out = apply_attack("noise_uniform", open_cap, seed=1, amplitude=0.005, fix_boundary=True)
    b = open_cap.boundary_vertices
    assert np.array_equal(out.vertices[b], open_cap.vertices[b])
    assert np.all(out.vertices[~b] != open_cap.vertices[~b])


@pytest.mark.parametrize("relative_to", ["diagonal", "absolute", "mean_distance"])
def test_gaussian_noise_std_matches_sigma(ico4, relative_to):
    unit = {"diagonal": ico4.bbox_diagonal, "absolute": 1.0, "mean_distance": _d_bar(ico4.vertices)}[relative_to]
    out = apply_attack("noise_gaussian", ico4, seed=9, sigma=0.0005, relative_to=relative_to)
    d = (out.vertices - ico4.vertices).ravel()
    assert d.std() == pytest.approx(0.0005 * unit, rel=0.03)
    # Gaussian, not uniform: about 0.3 % beyond 3 sigma, and some beyond 2.5 sigma
    assert 0.005 < np.mean(np.abs(d) > 2.5 * 0.0005 * unit) < 0.03


@pytest.mark.parametrize("bits", [3, 7, 9, 11])
def test_quantized_coordinates_lie_on_the_grid(ico4, bits):
    moved = ico4.with_vertices(ico4.vertices * [1.0, 2.0, 0.5] + [3.0, -1.0, 0.2])
    out = apply_attack("quantize", moved, bits=bits)
    lo, hi = moved.vertices.min(axis=0), moved.vertices.max(axis=0)
    step = (hi - lo) / 2**bits
    k = (out.vertices - lo) / step
    np.testing.assert_allclose(k, np.round(k), atol=1e-6)
    assert k.min() > -1e-6 and k.max() < 2**bits + 1e-6
    err = np.abs(out.vertices - moved.vertices)
    assert np.all(err <= step / 2 * (1 + 1e-9))
    # nearest node: nothing is more than half a step away, and the error is spread over [0, step/2]
    assert err.max(axis=0) == pytest.approx(step / 2, rel=0.05)


def test_quantize_hand_example():
    # x in [0, 1], 1 bit: step 0.5, nodes 0, 0.5, 1; 0.25 is a tie and goes down (MEPP: frac <= step/2)
    v = np.array([[0.0, 0.0, 0.0], [0.25, 1.0, 0.0], [0.3, 0.2, 1.0], [1.0, 0.8, 0.4]])
    m = Mesh(v, [[0, 1, 2], [0, 2, 3], [0, 3, 1], [1, 3, 2]])
    out = apply_attack("quantize", m, bits=1)
    np.testing.assert_allclose(out.vertices[:, 0], [0.0, 0.0, 0.5, 1.0])
    np.testing.assert_allclose(out.vertices[:, 1], [0.0, 1.0, 0.0, 1.0])
    np.testing.assert_allclose(out.vertices[:, 2], [0.0, 0.0, 1.0, 0.5])


def test_quantize_leaves_a_flat_axis_alone():
    v = np.array([[0.0, 0.0, 2.0], [1.0, 0.0, 2.0], [0.0, 1.0, 2.0]])
    out = apply_attack("quantize", Mesh(v, [[0, 1, 2]]), bits=4)
    np.testing.assert_array_equal(out.vertices, v)


# -- smoothing -----------------------------------------------------------------------------------
def test_laplacian_matches_a_hand_computation_on_a_tetrahedron():
    v = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0], [0.0, 0.0, 3.0]])
    m = Mesh(v, [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]])
    lam = 0.3
    expected = v.copy()
    for _ in range(2):  # every vertex is a neighbour of the three others
        mean_nb = (expected.sum(axis=0) - expected) / 3.0
        expected = expected + lam * (mean_nb - expected)
    out = apply_attack("smooth_laplacian", m, lambda_=lam, iterations=2)
    np.testing.assert_allclose(out.vertices, expected, atol=1e-15)


def test_laplacian_keeps_the_boundary_of_a_fan():
    # a hexagonal fan: centre 0 (interior), ring 1..6 (boundary)
    ang = np.arange(6) * np.pi / 3
    ring = np.c_[np.cos(ang), np.sin(ang), np.zeros(6)]
    v = np.vstack([[0.2, -0.1, 0.5], ring])
    f = [[0, i, i % 6 + 1] for i in range(1, 7)]
    out = apply_attack("smooth_laplacian", Mesh(v, f), lambda_=0.1, iterations=1)
    np.testing.assert_allclose(out.vertices[1:], ring)
    np.testing.assert_allclose(out.vertices[0], v[0] + 0.1 * (ring.mean(axis=0) - v[0]))
    free = apply_attack("smooth_laplacian", Mesh(v, f), lambda_=0.1, iterations=1, fix_boundary=False)
    assert not np.allclose(free.vertices[1:], ring)


def test_laplacian_on_an_open_mesh_moves_only_the_interior(open_cap, noisy_ico):
    noisy = open_cap.with_vertices(open_cap.vertices + np.random.default_rng(0).normal(0, 0.01, open_cap.vertices.shape))
    out = apply_attack("smooth_laplacian", noisy, lambda_=0.1, iterations=30)
    b = noisy.boundary_vertices
    assert np.array_equal(out.vertices[b], noisy.vertices[b])
    assert np.all(np.linalg.norm(out.vertices[~b] - noisy.vertices[~b], axis=1) > 0)


def _vcg_taubin_replica(m: Mesh, lam: float, mu: float, steps: int) -> np.ndarray:
    """vcg's Taubin, written from its definition: uniform means over the edge neighbours; a boundary
    vertex averages itself and its boundary-edge neighbours; lambda and mu in float32."""
    import scipy.sparse as sp

    f = m.faces
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    uniq, counts = np.unique(e, axis=0, return_counts=True)
    be = uniq[counts == 1]
    n = m.n_vertices
    w_boundary = sp.csr_matrix((np.ones(2 * len(be)), (np.r_[be[:, 0], be[:, 1]], np.r_[be[:, 1], be[:, 0]])), (n, n))
    b = m.boundary_vertices.astype(float)
    w = sp.diags(1 - b) @ m.vertex_adjacency.astype(float) + sp.diags(b) @ (w_boundary + sp.eye(n))
    w = sp.csr_matrix(w)
    cnt = np.asarray(w.sum(axis=1)).ravel()
    x = m.vertices.copy()
    for _ in range(steps):
        for s in (float(np.float32(lam)), float(np.float32(mu))):
            x = x + s * (w @ x / cnt[:, None] - x)
    return x


@pytest.mark.parametrize("which", ["closed", "open"])
def test_taubin_is_what_its_definition_says(noisy_ico, open_cap, which):
    m = noisy_ico if which == "closed" else open_cap.with_vertices(
        open_cap.vertices + np.random.default_rng(1).normal(0, 0.01, open_cap.vertices.shape))
    out = apply_attack("smooth_taubin", m, lambda_=0.5, mu=-0.53, iterations=10)
    np.testing.assert_allclose(out.vertices, _vcg_taubin_replica(m, 0.5, -0.53, 10), atol=1e-12)


def test_taubin_pass_band_gives_mu():
    from attacks.smoothing import taubin_mu

    assert taubin_mu(0.5, 0.1) == pytest.approx(-0.5263157894736842)
    assert 1 / 0.5 + 1 / taubin_mu(0.5, 0.2) == pytest.approx(0.2)


def test_taubin_with_k_pb_equals_taubin_with_the_derived_mu(noisy_ico):
    a = apply_attack("smooth_taubin", noisy_ico, k_pb=0.2, iterations=5)
    b = apply_attack("smooth_taubin", noisy_ico, mu=1.0 / (0.2 - 2.0), iterations=5)
    np.testing.assert_array_equal(a.vertices, b.vertices)
    assert validate_attack_params("smooth_taubin", {})["k_pb"] == 0.1


def test_taubin_removes_noise_and_keeps_the_volume_unlike_laplacian(ico, noisy_ico):
    def radial_std(m):
        return np.linalg.norm(m.vertices, axis=1).std()

    out = apply_attack("smooth_taubin", noisy_ico, lambda_=0.5, k_pb=0.1, iterations=10)
    assert radial_std(out) < 0.5 * radial_std(noisy_ico)
    # frequencies below k_PB are slightly amplified, so the volume creeps up slowly (+0.8 % here)
    assert _volume(out) == pytest.approx(_volume(ico), rel=0.015)
    lap = apply_attack("smooth_laplacian", noisy_ico, lambda_=0.5, iterations=10)
    assert _volume(lap) < 0.9 * _volume(ico)


# -- simplification, remeshing -------------------------------------------------------------------
@pytest.mark.parametrize("share", [0.1, 0.5, 0.9])
def test_simplify_removes_the_requested_share_of_faces(ico4, share):
    out = apply_attack("simplify", ico4, faces_removed=share)
    assert 1 - out.n_faces / ico4.n_faces == pytest.approx(share, abs=0.002)
    assert np.unique(out.faces).size == out.n_vertices  # no unreferenced vertex


@pytest.mark.parametrize("share", [0.3, 0.7])
def test_simplify_removes_the_requested_share_of_edges(ico4, open_cap, share):
    out = apply_attack("simplify", ico4, edges_removed=share)
    assert 1 - len(out.edges_unique) / len(ico4.edges_unique) == pytest.approx(share, abs=0.002)
    # with a boundary the face target only approximates the edge share (measured: 0.296 for 0.3, 0.691 for 0.7)
    out = apply_attack("simplify", open_cap, edges_removed=share)
    assert 1 - len(out.edges_unique) / len(open_cap.edges_unique) == pytest.approx(share, abs=0.015)


def test_simplify_defaults_to_half_the_edges(ico4):
    assert validate_attack_params("simplify", {})["edges_removed"] == 0.5
    out = apply_attack("simplify", ico4)
    assert 1 - len(out.edges_unique) / len(ico4.edges_unique) == pytest.approx(0.5, abs=0.002)


def test_simplify_fast_removes_about_the_requested_share(ico4):
    out = apply_attack("simplify_fast", ico4, faces_removed=0.6)
    assert 1 - out.n_faces / ico4.n_faces == pytest.approx(0.6, abs=0.03)
    assert np.unique(out.faces).size == out.n_vertices


def test_simplified_surface_stays_close(ico4):
    out = apply_attack("simplify", ico4, faces_removed=0.7)
    r = np.linalg.norm(out.vertices, axis=1)
    assert np.abs(r - 1).max() < 0.02


def test_remesh_reaches_the_target_edge_length_and_stays_on_the_surface(ico):
    out = apply_attack("remesh", ico, target_edge=0.05, iterations=5)
    again = apply_attack("remesh", ico, target_edge=0.05, iterations=5)
    assert np.array_equal(out.vertices, again.vertices)
    e = out.edges_unique
    lengths = np.linalg.norm(out.vertices[e[:, 0]] - out.vertices[e[:, 1]], axis=1)
    target = 0.05 * ico.bbox_diagonal
    assert np.median(lengths) == pytest.approx(target, rel=0.3)
    assert np.abs(np.linalg.norm(out.vertices, axis=1) - 1).max() < 0.01 * ico.bbox_diagonal


# -- cropping ------------------------------------------------------------------------------------
@pytest.mark.parametrize("keep", [0.3, 0.7, 0.95])
def test_crop_keeps_the_requested_share_on_one_side(ico4, keep):
    out = apply_attack("crop", ico4, keep=keep, axis="x")
    k = round(keep * ico4.n_vertices)
    assert 0.95 * k <= out.n_vertices <= k
    threshold = np.sort(ico4.vertices[:, 0])[k - 1]
    assert out.vertices[:, 0].max() <= threshold
    # the kept vertices are original vertices, and every kept face is an original face
    assert _triangle_set(out) <= _triangle_set(ico4)
    assert np.unique(out.faces).size == out.n_vertices


def test_crop_along_a_random_direction(ico4):
    a = apply_attack("crop", ico4, seed=1, keep=0.5)
    b = apply_attack("crop", ico4, seed=2, keep=0.5)
    assert 0.45 * ico4.n_vertices <= a.n_vertices <= 0.5 * ico4.n_vertices + 1
    assert not np.array_equal(a.vertices.mean(axis=0), b.vertices.mean(axis=0))


def test_crop_that_keeps_no_face_fails_clearly(ico):
    with pytest.raises(MeshmarkError, match="no face"):
        apply_attack("crop", ico, keep=0.001, axis="z")


# -- chain ---------------------------------------------------------------------------------------
def test_chain_equals_applying_the_steps_by_hand(ico):
    steps = [
        {"attack": "noise_uniform", "amplitude": 0.003},
        {"attack": "rotate", "degrees": 20.0},
        {"name": "quantize", "params": {"bits": 8}},
    ]
    out = apply_attack("chain", ico, seed=42, steps=steps)
    seeds = np.random.default_rng(42).integers(0, 2**63 - 1, size=3)
    m = apply_attack("noise_uniform", ico, seed=int(seeds[0]), amplitude=0.003)
    m = apply_attack("rotate", m, seed=int(seeds[1]), degrees=20.0)
    m = apply_attack("quantize", m, seed=int(seeds[2]), bits=8)
    np.testing.assert_array_equal(out.vertices, m.vertices)
    np.testing.assert_array_equal(out.faces, m.faces)


def test_chain_validates_and_fills_each_step():
    full = validate_attack_params("chain", {"steps": [{"attack": "smooth_laplacian", "iterations": 5}]})
    assert full["steps"] == [{"attack": "smooth_laplacian", "lambda_": 0.1, "iterations": 5, "fix_boundary": True}]
    with pytest.raises(ParameterError, match="step 2"):
        validate_attack_params("chain", {"steps": [{"attack": "none"}, {"attack": "quantize", "bit": 8}]})


def test_empty_chain_and_nested_chain(ico):
    assert np.array_equal(apply_attack("chain", ico, steps=[]).vertices, ico.vertices)
    inner = {"attack": "chain", "steps": [{"attack": "scale", "factor": 2.0}]}
    out = apply_attack("chain", ico, steps=[inner, {"attack": "scale", "factor": 0.5}])
    np.testing.assert_allclose(out.vertices, ico.vertices)


def test_get_attack_suggests_a_close_name():
    with pytest.raises(ParameterError, match="noise_uniform"):
        get_attack("noise_unifrom")
