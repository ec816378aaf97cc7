"""The ``distribution`` attacks (issue 13): storage, Draco, glTF, print-and-scan, voxel remeshing."""
import json
import struct
import warnings

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from attacks import apply_attack, list_attacks
from attacks.distribution import draco_step, sample_surface
from bench.cli import main
from bench.metrics import measure
from watermark.mesh import Mesh, load_mesh, save_mesh
from watermark.mesh_arrays import drop_unreferenced

DISTRIBUTION = ("draco", "float32", "gltf", "obj_text", "rescan", "voxel_remesh")

#: Small, fast settings for the attacks that rebuild the surface.
FAST = {"rescan": {"points": 3000, "depth": 6}, "voxel_remesh": {"resolution": 24}}


def _sphere(subdivisions=2, name="sphere"):
    s = trimesh.creation.icosphere(subdivisions=subdivisions)
    # irrational scale and offset: every coordinate needs all 53 bits
    return Mesh(s.vertices * np.pi + np.array([np.e, -np.sqrt(2), 1 / 3]), s.faces, name)


def _half_sphere():
    s = _sphere(3)
    z = s.vertices[s.faces].mean(axis=1)[:, 2] - s.vertices[:, 2].mean()
    return Mesh(*drop_unreferenced(s.vertices, s.faces[z > 0.3]), "half")


@pytest.fixture(scope="module")
def sphere2():
    return _sphere()


@pytest.fixture(scope="module")
def half():
    return _half_sphere()


def test_listed_in_family_distribution():
    fams = {a.name: a.family for a in list_attacks()}
    assert {n for n, f in fams.items() if f == "distribution"} == set(DISTRIBUTION)


def _bound(name: str, mesh: Mesh) -> float:
    """Upper bound on the Hausdorff distance (fraction of the diagonal) of each attack's output.

    float32 and glTF: a coordinate moves by at most 2^-24 of its magnitude; OBJ at 6 digits by
    5e-6 of it; Draco (14 bits) by half a step per axis, so sqrt(3)/2 steps per vertex; the
    voxel surface lies within one cell and the rescan within ``trim`` (2.5) sample spacings.
    """
    d = mesh.bbox_diagonal
    big = float(np.abs(mesh.vertices).max()) * np.sqrt(3) / d
    if name in ("float32", "gltf"):
        return 2.0**-24 * big
    if name == "obj_text":
        return 5e-6 * big
    if name == "draco":
        return np.sqrt(3) / 2 * draco_step(mesh, 14) / d + 2.0**-24 * big
    if name == "voxel_remesh":
        return float((mesh.bounds[1] - mesh.bounds[0]).max()) / FAST[name]["resolution"] / d
    return 2.5 * np.sqrt(mesh.face_areas.sum() / FAST[name]["points"]) / d


@pytest.mark.parametrize("fmt", ["ply", "obj", "off", "stl"])
@pytest.mark.parametrize("name", DISTRIBUTION)
@pytest.mark.slow
def test_cli_attack_every_format(tmp_path, fmt, name, sphere2, capsys):
    src = tmp_path / f"in.{fmt}"
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # STL: the float32 warning (tested below)
        save_mesh(sphere2, src)
        out = tmp_path / f"out.{fmt}"
        params = [a for k, v in FAST.get(name, {}).items() for a in ("--param", f"{k}={v}")]
        assert main(["attack", str(src), name, "--seed", "4", "--out", str(out), *params]) == 0
    printed = json.loads(capsys.readouterr().out)
    original, attacked = load_mesh(src), load_mesh(out)
    assert printed["n_vertices"] >= attacked.n_vertices > 0  # STL/OBJ reading may merge, never add
    assert measure(["hausdorff"], original, attacked)["hausdorff"] <= _bound(name, original)


@pytest.mark.parametrize("name", DISTRIBUTION)
@pytest.mark.slow
def test_cli_attack_mesh_with_boundary(tmp_path, name, half, capsys):
    assert half.boundary_vertices.any()
    src, out = tmp_path / "half.ply", tmp_path / "out.ply"
    save_mesh(half, src)
    params = [a for k, v in FAST.get(name, {}).items() for a in ("--param", f"{k}={v}")]
    assert main(["attack", str(src), name, "--seed", "2", "--out", str(out), *params]) == 0
    attacked = load_mesh(out)
    assert attacked.boundary_vertices.any()  # still open: nothing invented over the hole
    assert measure(["hausdorff"], half, attacked)["hausdorff"] <= _bound(name, half)


@pytest.mark.parametrize("name", ["float32", "gltf", "draco"])
def test_float32_storage_refuses_what_it_cannot_hold(tmp_path, name, sphere2, capsys):
    src = tmp_path / "huge.ply"
    save_mesh(sphere2.with_vertices(sphere2.vertices * 1e40), src)
    assert main(["attack", str(src), name, "--out", str(tmp_path / "out.ply")]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "exceed float32's range" in err


def test_float32_is_ieee_rounding(sphere2):
    out = apply_attack("float32", sphere2)
    assert np.array_equal(out.vertices, sphere2.vertices.astype(np.float32).astype(np.float64))
    assert np.array_equal(out.faces, sphere2.faces)
    assert not np.array_equal(out.vertices, sphere2.vertices)  # the irrational coordinates moved
    # an independent implementation: the C library's double -> float conversion through struct
    flat = sphere2.vertices.ravel()
    ref = [struct.unpack("<f", struct.pack("<f", x))[0] for x in flat[:200]]
    assert out.vertices.ravel()[:200].tolist() == ref
    assert np.array_equal(apply_attack("float32", out).vertices, out.vertices)  # idempotent


@pytest.mark.parametrize("digits", [4, 6, 8])
def test_obj_text_is_printf_g_rounding(digits, sphere2):
    out = apply_attack("obj_text", sphere2, digits=digits)
    expected = [float(f"%.{digits}g" % x) for x in sphere2.vertices.ravel()]
    assert out.n_vertices == sphere2.n_vertices  # no two vertices collide at these digits
    assert out.vertices.ravel().tolist() == expected
    assert np.array_equal(out.faces, sphere2.faces)


def test_obj_text_merges_what_rounding_makes_equal(sphere2):
    out = apply_attack("obj_text", sphere2, digits=1)
    assert out.n_vertices < sphere2.n_vertices
    expected = {float("%.1g" % x) for x in sphere2.vertices.ravel()}
    assert set(out.vertices.ravel().tolist()) <= expected
    assert len(np.unique(out.vertices, axis=0)) == out.n_vertices  # merged, as load_mesh does


@pytest.mark.parametrize("digits", [2, 6])
def test_obj_text_equals_a_real_obj_file_read_by_load_mesh(tmp_path, digits, sphere2):
    path = tmp_path / "m.obj"
    with open(path, "w") as fh:  # an OBJ as an exporter printing %g writes it, by hand
        for x, y, z in sphere2.vertices.tolist():
            fh.write(f"v %.{digits}g %.{digits}g %.{digits}g\n" % (x, y, z))
        for a, b, c in (sphere2.faces + 1).tolist():
            fh.write(f"f {a} {b} {c}\n")
    ref = load_mesh(path)
    out = apply_attack("obj_text", sphere2, digits=digits)
    assert np.array_equal(out.vertices, ref.vertices) and np.array_equal(out.faces, ref.faces)


def test_obj_text_17_digits_is_exact(sphere2):
    assert np.array_equal(apply_attack("obj_text", sphere2, digits=17).vertices, sphere2.vertices)


def test_gltf_is_float32_in_a_real_glb(sphere2):
    out = apply_attack("gltf", sphere2)
    ref = apply_attack("float32", sphere2)
    assert np.array_equal(out.vertices, ref.vertices) and np.array_equal(out.faces, ref.faces)


@pytest.mark.parametrize("bits", [8, 11, 14, 16])
@pytest.mark.slow
def test_draco_moves_no_vertex_beyond_half_a_step(bits, bunny):
    out = apply_attack("draco", bunny, quantization_bits=bits)
    step = draco_step(bunny, bits)
    assert out.n_vertices == bunny.n_vertices and out.n_faces == bunny.n_faces
    # Edgebreaker reorders: match every decoded vertex to its nearest original vertex
    dist, idx = cKDTree(bunny.vertices).query(out.vertices)
    f32 = 2.0 ** -23 * np.abs(bunny.vertices).max()  # the decoder's float32 output
    moved = np.abs(out.vertices - bunny.vertices[idx]).max(axis=0)
    assert (moved <= 0.5 * step + f32).all()
    assert dist.max() <= step
    if bits == 16:
        # the match is a bijection and the faces are the input's up to the renumbering
        assert len(np.unique(idx)) == bunny.n_vertices
        tri = {tuple(sorted(t)) for t in idx[out.faces].tolist()}
        assert tri == {tuple(sorted(t)) for t in bunny.faces.tolist()}


def test_draco_reorders_unless_preserve_order(bunny):
    shuffled = apply_attack("draco", bunny, quantization_bits=16)
    assert np.abs(shuffled.vertices - bunny.vertices).max() > 100 * draco_step(bunny, 16)
    kept = apply_attack("draco", bunny, quantization_bits=16, preserve_order=True)
    assert np.abs(kept.vertices - bunny.vertices).max() <= 0.5 * draco_step(bunny, 16) + 1e-7
    assert np.array_equal(kept.faces, bunny.faces)


def test_sample_surface_is_uniform_by_area():
    # a unit square (2 triangles) and a far triangle of area 3: 3/4 of the samples land on it
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [10, 0, 0], [13, 0, 0], [10, 2, 0]], float)
    m = Mesh(v, np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6]]))
    p, n = sample_surface(m, 20000, np.random.default_rng(0))
    share = (p[:, 0] >= 10).mean()
    assert abs(share - 0.75) < 4 * np.sqrt(0.75 * 0.25 / 20000)
    assert np.allclose(n, [0, 0, 1])
    inside = p[p[:, 0] < 10]
    assert (inside >= 0).all() and (inside <= 1).all()


@pytest.mark.slow
def test_rescan_closed_near_and_seeded(sphere2):
    a = apply_attack("rescan", sphere2, seed=7, **FAST["rescan"])
    b = apply_attack("rescan", sphere2, seed=7, **FAST["rescan"])
    c = apply_attack("rescan", sphere2, seed=8, **FAST["rescan"])
    assert np.array_equal(a.vertices, b.vertices) and np.array_equal(a.faces, b.faces)
    assert not np.array_equal(a.vertices, c.vertices)
    assert not a.boundary_vertices.any()  # a closed input is rebuilt closed
    # within the sample spacing sqrt(area / points) of the input
    spacing = np.sqrt(sphere2.face_areas.sum() / FAST["rescan"]["points"]) / sphere2.bbox_diagonal
    assert measure(["hausdorff"], sphere2, a)["hausdorff"] < spacing


@pytest.mark.slow
def test_rescan_noise_moves_the_surface(sphere2):
    quiet = apply_attack("rescan", sphere2, seed=1, noise=0.0, **FAST["rescan"])
    loud = apply_attack("rescan", sphere2, seed=1, noise=0.005, **FAST["rescan"])
    assert measure(["mrms"], sphere2, loud)["mrms"] > 2 * measure(["mrms"], sphere2, quiet)["mrms"]


@pytest.mark.parametrize("resolution", [16, 32])
def test_voxel_remesh_closed_and_within_a_cell(resolution, sphere2):
    out = apply_attack("voxel_remesh", sphere2, resolution=resolution)
    assert not out.boundary_vertices.any()
    cell = (sphere2.bounds[1] - sphere2.bounds[0]).max() / resolution / sphere2.bbox_diagonal
    assert measure(["hausdorff"], sphere2, out)["hausdorff"] < cell
    # a finer grid follows the surface more closely
    if resolution == 32:
        coarse = apply_attack("voxel_remesh", sphere2, resolution=16)
        assert measure(["mrms"], sphere2, out)["mrms"] < measure(["mrms"], sphere2, coarse)["mrms"]


@pytest.mark.parametrize("name", ["distribution.yaml", "distribution-quick.yaml"])
def test_configs_cover_every_distribution_attack(name):
    from pathlib import Path

    from bench.sweep.config import load_config

    cfg, _ = load_config(Path(__file__).resolve().parents[1] / "configs" / name)
    assert {a.name for a in cfg.attacks} >= set(DISTRIBUTION)
    assert {m.name for m in cfg.methods} == {"average_normal", "cho2007_mean", "cho2007_variance"}
    assert all(m.calibrate is not None and m.calibrate.target == 0.0002 for m in cfg.methods)
