"""The seed paper's method (watermark.average_normal) against independent expectations."""
import numpy as np
import pytest
from scipy.sparse.csgraph import shortest_path
from scipy.spatial.transform import Rotation

from watermark.base import get_method
from watermark.errors import ParameterError
from watermark.frame import frame_of
from watermark.mesh import Mesh
from watermark.topology import local_area, normal_deviation, ring_matrix

METHOD = get_method("average_normal")


@pytest.fixture(scope="module")
def embedded(bunny):
    wm, rec = METHOD.embed(bunny, 11, alpha=0.05, capacity=0.05)
    return wm, rec


def random_similarity(seed):
    rng = np.random.default_rng(seed)
    rot = Rotation.random(random_state=seed).as_matrix()
    return rot, float(np.exp(rng.uniform(np.log(0.1), np.log(10)))), rng.normal(scale=5, size=3)


@pytest.mark.parametrize("seed", range(5))
def test_frame_coordinates_invariant_to_similarity(bunny, embedded, seed):
    rec = embedded[1]
    region = np.asarray(rec["region"])
    rot, s, t = random_similarity(seed)
    moved = bunny.vertices @ rot.T * s + t
    x0 = frame_of(bunny.vertices, bunny.faces, region).to_frame(bunny.vertices)
    x1 = frame_of(moved, bunny.faces, region).to_frame(moved)
    assert np.abs(x1 - x0).max() < 1e-9 * max(1.0, np.abs(x0).max())


def test_frame_is_orthonormal_and_centred(bunny, embedded):
    region = np.asarray(embedded[1]["region"])
    f = frame_of(bunny.vertices, bunny.faces, region)
    assert np.allclose(f.axes @ f.axes.T, np.eye(3), atol=1e-12)
    assert np.isclose(np.linalg.det(f.axes), 1.0)
    assert np.allclose(f.origin, bunny.vertices[region].mean(axis=0))  # Eq. 1
    x = f.to_frame(bunny.vertices[region])
    assert np.allclose(x.mean(axis=0), 0, atol=1e-12)
    assert np.allclose(f.to_world(f.to_frame(bunny.vertices)), bunny.vertices, atol=1e-12)


def test_no_selected_vertex_inside_another_two_ring(bunny, embedded):
    sel = np.asarray(embedded[1]["selected"])
    hops = shortest_path(bunny.vertex_adjacency, unweighted=True, indices=sel[:300])
    sub = hops[:, sel]
    np.fill_diagonal(sub[:, :300], np.inf)
    assert sub.min() > 2


def test_selection_prefers_small_two_ring_area(bunny, embedded):
    sel = np.asarray(embedded[1]["selected"])
    area = local_area(bunny)
    region = np.asarray(embedded[1]["region"])
    assert not set(sel) & set(region)
    # the greedy pass walks ascending S_i: the chosen vertices' S_i sit well below the median
    assert np.median(area[sel]) < np.median(area)
    assert area[sel[0]] == area[np.setdiff1d(np.arange(bunny.n_vertices), region)].min()


def test_two_ring_area_hand_computed_on_a_square_grid():
    # 3x3 grid of unit squares split into triangles: every face has area 1/2
    xs, ys = np.meshgrid(np.arange(4.0), np.arange(4.0))
    v = np.c_[xs.ravel(), ys.ravel(), np.zeros(16)]
    f = []
    for i in range(3):
        for j in range(3):
            a, b, c, d = 4 * i + j, 4 * i + j + 1, 4 * (i + 1) + j, 4 * (i + 1) + j + 1
            f += [[a, b, d], [a, d, c]]
    m = Mesh(v, np.array(f))
    assert np.allclose(local_area(m), 0.5)
    assert np.allclose(normal_deviation(m), 0.0)  # flat: beta = 0
    # 1-ring of an interior vertex on this triangulation has 6 neighbours
    assert ring_matrix(m, 1)[5].nnz == 7


def test_sin_beta_positive_on_a_curved_surface(sphere):
    s = normal_deviation(sphere)
    assert (s >= 0).all() and (s <= 1).all()
    # on a near-uniform sphere the 1-ring and 2-ring mean normals are nearly parallel
    assert s.max() < 0.05


def test_round_trip_gives_rho_one(bunny, embedded):
    wm, rec = embedded
    r = METHOD.extract(wm, rec, bunny)
    assert r.rho == 1.0 and r.detected and r.n_watermarked == len(rec["selected"])
    assert r.p_value < 1e-100


def test_unwatermarked_original_gives_no_detection(bunny, embedded):
    r = METHOD.extract(bunny, embedded[1], bunny)
    assert r.rho == 0.0 and not r.detected  # no displacement: every symbol is an erasure


def test_wrong_keys_fall_in_the_null_spread(bunny, embedded):
    wm, rec = embedded
    m = len(rec["selected"])
    rhos = np.array([METHOD.extract(wm, dict(rec, key=k), bunny).rho for k in range(100, 160)])
    assert abs(rhos.mean()) < 3 / np.sqrt(m * len(rhos)) * 1.5
    assert 0.6 / np.sqrt(m) < rhos.std() < 1.5 / np.sqrt(m)
    assert np.abs(rhos).max() < 6 / np.sqrt(m)


@pytest.mark.parametrize("seed", range(3))
def test_similarity_transforms_keep_rho_one(bunny, embedded, seed):
    wm, rec = embedded
    rot, s, t = random_similarity(seed + 10)
    r = METHOD.extract(wm.with_vertices(wm.vertices @ rot.T * s + t), rec, bunny)
    assert r.rho == 1.0


def test_embedding_is_the_radial_move_of_eq6(bunny, embedded):
    wm, rec = embedded
    sel = np.asarray(rec["selected"])
    f = frame_of(bunny.vertices, bunny.faces, np.asarray(rec["region"]))
    x, x1 = f.to_frame(bunny.vertices[sel]), f.to_frame(wm.vertices[sel])
    ratio = x1 / x  # every coordinate scaled by the same factor 1 + w a
    assert np.allclose(ratio, ratio[:, :1], rtol=1e-6)
    sin_beta = normal_deviation(bunny)[sel]
    assert np.allclose(np.abs(ratio[:, 0] - 1), 0.05 * sin_beta, rtol=1e-6, atol=1e-12)
    untouched = np.setdiff1d(np.arange(bunny.n_vertices), sel)
    assert np.array_equal(wm.vertices[untouched], bunny.vertices[untouched])


def test_multibit_payload_round_trip(bunny):
    payload = np.random.default_rng(3).integers(0, 2, 64)
    wm, rec = METHOD.embed(bunny, 5, payload=payload, n_bits=64, capacity=0.05)
    r = METHOD.extract(wm, rec, bunny)
    assert r.ber == 0.0 and r.bits == payload.tolist()
    wrong = METHOD.extract(wm, dict(rec, key=6), bunny)
    assert 0.2 < wrong.ber < 0.8


def test_reordered_vertices_are_resynchronised(bunny, embedded):
    wm, rec = embedded
    perm = np.random.default_rng(0).permutation(wm.n_vertices)
    inv = np.argsort(perm)
    shuffled = Mesh(wm.vertices[perm], inv[wm.faces])
    r = METHOD.extract(shuffled, rec, bunny)
    assert r.extra["resample"] == "permutation" and r.rho == 1.0  # exact (issue 16)
    near = METHOD.extract(shuffled, dict(rec, params=dict(rec["params"], resample="nearest")), bunny)
    assert near.extra["resample"] == "nearest" and near.rho > 0.98


def test_unreachable_capacity_names_the_largest(bunny):
    with pytest.raises(ParameterError, match="at most"):
        METHOD.embed(bunny, 1, capacity=0.5)


def test_wrong_original_is_refused(bunny, embedded, sphere):
    with pytest.raises(ParameterError, match="original"):
        METHOD.extract(embedded[0], embedded[1], sphere)
    with pytest.raises(ParameterError, match="non-blind"):
        METHOD.extract(embedded[0], embedded[1], None)
