"""Levers of average_normal beyond the paper (shape, spread, frame_fit, align, resample: ray).

Each lever: the round trip without an attack gives rho = 1. Ray resampling finds the moved
vertices themselves on a renumbered copy. The faithful defaults are covered by test_average_normal.
"""
import numpy as np
import pytest

from attacks import apply_attack
from watermark import align
from watermark.average_normal import bump_weights
from watermark.base import get_method
from watermark.frame import frame_of
from watermark.mesh import Mesh

METHOD = get_method("average_normal")
BEAT = dict(alpha=0.012, shape="bump", bump_rings=2, spread=8, frame_fit="procrustes_all", align="icp_refine")

LEVERS = [
    dict(shape="bump", bump_rings=1),
    dict(shape="bump", bump_rings=2, alpha=0.02),
    dict(spread=8),
    dict(frame_fit="procrustes"),
    dict(frame_fit="procrustes_all"),
    dict(resample="ray", align="icp_refine"),  # with plain ICP the pose is off by ~1e-5: see below
    dict(resample="auto_ray", align="icp_refine"),
    dict(region_share=0.05),
    BEAT,
]


def renumbered(mesh: Mesh, seed: int = 0) -> Mesh:
    perm = np.random.default_rng(seed).permutation(mesh.n_vertices)
    return Mesh(mesh.vertices[perm], np.argsort(perm)[mesh.faces][::-1])


@pytest.fixture(scope="module", params=range(len(LEVERS)), ids=lambda i: ",".join(f"{k}={v}" for k, v in LEVERS[i].items()))
def lever(request, bunny):
    params = dict(capacity=0.05, **LEVERS[request.param])
    wm, rec = METHOD.embed(bunny, 21, **params)
    return params, wm, rec


def test_round_trip_gives_rho_one(bunny, lever):
    params, wm, rec = lever
    r = METHOD.extract(wm, rec, bunny)
    assert r.rho == 1.0 and r.detected and r.p_value < 1e-20
    assert r.n_watermarked == len(rec["selected"]) // params.get("spread", 1)


def test_defaults_are_the_faithful_method(bunny):
    p = METHOD.validate({})
    # align: the notes' "ICP refinement against the original"; icp_refine (point-to-plane steps after
    # point-to-point ICP) is the one that does not misalign a subdivided mesh (see the next test)
    assert (p["shape"], p["spread"], p["frame_fit"], p["resample"], p["align"]) == ("vertex", 1, "region", "auto",
                                                                                   "icp_refine")
    wm0, rec0 = METHOD.embed(bunny, 3)
    wm1, rec1 = METHOD.embed(bunny, 3, shape="vertex", spread=1, frame_fit="region", bump_rings=3)
    assert np.array_equal(wm0.vertices, wm1.vertices) and rec0["selected"] == rec1["selected"]


@pytest.mark.slow
def test_default_alignment_reads_a_midpoint_subdivided_mesh_exactly(bunny):
    """Midpoint subdivision moves no point of the surface: with the default alignment every bit
    must come back (plain point-to-point ICP, biased by the new edge midpoints, read BER 0.125 on
    the built-in bunny in the wang2010-quick setting)."""
    wm, rec = METHOD.embed(bunny, 11, n_bits=64, capacity=0.05, alpha=0.02)
    sub = apply_attack("subdivide_midpoint", wm, 0)
    assert sub.n_vertices > 3 * bunny.n_vertices  # really another connectivity: closest-point resampling
    r = METHOD.extract(sub, rec, bunny)
    assert r.ber == 0.0 and r.rho > 0.99, (r.ber, r.rho)


@pytest.mark.parametrize("shape", ["vertex", "bump"])
@pytest.mark.slow
def test_ray_recovers_the_moved_vertices_on_a_renumbered_copy(bunny, shape):
    wm, rec = METHOD.embed(bunny, 5, capacity=0.05, shape=shape, resample="ray", align="none")
    shuffled = renumbered(wm)
    sel, region = np.asarray(rec["selected"]), np.asarray(rec["region"])
    moved = sel if shape == "vertex" else np.unique(bump_weights(bunny, sel, region, 2).indices)
    origin = frame_of(bunny.vertices, bunny.faces, region).origin
    stats = {}
    found = align.resample(shuffled, np.eye(4), bunny.vertices[moved], "ray", origin=origin, stats=stats)
    assert stats["ray_fallback"] == 0
    assert np.abs(found - wm.vertices[moved]).max() < 1e-12 * bunny.bbox_diagonal
    r = METHOD.extract(shuffled, rec, bunny)
    assert r.rho == 1.0 and r.extra == {"resample": "ray", "ray_fallback": 0, "erasures": 0}
    # the same with the pose found by ICP + point-to-plane refinement instead of given
    r = METHOD.extract(shuffled, dict(rec, params=dict(rec["params"], align="icp_refine")), bunny)
    assert r.rho == 1.0


def test_ray_meets_a_plane_where_the_line_does_and_refuses_grazing_lines():
    xs, ys = np.meshgrid(np.linspace(-1, 1, 5), np.linspace(-1, 1, 5))
    v = np.c_[xs.ravel(), ys.ravel(), np.zeros(25)]
    f = np.array([[5 * i + j, 5 * i + j + 1, 5 * (i + 1) + j + 1] for i in range(4) for j in range(4)]
                 + [[5 * i + j, 5 * (i + 1) + j + 1, 5 * (i + 1) + j] for i in range(4) for j in range(4)])
    origin = np.array([0.0, 0.0, -2.0])
    q = np.array([[0.3, 0.1, 0.2], [0.5, -0.5, -0.1], [0.25, 0.25, 0.0]])  # above, below, on the plane
    pts, n_fb = align.ray_points(v, f, q, origin)
    expect = origin + (q - origin) * (2.0 / (q[:, 2] + 2.0))[:, None]  # the line meets z = 0
    assert n_fb == 0 and np.allclose(pts, expect, atol=1e-12)
    # a line at 75 degrees from the normal meets the plane 1 / cos(75) = 3.9 closest distances away: refused
    origin2 = np.array([-10.0, 0.0, 0.2 - 10 * np.tan(np.radians(15))])
    pts2, n_fb2 = align.ray_points(v, f, np.array([[0.0, 0.0, 0.2]]), origin2)
    assert n_fb2 == 1 and np.allclose(pts2, [[0.0, 0.0, 0.0]])


def test_similarity_fit_and_point_to_plane_refinement(bunny):
    from scipy.spatial.transform import Rotation

    m = np.eye(4)
    m[:3, :3] = 1.7 * Rotation.from_rotvec([0.3, -0.2, 0.5]).as_matrix()
    m[:3, 3] = [0.4, -1.0, 2.0]
    moved = bunny.vertices @ m[:3, :3].T + m[:3, 3]
    fit = align.similarity_fit(bunny.vertices, moved)
    assert np.allclose(fit, m, atol=1e-12)
    # refinement from a slightly wrong pose back onto the surface it came from
    near = np.eye(4)
    near[:3, :3] = 1.001 * Rotation.from_rotvec([0.002, 0.0, -0.001]).as_matrix()
    near[:3, 3] = [1e-4, 0, -2e-4]
    fixed = align.refine_alignment(bunny, near, bunny.vertices[::7], iterations=3)
    assert np.abs(fixed - np.eye(4)).max() < 1e-9


def test_bump_is_a_radial_move_falling_from_the_centre(bunny):
    wm, rec = METHOD.embed(bunny, 9, capacity=0.02, shape="bump", bump_rings=2, alpha=0.02)
    sel, region = np.asarray(rec["selected"]), np.asarray(rec["region"])
    f = frame_of(bunny.vertices, bunny.faces, region)
    x0, x1 = f.to_frame(bunny.vertices), f.to_frame(wm.vertices)
    moved = np.flatnonzero(np.any(wm.vertices != bunny.vertices, axis=1))
    ratio = x1[moved] / x0[moved]
    assert np.allclose(ratio, ratio[:, :1], rtol=1e-6)  # every moved vertex: one factor on all axes
    assert not set(moved) & set(region)
    w = bump_weights(bunny, sel, region, 2)
    assert np.allclose(w[np.arange(len(sel)), sel], 1.0)  # weight 1 at the centre
    assert w.max() <= 1.0 and w.min() >= 0.0
    # a lone bump (its support shared with no other): the move falls off with the weight
    i = 0
    support = w[i].indices
    shift = np.abs(ratio[np.searchsorted(moved, support), 0] - 1)
    lone = np.asarray((w[:, support] > 0).sum(axis=0)).ravel() == 1
    if lone.sum() > 3:
        order = np.argsort(-w[i].data[lone])
        assert np.all(np.diff(shift[lone][order]) <= 1e-12)


def test_spread_carries_a_payload(bunny):
    payload = np.random.default_rng(1).integers(0, 2, 32)
    wm, rec = METHOD.embed(bunny, 4, payload=payload, n_bits=32, capacity=0.05, spread=4, shape="bump", alpha=0.02)
    r = METHOD.extract(wm, rec, bunny)
    assert r.ber == 0.0 and r.bits == payload.tolist() and r.n_watermarked == len(rec["selected"]) // 4


def test_beat_setting_survives_taubin_and_simplification(bunny):
    wm, rec = METHOD.embed(bunny, 2, capacity=0.05, **BEAT)
    for name, level in [("smooth_taubin", dict(k_pb=0.08)), ("simplify", dict(faces_removed=0.5))]:
        r = METHOD.extract(apply_attack(name, wm, 0, **level), rec, bunny)
        assert r.rho > 0.5 and r.p_value < 1e-6, (name, r)
