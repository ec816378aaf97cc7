"""Tests of ``wang2011_moments`` (blind, SCS quantisation of cylindrical-patch volume moments).

Independent expectations: trimesh's mass properties (volume, centre of mass, inertia tensor), the
third moment of a unit cube computed by hand, similarity invariance of the canonical pose, the
SCS lattice written out here, and the binomial spread of a fair coin for wrong keys.
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from attacks import apply_attack
from conftest import SIMILARITIES, shared_path
from watermark import cylinder_cells, volume_moments
from watermark.base import get_method, payload_from_key
from watermark.errors import ParameterError
from watermark.mesh import Mesh, load_mesh

NAME = "wang2011_moments"
VENUS = ("models", "venus_jigsaw_remesh_14303v_28602f.stl")


@pytest.fixture(scope="module")
def method():
    return get_method(NAME)


@pytest.fixture(scope="module")
def marked(method, cow):
    out = {}

    def get(which):
        if which not in out:
            if which == "venus":
                mesh = load_mesh(shared_path(*VENUS))
            else:
                mesh = cow if which == "cow" else load_mesh(f"pymeshlab:{which}")
            wm, rec = method.embed(mesh, 3)
            out[which] = (mesh, wm, rec)
        return out[which]

    return get


def test_registered_blind_with_float_strength(method):
    assert method.blind is True
    assert {p.name: p for p in method.params}["alpha"].kind == "float"


def test_volume_moments_match_trimesh_mass_properties(cow):
    vol, m1, m2 = volume_moments.volume_moments(cow.vertices, cow.faces)
    t = trimesh.Trimesh(cow.vertices, cow.faces, process=False)
    assert vol == pytest.approx(t.volume, rel=1e-10)
    c = m1 / vol
    assert np.allclose(c, t.center_mass, atol=1e-10)
    central = m2 - vol * np.outer(c, c)
    inertia = np.trace(central) * np.eye(3) - central  # density 1
    assert np.allclose(inertia, t.moment_inertia, atol=1e-10 * np.abs(inertia).max())


def test_third_moment_of_unit_cube_by_hand():
    """integral over [0, 1]^3 of x^3 dV = 1/4 (and y^3, z^3); of the cube [-1/2, 1/2]^3, 0."""
    box = trimesh.creation.box(extents=[1, 1, 1])
    v = box.vertices + 0.5
    f = box.faces
    vol = np.einsum("ij,ij->i", v[f[:, 0]], np.cross(v[f[:, 1]], v[f[:, 2]])) / 6.0
    assert np.allclose(volume_moments.third_moments(v, f, vol), 0.25)
    v0 = box.vertices
    vol0 = np.einsum("ij,ij->i", v0[f[:, 0]], np.cross(v0[f[:, 1]], v0[f[:, 2]])) / 6.0
    assert np.allclose(volume_moments.third_moments(v0, f, vol0), 0.0, atol=1e-15)


def test_canonical_pose_is_similarity_invariant(cow):
    f0 = volume_moments.normalise(cow.vertices, cow.faces, "major")
    u0 = f0.to_frame(cow.vertices)
    assert np.allclose(volume_moments.volume_moments(u0, cow.faces)[0] * f0.sign, 1.0)
    for seed, (name, kw) in enumerate(SIMILARITIES[:-1]):
        t = apply_attack(name, cow, seed=seed, **kw)
        f1 = volume_moments.normalise(t.vertices, t.faces, "major")
        assert np.allclose(f1.to_frame(t.vertices), u0, atol=1e-9), name


def test_cell_moments_add_up_to_the_volume(cow):
    f0 = volume_moments.normalise(cow.vertices, cow.faces, "major")
    u = f0.to_frame(cow.vertices)
    for assign in ("soft", "centroid", "corners"):
        cells = cylinder_cells.cut_cells(u, cow.faces, 16, 8, "sine", assign)
        assert cylinder_cells.cell_moments(u, cow.faces, cells, f0.sign).sum() == pytest.approx(1.0, abs=1e-12)


@pytest.mark.parametrize("n_theta,n_z,quadrature,z_range", [(16, 8, 0, "extent"), (16, 8, 2, "moments"),
                                                         (7, 1, 1, "fixed"), (5, 2, 0, "moments")])
def test_compiled_soft_totals_are_the_numpy_bincount(cow, n_theta, n_z, quadrature, z_range):
    """The soft assignment's compiled accumulation (``Cells.add_totals``) gives the floats of the
    numpy formula it replaces, bit for bit: ``np.bincount`` of the cells and weights of
    ``Cells.assignment`` times each face's value, and two calls on one total (the Jacobian's
    after and before) the ``bincount`` of both lists concatenated. Also with the end slices
    clamped (``moments``/``fixed`` ranges leave vertices beyond them) and a single slice."""
    f0 = volume_moments.normalise(cow.vertices, cow.faces, "major")
    u = f0.to_frame(cow.vertices)
    cells = cylinder_cells.cut_cells(u, cow.faces, n_theta, n_z, "sine", "soft", quadrature, z_range, 1.5, 0.3)
    corners = u[cow.faces]
    rng = np.random.default_rng(n_theta + n_z)
    value = rng.normal(size=len(corners))
    idx, wgt = cells.assignment(corners)
    expected = np.bincount(idx.ravel(), weights=(wgt * value[:, None]).ravel(), minlength=cells.n_cells)
    got = cells.add_totals(np.zeros(cells.n_cells), corners, value)
    assert np.array_equal(got, expected)
    moved = corners * [1.01, 0.99, 1.0]
    idx1, wgt1 = cells.assignment(moved)
    both = np.bincount(np.r_[idx1.ravel(), idx.ravel()], weights=np.r_[(wgt1 * value[:, None]).ravel(),
                       (wgt * -value[:, None]).ravel()], minlength=cells.n_cells)
    assert np.array_equal(cells.add_totals(cells.add_totals(np.zeros(cells.n_cells), moved, value), corners, -value),
                          both)
    assert np.array_equal(cylinder_cells.cell_moments(u, cow.faces, cells, f0.sign),
                          np.bincount(idx.ravel(), weights=(wgt * (f0.sign * volume_moments.triple_product(
                              corners[:, 0], corners[:, 1], corners[:, 2]) / 6.0)[:, None]).ravel(),
                              minlength=cells.n_cells))


def test_record_is_small_json_and_complete(marked):
    mesh, _, rec = marked("cow")
    text = json.dumps(rec)
    assert len(text) < 4000
    back = json.loads(text)
    assert back["method"] == NAME and back["key"] == 3
    assert back["payload"] == payload_from_key(3, 64).tolist()
    assert len(set(back["cells"])) == 64 and back["converged"] is True
    assert len(back["offsets"]) == 64 and all(0 <= o < back["params"]["alpha"] for o in back["offsets"])


def test_embedded_moments_sit_in_their_scs_zone(marked, method):
    """Every chosen cell's moment M satisfies M = d + b Delta/2 + k Delta + e, k integer,
    |e| <= (1 - alpha_scs) Delta / 2 (+ slack), with b its payload bit."""
    mesh, wm, rec = marked("cow")
    p = rec["params"]
    step = p["alpha"]
    frame = volume_moments.normalise(wm.vertices, wm.faces, p["axis"])
    u = frame.to_frame(wm.vertices)
    cells = method.analyse(wm.vertices, wm.faces, p)[2]
    m = cylinder_cells.cell_moments(u, wm.faces, cells, frame.sign)[rec["cells"]]
    assert method.dithers(3, 64, step).shape == (64,)
    d = method.effective_dithers(3, p, rec["offsets"])
    b = np.asarray(rec["payload"])
    r = (m - d - b * step / 2) / step
    e = (r - np.round(r)) * step
    assert np.all(np.abs(e) <= (1 - p["alpha_scs"]) * step / 2 + 2e-3 * step)
    # and the unmarked cow is not: its moments are spread over the whole cell
    f0 = volume_moments.normalise(mesh.vertices, mesh.faces, p["axis"])
    u0 = f0.to_frame(mesh.vertices)
    c0 = method.analyse(mesh.vertices, mesh.faces, p)[2]
    r0 = (cylinder_cells.cell_moments(u0, mesh.faces, c0, f0.sign)[rec["cells"]] - d - b * step / 2) / step
    assert np.mean(np.abs(r0 - np.round(r0)) > 0.2) > 0.3


@pytest.mark.parametrize("which", ["bunny", "cow", "venus"])
@pytest.mark.slow
def test_ber_zero_without_attack_and_after_similarities_and_reorder(which, marked, method):
    mesh, wm, rec = marked(which)
    for seed, (name, kw) in enumerate([("none", {})] + SIMILARITIES):
        tested = apply_attack(name, wm, seed=seed, **kw)
        r = method.extract(tested, rec)  # blind: no original
        assert (r.ber, r.rho) == (0.0, 1.0), (which, name, kw, r)
        assert r.bits == rec["payload"]


def test_flipped_orientation_reads_the_same(marked, method):
    mesh, wm, rec = marked("cow")
    flipped = Mesh(wm.vertices, wm.faces[:, ::-1])
    assert method.extract(flipped, rec).ber == 0.0


def test_extraction_ignores_the_original(marked, method):
    mesh, wm, rec = marked("cow")
    a = method.extract(wm, rec)
    b = method.extract(wm, rec, original=load_mesh("pymeshlab:bunny"))
    assert a.to_dict() == b.to_dict()


def test_wrong_keys_read_about_half_the_bits(marked, method):
    mesh, wm, rec = marked("cow")
    bers = [method.extract(wm, {**rec, "key": k}).ber for k in range(100, 110)]
    assert abs(np.mean(bers) - 0.5) < 0.1   # 640 fair bits: sd 0.02
    assert max(bers) < 0.85 and min(bers) > 0.15


def test_noise_degrades_ber_monotonically_over_keys(method, cow):
    levels = [0.0, 0.001, 0.003, 0.01]
    ber = np.zeros((3, len(levels)))
    for i, key in enumerate((11, 12, 13)):
        wm, rec = method.embed(cow, key)
        for j, a in enumerate(levels):
            ber[i, j] = method.extract(apply_attack("noise_uniform", wm, seed=100 + key, amplitude=a), rec).ber
    mean = ber.mean(axis=0)
    assert mean[0] == 0.0
    assert np.all(np.diff(mean) >= -0.03), mean
    assert mean[-1] > 0.25 and mean[-1] > mean[1] + 0.1, mean


def test_explicit_payload_round_trips(method, cow):
    payload = [1, 1, 0, 1] * 8
    wm, rec = method.embed(cow, 9, payload=payload, n_bits=32)
    assert rec["payload"] == payload
    r = method.extract(apply_attack("similarity", wm, seed=4), rec)
    assert r.bits == payload and r.ber == 0.0


def test_recomputed_candidates_round_trip(method, cow):
    wm, rec = method.embed(cow, 5, candidates="recompute")
    assert method.extract(apply_attack("rotate", wm, seed=1), rec).ber == 0.0


def test_open_mesh_is_refused(method, cow):
    open_cow = Mesh(cow.vertices, cow.faces[1:], "open_cow")
    with pytest.raises(ParameterError, match="closed"):
        method.embed(open_cow, 1)


def test_open_tested_mesh_still_extracts(marked, method):
    mesh, wm, rec = marked("cow")
    r = method.extract(Mesh(wm.vertices, wm.faces[1:]), rec)
    assert r.extra["closed"] is False and 0.0 <= r.ber <= 1.0


@pytest.mark.parametrize("bad", [{"alpha": 0.0}, {"alpha": 0.5}, {"alpha_scs": 0.4}, {"n_bits": 0},
                                 {"assign": "nearest"}, {"solver": "secant"}, {"alhpa": 1e-4},
                                 {"n_theta": 4, "n_z": 4}])
def test_bad_parameters_are_refused(method, cow, bad):
    with pytest.raises(ParameterError):
        method.embed(cow, 1, **bad)


def test_bad_payload_and_foreign_record_are_refused(method, cow, marked):
    with pytest.raises(ParameterError):
        method.embed(cow, 1, payload=[0, 1])
    mesh, wm, rec = marked("cow")
    with pytest.raises(ParameterError):
        method.extract(wm, {**rec, "method": "cho2007_mean"})


def test_embedding_is_deterministic(method, cow):
    a, ra = method.embed(cow, 4)
    b, rb = method.embed(Mesh(cow.vertices.copy(), cow.faces.copy()), 4)
    assert np.array_equal(a.vertices, b.vertices) and ra == rb


def test_local_jacobian_equals_full_finite_differences(method, cow):
    """The Jacobian that evaluates only the faces each cell moves equals forward differences of
    the full moment evaluation (every face, assignment recomputed)."""
    p = method.validate({})
    frame, u, cells = method.analyse(cow.vertices, cow.faces, p)
    chosen = method.select(frame, cells, u, cow.faces, 1, p, "cow")
    moved = np.unique(cells.vertex_cell)
    for hold_zz in (False, True):  # True: z_range moments also holds the axial second moment
        full = method._mover(u, cow.faces, cells, frame, moved, chosen, True, hold_zz)
        m0 = full(np.zeros(len(moved)))[0]
        jac = method._jacobian(u, cow.faces, cells, frame, moved, chosen, True, 1e-4, hold_zz)
        assert jac.shape == (len(chosen) + 10 + hold_zz, len(moved)) == (len(m0), len(moved))
        for j in (0, len(moved) // 2, len(moved) - 1):
            e = np.zeros(len(moved))
            e[j] = 1e-4
            assert np.allclose(jac[:, j], (full(e)[0] - m0) / 1e-4, rtol=1e-6, atol=1e-9 * np.abs(jac).max())


def test_midpoint_subdivision_is_read_through_the_face_samples(marked, method, cow):
    """Midpoint subdivision leaves the surface as it is; the face samples (quadrature 2) of a face
    and of its four children nearly coincide, the single centroid (quadrature 0) does not. On the
    cow (45 faces per cell) 16 samples read at most 4 of 64 bits wrong (keys 1-5: 2 to 4; 1 to 4
    with the face-count candidates before issue 38), the centroid about half."""
    mesh, wm, rec = marked("cow")
    assert method.extract(apply_attack("subdivide_midpoint", wm, seed=0), rec).ber <= 4 / 64
    wm0, rec0 = method.embed(cow, 3, quadrature=0)
    assert method.extract(apply_attack("subdivide_midpoint", wm0, seed=0), rec0).ber > 0.2


def test_face_samples_are_the_subtriangle_centroids():
    """Level 1: the centroids of the 4 midpoint children of the triangle (0,0), (1,0), (0,1)."""
    a, b = cylinder_cells.face_samples(1)
    got = sorted(zip(np.round(a, 12), np.round(b, 12)))
    children = [[(0, 0), (.5, 0), (0, .5)], [(.5, 0), (1, 0), (.5, .5)], [(0, .5), (.5, .5), (0, 1)],
                [(.5, 0), (.5, .5), (0, .5)]]
    want = sorted((round(np.mean([p[0] for p in c]), 12), round(np.mean([p[1] for p in c]), 12)) for c in children)
    assert got == want
    assert len(cylinder_cells.face_samples(2)[0]) == 16


def test_distortion_is_proportional_to_alpha(method, cow):
    """dither=anchored: every cell moves a key-drawn share of Delta, so d_MRMS(2 alpha) = 2 d_MRMS(alpha)
    (to the small nonlinearity of the deformation): the calibration's search needs a monotone curve."""
    from bench.metrics import measure

    d = [measure(["mrms"], cow, method.embed(cow, 6, alpha=a)[0])["mrms"] for a in (5e-5, 1e-4)]
    assert d[1] / d[0] == pytest.approx(2.0, rel=0.05)


def test_key_only_dither_round_trips(method, cow):
    wm, rec = method.embed(cow, 8, dither="key")
    assert rec["offsets"] is None
    assert method.extract(apply_attack("similarity", wm, seed=3), rec).ber == 0.0
    with pytest.raises(ParameterError, match="offsets"):
        method.extract(wm, {**rec, "params": {**rec["params"], "dither": "anchored"}})


def _box(extents, centre=(0.0, 0.0, 0.0)):
    b = trimesh.creation.box(extents=extents)
    return b.vertices + np.asarray(centre), b.faces


def test_moment_z_range_is_k_sigma_of_a_box_by_hand():
    """A unit-volume box of height h along z has sigma_z^2 = h^2 / 12 (uniform on [-h/2, h/2]);
    the moment range is the centre of mass +- k sigma_z, the extent range its two faces."""
    v, f = _box([0.5, 0.8, 2.5], centre=(0.0, 0.0, 0.3))
    sigma = 2.5 / np.sqrt(12.0)
    for k in (1.0, 2.5):
        lo, hi = cylinder_cells.z_bounds(v, f, "moments", z_sigmas=k)
        assert (lo, hi) == (pytest.approx(0.3 - k * sigma, abs=1e-12), pytest.approx(0.3 + k * sigma, abs=1e-12))
    assert cylinder_cells.z_bounds(v, f, "extent") == (pytest.approx(0.3 - 1.25), pytest.approx(0.3 + 1.25))
    assert cylinder_cells.z_bounds(v, f, "fixed", z_half=0.7) == (-0.7, 0.7)
    cells = cylinder_cells.cut_cells(v, f, 4, 8, "sine", "soft", 0, "moments", 2.5)
    assert cells.lo == pytest.approx(0.3 - 2.5 * sigma) and cells.width == pytest.approx(5 * sigma)


def test_points_beyond_the_z_range_belong_to_the_end_slices_at_their_border():
    """Above the range: top slice, f_z = 1; below: bottom slice, f_z = 0; the soft weights go to
    the end slices."""
    v, f = _box([1.0, 1.0, 1.0])
    cells = cylinder_cells.cut_cells(v, f, 4, 8, "sine", "soft", 0, "fixed", z_half=0.25)
    pts = np.array([[0.3, 0.1, 0.4], [0.3, 0.1, -0.4], [0.3, 0.1, 0.0]])
    cell, ft, fz = cells.locate(pts)
    assert list(cell // 4) == [7, 0, 4] and list(fz[:2]) == [1.0, 0.0]
    idx, wgt = cells._bilinear(pts[:2])
    rows = idx // 4
    assert set(rows[0][wgt[0] > 0]) == {7} and set(rows[1][wgt[1] > 0]) == {0}
    assert np.allclose(wgt.sum(axis=1), 1.0)
    # the box corners lie beyond: no border with another cell there, so the z factor of the sine
    # mask is 1 (the tips can move) and the mask is sin(pi f_theta)
    _, ft_v, _ = cells.locate(v)
    assert np.allclose(cells.mask, np.sin(np.pi * ft_v)) and cells.mask.max() > 0.5
    inner = cylinder_cells.cut_cells(v, f, 4, 8, "sine", "soft", 0, "fixed", z_half=0.6)
    # corners z = +-0.5 in 8 slices of 0.15 over +-0.6: f_z = 1/3 of the top slice (2/3 of the bottom
    # one), the inner half, where the mask tapers as usual; theta at 45 deg: f_theta = 1/2
    assert np.allclose(inner.mask, np.sin(np.pi / 3))


def test_a_pulled_in_tip_moves_the_extent_slices_not_the_moment_slices(method):
    """A capsule (length 3, 64 x 64 segments) with a spike: its top pole pushed out by 0.3. Pulling
    the spike back in (as smoothing pulls a tip in) shrinks the extent range by 9 %; the moment
    range moves by the spike's thin cone of volume alone, so under ``moments`` the slice borders
    stay where they were."""
    cap = trimesh.creation.capsule(height=2.0, radius=0.5, count=[64, 64])
    v = np.asarray(cap.vertices, dtype=np.float64)
    faces = np.asarray(cap.faces)
    top = int(np.argmax(v[:, 2]))
    spiked = v.copy()
    spiked[top, 2] += 0.3
    for z_range, moves in (("extent", True), ("moments", False)):
        p = method.validate({"z_range": z_range, "n_theta": 4, "n_z": 4})
        c0, c1 = method.analyse(spiked, faces, p)[2], method.analyse(v, faces, p)[2]
        borders0 = c0.lo + c0.width * np.arange(5) / 4
        borders1 = c1.lo + c1.width * np.arange(5) / 4
        shift = np.abs(borders1 - borders0).max() / c0.width
        if moves:
            assert shift > 0.05, (z_range, shift)
        else:
            assert shift < 0.002, (z_range, shift)


def test_version_1_record_reads_its_slices_over_the_extent(method, cow):
    """Records written before ``z_range`` existed (version 1) spanned the vertex extent: read so."""
    wm, rec = method.embed(cow, 2, z_range="extent")
    old = {**rec, "version": 1, "params": {k: v for k, v in rec["params"].items()
                                           if k not in ("z_range", "z_sigmas", "z_half")}}
    assert method.extract(wm, old).ber == 0.0
    assert method.extract(wm, {**old, "version": 2}).ber > 0.1  # read with the new default instead


def test_candidate_rule_leaves_out_a_thin_part_the_deformation_cannot_move(method):
    """A body (radius 1, z in [-1, -0.5]) about the axis and a thin rod (radius 0.03, z in
    [0.5, 1]) at distance 0.6 from it, at the centre of one of 4 sectors; 4 x 2 cells over z in
    [-1, 1], so the body lies in the 4 cells of the lower slice and the rod alone in one cell of the
    upper (both on their side of the slice centres: no soft weight crosses). All 5 hold >= 100 faces.
    The rod lies whole in its cell with mask ~1 (its centre at f_theta = 1/2, the upper slice's outer
    half): a radial factor t scales its cross-section by (1 + t)^2, so its moment moves by
    2 pi 0.03^2 0.5 = 0.0028 per unit t, for a unit displacement of 0.6 sqrt(130) (130 vertices at
    r 0.6): efficiency 4.1e-4, by hand. A body sector moves its wedge (0.39) by about 0.4 for a unit
    displacement of sqrt(128 / 2) = 8 (128 vertices at r 1, mean mask^2 1/2): about 0.05, 125 x the
    rod's. So the face count alone keeps 5 cells and the rule (0.25 x the median, a body cell's) 4.
    """
    body = trimesh.creation.cylinder(radius=1.0, segment=[[0, 0, -1.0], [0, 0, -0.5]], sections=256)
    a = 0.6 * np.array([np.cos(np.pi / 4), np.sin(np.pi / 4)])
    rod = trimesh.creation.cylinder(radius=0.03, segment=[[a[0], a[1], 0.5], [a[0], a[1], 1.0]], sections=64)
    u = np.r_[body.vertices, rod.vertices]
    faces = np.r_[body.faces, rod.faces + len(body.vertices)]
    frame = type("Frame", (), {"sign": 1.0})()  # u is already canonical; the outward surface has volume > 0
    p = method.validate({"n_theta": 4, "n_z": 2, "z_range": "fixed", "z_half": 1.0, "min_faces": 100, "n_bits": 4})
    cells = cylinder_cells.cut_cells(u, faces, 4, 2, "sine", "soft", p["quadrature"], "fixed", z_half=1.0)
    rod_cell = 1 * 4 + 2  # upper slice, sector of theta = pi / 4 (centre of sector 2 of [-pi, pi))
    counts = method.face_counts(cells, u, faces)
    assert list(np.flatnonzero(counts >= 100)) == [0, 1, 2, 3, rod_cell]
    assert list(method.candidate_cells(frame, cells, u, faces, {**p, "min_efficiency": 0.0})) == [0, 1, 2, 3, rod_cell]
    assert list(method.candidate_cells(frame, cells, u, faces, p)) == [0, 1, 2, 3]
    eff = method.cell_efficiency(frame, cells, u, faces, np.array([0, 1, 2, 3, rod_cell]))
    assert np.allclose(eff[:4], eff[0], rtol=0.05)  # the 4 body sectors alike
    assert eff[4] == pytest.approx(2 * np.pi * 0.03 ** 2 * 0.5 / (0.6 * np.sqrt(130)), rel=0.03)
    assert eff[4] < 0.02 * eff[0]


def test_version_2_record_keeps_the_face_count_rule(method, cow):
    """Records written before ``min_efficiency`` existed (version 2) re-select their cells
    (``candidates: recompute``) by the face count alone: read so."""
    p = method.validate({})
    frame, u, cells = method.analyse(cow.vertices, cow.faces, p)
    assert len(method.candidate_cells(frame, cells, u, cow.faces, p)) < \
        len(method.candidate_cells(frame, cells, u, cow.faces, {**p, "min_efficiency": 0.0}))
    wm, rec = method.embed(cow, 2, candidates="recompute", min_efficiency=0.0)
    old = {**rec, "version": 2, "params": {k: v for k, v in rec["params"].items() if k != "min_efficiency"}}
    assert method.extract(wm, old).ber == 0.0
