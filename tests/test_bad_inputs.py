"""Issue 8, bad input: every file of the bad-mesh corpus (``tests/data/bad``, written by
``tests/data/make_bad.py``) loads with a documented repair or fails with one clear message naming
the file; the CLI exits 2 with no traceback and writes nothing; every method and attack handles
the awkward-but-valid meshes or refuses them with a ``MeshmarkError`` (never NaN, never another
exception type). The table in ``docs/reliability.md`` lists the same cases."""
from __future__ import annotations

import importlib.util
import json
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from attacks import apply_attack, list_attacks
from bench.cli import main
from bench.metrics import measure
from watermark.base import get_method
from watermark.errors import EmbeddingError, MeshError, MeshmarkError
from watermark.mesh import Mesh, load_mesh, load_mesh_with_report, save_mesh
from watermark.mesh_arrays import clean_arrays

DATA = Path(__file__).resolve().parent / "data"
BAD = DATA / "bad"
MESHMARK = Path(sys.executable).with_name("meshmark")


def _import_make_bad():
    spec = importlib.util.spec_from_file_location("make_bad", DATA / "make_bad.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


make_bad = _import_make_bad()

# file -> (outcome, text): "error" (MeshError whose message holds the text), "repair" (loads; one
# repair holds the text), "ok" (loads with no repair; a note holds the text when it is not None)
EXPECTED = {
    "empty.ply": ("error", "the file is empty"),
    "empty.obj": ("error", "the file is empty"),
    "comments_only.obj": ("error", "holds no vertices and no faces"),
    "whitespace_only.off": ("error", "the file holds only whitespace"),
    "zero_faces.off": ("error", "4 vertices but no faces (a point cloud is not a mesh)"),
    "zero_faces.ply": ("error", "4 vertices but no faces (a point cloud is not a mesh)"),
    "point_cloud.ply": ("error", "146 vertices but no faces (a point cloud is not a mesh)"),
    "point_cloud.obj": ("error", "146 vertices but no faces (a point cloud is not a mesh)"),
    "truncated.ply": ("error", "cannot be read as PLY (corrupt or truncated?)"),
    "truncated_faces.ply": ("error", "cannot be read as PLY (corrupt or truncated?)"),
    "truncated_header.ply": ("error", "the header has no 'end_header' line"),
    "truncated_ascii.ply": ("error", "truncated: the header declares 4 vertices and 4 faces (8 records), "
                                     "the file holds 6 data lines"),
    "truncated.off": ("error", "truncated: the header declares 4 vertices and 4 faces, the file holds "
                               "4 vertex lines and 2 face lines"),
    "truncated.obj": ("error", "line 8: a face with 2 corners, 3 needed (truncated file?)"),
    "truncated_binary.stl": ("error", "not an STL file, or a truncated one"),
    "truncated_ascii.stl": ("error", "truncated ASCII STL: no 'endsolid' line"),
    "garbage.ply": ("error", "not a PLY file (it does not start with 'ply')"),
    "garbage.stl": ("error", "not an STL file, or a truncated one"),
    "garbage.obj": ("error", "not a text OBJ file (it holds binary data)"),
    "garbage.off": ("error", "not a text OFF file (it holds binary data)"),
    "garbage_ascii.obj": ("error", "line 2: vertex 'v one two three' is not three numbers"),
    "not_an_off.off": ("error", "not an OFF file (it starts with 'v', expected 'OFF')"),
    "binary_off.off": ("error", "binary OFF is not supported"),
    "unsupported.xyz": ("error", "unsupported format '.xyz'"),
    "nan_coords.obj": ("error", "NaN or infinite coordinates on 1 vertex used by faces"),
    "inf_coords.off": ("error", "NaN or infinite coordinates on 1 vertex used by faces"),
    "inf_coords.ply": ("error", "NaN or infinite coordinates on 1 vertex used by faces"),
    "overflow_coords.off": ("error", "coordinates up to 1e+200 exceed 1e+150"),
    "nan_unreferenced.obj": ("repair", "dropped 1 vertex that no face uses (1 with NaN/inf coordinates)"),
    "index_out_of_range.off": ("error", "line 10: face index 7 is out of range: the file has 4 vertices"),
    "index_out_of_range.obj": ("error", "line 8: face index 8 is out of range: the file has 4 vertices"),
    "index_out_of_range.ply": ("error", "face index out of range (min 0, max 7, 4 vertices)"),
    "negative_index.off": ("error", "line 7: face index -1 is out of range"),
    "index_zero.obj": ("error", "line 5: face index 0 (OBJ indices start at 1)"),
    "short_face.ply": ("error", "face record 3: a face with 2 corners, 3 needed"),
    "quads.obj": ("repair", "triangulated 6 polygon faces (more than 3 corners) as fans from their first "
                            "corner (6 faces became 12 triangles)"),
    "quads_binary.ply": ("repair", "triangulated polygon faces (more than 3 corners) as fans from their first "
                                   "corner (6 faces became 12 triangles)"),
    "polygons.off": ("repair", "triangulated 7 polygon faces (more than 3 corners) as fans from their first "
                               "corner (7 faces became 16 triangles)"),
    "mixed_polygons.ply": ("repair", "triangulated 5 polygon faces (more than 3 corners) as fans from their "
                                     "first corner (7 faces became 12 triangles)"),
    "duplicate_faces.obj": ("repair", "dropped 3 duplicate faces (the same corners as an earlier face)"),
    "repeated_index_faces.off": ("repair", "dropped 2 degenerate faces with a repeated corner"),
    "only_degenerate.obj": ("error", "no faces left after dropping 2 degenerate or duplicate faces"),
    "duplicate_vertices.obj": ("repair", "merged 1 vertex into an earlier vertex with the same coordinates"),
    "tetra_ascii.stl": ("repair", "merged 8 vertices into an earlier vertex with the same coordinates"),
    "latin1_comment.obj": ("ok", None),
    "awkward_boundary.obj": ("ok", "16 boundary edges (the surface is open)"),
    "awkward_components.obj": ("ok", "3 connected components"),
    "awkward_nonmanifold_edge.off": ("ok", "1 non-manifold edge (more than two faces)"),
    "awkward_nonmanifold_vertex.ply": ("ok", "1 non-manifold vertex (the faces around it form several fans)"),
    "awkward_zero_area_faces.obj": ("ok", "6 zero-area faces (kept)"),
    "awkward_coincident_vertices.off": ("repair", "merged 16 vertices into an earlier vertex with the same "
                                                  "coordinates"),
    "awkward_planar.obj": ("ok", "36 boundary edges (the surface is open)"),
    "awkward_huge_scale.ply": ("ok", None),
    "awkward_tiny_scale.ply": ("ok", None),
}
ERRORS = sorted(k for k, (outcome, _) in EXPECTED.items() if outcome == "error")
LOADABLE = sorted(k for k, (outcome, _) in EXPECTED.items() if outcome != "error")


# -- the corpus ----------------------------------------------------------------------------------
def test_corpus_is_what_the_script_writes():
    """The committed files are exactly what make_bad.py generates (deterministic, nothing stale)."""
    files = make_bad.all_files()
    on_disk = {p.name for p in BAD.iterdir()}
    assert on_disk == set(files), "rerun: python tests/data/make_bad.py"
    for name, data in files.items():
        assert (BAD / name).read_bytes() == data, name
    assert max(len(d) for d in files.values()) < 32_000  # small, commit-able files


def test_script_regenerates_the_same_bytes(tmp_path):
    a = make_bad.write_corpus(tmp_path / "a")
    b = make_bad.write_corpus(tmp_path / "b")
    assert sorted(a) == sorted(b)
    assert all(a[k].read_bytes() == b[k].read_bytes() for k in a)


def test_every_corpus_file_has_an_expectation():
    assert set(EXPECTED) == set(make_bad.all_files())


# -- loading -------------------------------------------------------------------------------------
@pytest.mark.parametrize("name", ERRORS)
def test_bad_file_fails_with_one_clear_message(name):
    path = BAD / name
    with pytest.raises(MeshError) as info:
        load_mesh(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}: "), msg  # names the file first
    assert EXPECTED[name][1] in msg
    assert "\n" not in msg and len(msg) < 300
    with pytest.raises(MeshError):
        load_mesh_with_report(path)


@pytest.mark.parametrize("name", LOADABLE)
def test_loadable_file_reports_its_repairs(name):
    outcome, text = EXPECTED[name]
    mesh, report = load_mesh_with_report(BAD / name)
    assert isinstance(mesh, Mesh) and mesh.n_faces > 0
    assert np.isfinite(mesh.vertices).all()
    f = mesh.faces
    assert not ((f[:, 0] == f[:, 1]) | (f[:, 1] == f[:, 2]) | (f[:, 0] == f[:, 2])).any()
    assert len(np.unique(np.sort(f, axis=1), axis=0)) == len(f)  # no duplicate faces
    assert len(np.unique(mesh.vertices, axis=0)) == mesh.n_vertices  # no duplicate vertices
    assert np.unique(f).size == mesh.n_vertices  # no unreferenced vertices
    if outcome == "repair":
        assert any(text in r for r in report.repairs), report.repairs
    else:
        assert report.repairs == []
        if text is not None:
            assert text in report.notes, report.notes
    d = report.to_dict()
    assert json.loads(json.dumps(d)) == d
    assert d["path"] == str(BAD / name) and d["format"] == name.rsplit(".", 1)[1].upper()
    # load_mesh gives the same mesh as load_mesh_with_report
    assert load_mesh(BAD / name).sha256 == mesh.sha256


def test_triangulation_is_a_fan_from_the_first_corner():
    mesh, _ = load_mesh_with_report(BAD / "quads.obj")
    assert mesh.n_faces == 12 and not mesh.boundary_vertices.any()  # a closed cube
    assert mesh.faces[:2].tolist() == [[0, 1, 3], [0, 3, 2]]  # f 1 2 4 3 -> (1 2 4) (1 4 3)
    prism, _ = load_mesh_with_report(BAD / "polygons.off")
    assert prism.n_faces == 16 and not prism.boundary_vertices.any()
    assert abs(prism.face_areas.sum() - (2 * 2.5 * math.sin(2 * math.pi / 5) + 5 * 2 * math.sin(math.pi / 5))) < 1e-6


def test_missing_directory_and_unknown_builtin(tmp_path):
    with pytest.raises(MeshError, match=r"no such file"):
        load_mesh(tmp_path / "nothere.ply")
    (tmp_path / "folder.ply").mkdir()
    with pytest.raises(MeshError, match=r"folder.ply: not a regular file"):
        load_mesh(tmp_path / "folder.ply")
    with pytest.raises(MeshError, match=r"unknown built-in model 'pymeshlab:cwo'; known: pymeshlab:bunny"):
        load_mesh("pymeshlab:cwo")


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads files whatever their permissions")
def test_unreadable_file(tmp_path):
    p = tmp_path / "locked.off"
    p.write_bytes((BAD / "polygons.off").read_bytes())
    p.chmod(0)
    with pytest.raises(MeshError, match="cannot read: Permission denied"):
        load_mesh(p)


def test_builtin_models_report_what_loading_changes():
    _, cow = load_mesh_with_report("pymeshlab:cow")
    assert cow.repairs == ["merged 1 vertex into an earlier vertex with the same coordinates"]
    assert cow.source == "pymeshlab:cow" and cow.path.endswith("cow.obj")
    _, airplane = load_mesh_with_report("pymeshlab:airplane")
    assert airplane.repairs == ["dropped 1617 vertices that no face uses"]


def test_clean_arrays_lists_each_repair_in_order():
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [0, 0, 0], [np.nan, 0, 0]], dtype=float)
    f = np.array([[0, 2, 1], [4, 1, 3], [0, 3, 2], [1, 2, 3], [1, 2, 3], [3, 2, 1], [0, 4, 1]])
    repairs = []
    v2, f2 = clean_arrays(v, f, where="arrays", repairs=repairs)
    assert repairs == [
        "dropped 1 vertex that no face uses (1 with NaN/inf coordinates)",
        "merged 1 vertex into an earlier vertex with the same coordinates",
        "dropped 1 degenerate face with a repeated corner",
        "dropped 2 duplicate faces (the same corners as an earlier face)",
    ]
    assert v2.shape == (4, 3) and f2.tolist() == [[0, 2, 1], [0, 1, 3], [0, 3, 2], [1, 2, 3]]
    clean = []
    assert clean_arrays(v2, f2, repairs=clean)[1].tolist() == f2.tolist() and clean == []


@pytest.mark.parametrize("vertices, faces, message", [
    ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], "vertices have NaN or infinite coordinates"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 3]], "face index out of range"),
    ([[0, 0, 0], [1, 0, 0], [0, 1, 0]], [[0, 1, 2, 0]], "faces must be triangles"),
    ([[0, 0], [1, 0], [0, 1]], [[0, 1, 2]], "vertices must have shape"),
    ([[0, 0, 0]], np.zeros((0, 3), int), "no faces"),
])
def test_mesh_value_refuses_bad_arrays(vertices, faces, message):
    with pytest.raises(MeshError, match=message):
        Mesh(np.asarray(vertices, float), np.asarray(faces), "arrays")


# -- the CLI on bad files --------------------------------------------------------------------------
@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A clean mesh file and the record of its watermark (for extract)."""
    d = tmp_path_factory.mktemp("good")
    v, f = make_bad.uv_sphere(16, 24)
    path = save_mesh(Mesh(v, f, "sphere"), d / "sphere.off")
    assert main(["embed", str(path), "--method", "cho2007_mean", "--key", "3", "--param", "n_bits=8",
                 "--out", str(d / "wm.ply")]) == 0
    return path, d / "wm.json"


def _commands(bad: Path, good: Path, record: Path, out: Path):
    yield "embed", ["embed", str(bad), "--method", "average_normal", "--key", "1", "--out", str(out / "wm.ply")]
    yield "extract", ["extract", str(bad), "--record", str(record)]
    yield "extract-original", ["extract", str(good), "--record", str(record), "--original", str(bad)]
    yield "distortion", ["distortion", str(bad), str(good)]
    yield "distortion-other", ["distortion", str(good), str(bad)]
    yield "attack", ["attack", str(bad), "noise_uniform", "--out", str(out / "attacked.off")]


@pytest.mark.parametrize("name", ERRORS)
def test_cli_exits_2_with_one_line_and_writes_nothing(name, good, tmp_path, capsys):
    good_mesh, record = good
    out = tmp_path / "out"
    for label, argv in _commands(BAD / name, good_mesh, record, out):
        assert main(argv) == 2, label
        captured = capsys.readouterr()
        lines = captured.err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("meshmark: error: "), (label, captured.err)
        assert str(BAD / name) in lines[0] and EXPECTED[name][1] in lines[0], (label, lines[0])
        assert captured.out == "", label
        assert not out.exists() or list(out.iterdir()) == [], (label, list(out.iterdir()))


@pytest.mark.parametrize("name", LOADABLE)
def test_cli_on_repaired_files(name, capsys):
    assert main(["distortion", str(BAD / name), str(BAD / name)]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res == {"mrms": 0.0, "hausdorff": 0.0}


@pytest.mark.parametrize("command, name", [
    ("embed", "garbage.stl"), ("extract", "truncated.off"), ("distortion", "nan_coords.obj"),
    ("attack", "index_out_of_range.ply"),
])
@pytest.mark.slow
def test_cli_subprocess_exit_2_no_traceback(command, name, good, tmp_path):
    """The real entry point: exit status 2, one line on stderr, no traceback, no output file."""
    good_mesh, record = good
    out = tmp_path / "out"
    argv = dict(_commands(BAD / name, good_mesh, record, out))[command]
    proc = subprocess.run([str(MESHMARK), *argv], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("meshmark: error: ")
    assert str(BAD / name) in proc.stderr
    assert not out.exists()


# -- methods and attacks on awkward but valid meshes ---------------------------------------------------
AWKWARD = {name: Mesh(v, f, name) for name, (v, f) in make_bad.awkward_meshes(12, 17).items()}

#: attack parameters for the sweep below: defaults, except a coarser remeshing (speed)
ATTACK_PARAMS = {"remesh": {"target_edge": 0.05}, "chain": {"steps": [{"attack": "noise_uniform"},
                                                                      {"attack": "smooth_laplacian"}]}}
#: (attack, mesh) pairs refused with a MeshmarkError: the pymeshlab subdivision filters need
#: an edge-manifold mesh (a duplicate face or a repeated corner makes an edge non-manifold)
REFUSED = {(a, m) for a in ("subdivide_loop", "subdivide_midpoint")
           for m in ("nonmanifold_edge", "duplicate_faces", "repeated_index_faces")}
#: the Lindstrom-Turk collapse needs an oriented 2-manifold (CGAL's precondition): a repeated
#: corner, a third face on an edge, two fans at one vertex (also where copies of coincident
#: vertices split a fan) are refused
REFUSED |= {("simplify_lindstrom_turk", m) for m in ("nonmanifold_edge", "duplicate_faces", "repeated_index_faces",
                                                     "nonmanifold_vertex", "coincident_vertices")}
#: method parameters: Cho 2007 with 16 bins and at most 2000 k steps (64 bins on ~200 vertices
#: leave bins empty or unreachable; that works too, only slowly: the k search runs to max_iter,
#: 20000 steps, for every unreachable bin in every pass)
METHOD_PARAMS = {"average_normal": {}, "cho2007_mean": {"n_bits": 16, "max_iter": 2000},
                 "cho2007_variance": {"n_bits": 16, "max_iter": 2000}}


def _all_finite(d: dict) -> bool:
    return all(math.isfinite(v) for v in d.values() if isinstance(v, float))


@pytest.mark.parametrize("attack", [a.name for a in list_attacks() if a.knows == "nothing"])
@pytest.mark.slow
def test_attack_handles_awkward_meshes(attack):
    refused = set()
    for name, mesh in AWKWARD.items():
        try:
            out = apply_attack(attack, mesh, 5, **ATTACK_PARAMS.get(attack, {}))
        except MeshmarkError as exc:
            assert "\n" not in str(exc)
            refused.add((attack, name))
            continue
        assert isinstance(out, Mesh) and out.n_faces > 0
        assert np.isfinite(out.vertices).all(), name
    assert refused == {r for r in REFUSED if r[0] == attack}


@pytest.mark.parametrize("method", sorted(METHOD_PARAMS))
@pytest.mark.slow
def test_method_handles_awkward_meshes(method):
    m = get_method(method)
    for name, mesh in AWKWARD.items():
        if method == "average_normal" and name == "planar":  # sin(beta) = 0 everywhere: refused (issue 16)
            with pytest.raises(EmbeddingError, match="planar"):
                m.embed(mesh, 11, **METHOD_PARAMS[method])
            continue
        wm, record = m.embed(mesh, 11, **METHOD_PARAMS[method])
        assert np.isfinite(wm.vertices).all(), name
        assert _all_finite(measure(["mrms", "hausdorff", "msdm2"], mesh, wm)), name
        json.dumps(record)
        # the same connectivity, reordered (nearest), cropped (closest point), remeshed by √3
        for attack, params in (("none", {}), ("reorder", {}), ("crop", {"keep": 0.9}), ("subdivide_sqrt3", {})):
            tested = apply_attack(attack, wm, 2, **params)
            res = m.extract(tested, record, mesh)
            assert _all_finite(res.to_dict()), (name, attack, res)
            assert -1.0 <= res.rho <= 1.0
        rho = m.extract(wm, record, mesh).rho
        if method == "average_normal":
            assert rho == 1.0, name
        elif record["converged"] and not record["failed_bins"]:
            assert rho == 1.0, name
        else:  # e.g. the fin of nonmanifold_edge sticks out: most norm bins are empty
            assert record["failed_bins"], name


@pytest.mark.parametrize("name", [k for k in LOADABLE if k.startswith("awkward_")])
def test_methods_on_awkward_files(name):
    mesh = load_mesh(BAD / name)
    for method, params in METHOD_PARAMS.items():
        m = get_method(method)
        if method == "average_normal" and name == "awkward_planar.obj":  # refused (issue 16)
            with pytest.raises(EmbeddingError, match="planar"):
                m.embed(mesh, 4, **params)
            continue
        wm, record = m.embed(mesh, 4, **params)  # none of the others is refused
        res = m.extract(wm, record, mesh)
        assert _all_finite(res.to_dict()), (method, res)
