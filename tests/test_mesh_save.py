"""Full-precision output (issue 13 item 1, issue 16): every file meshmark writes reads back exactly."""
import warnings

import numpy as np
import pytest
import trimesh

from watermark.base import get_method
from watermark.mesh import Mesh, load_mesh, save_mesh


def _awkward():
    """642 vertices whose coordinates need all 53 bits, plus extreme magnitudes and a signed zero."""
    s = trimesh.creation.icosphere(3)
    rng = np.random.default_rng(0)
    v = s.vertices * np.pi + rng.normal(scale=1e-9, size=s.vertices.shape)
    v[0] = [1e-300, -0.0, 5e-324]      # tiny, negative zero, the smallest subnormal
    v[1] = [1e149, -1e149, 123456789.123456789]
    return Mesh(v, s.faces, "awkward")


@pytest.mark.parametrize("fmt", ["ply", "obj", "off"])
def test_float64_formats_round_trip_exactly(tmp_path, fmt):
    m = _awkward()
    path = save_mesh(m, tmp_path / f"m.{fmt}")
    back = load_mesh(path)
    assert back.vertices.tobytes() == m.vertices.tobytes()  # bit for bit, the signed zero included
    assert np.array_equal(back.faces, m.faces)


def test_ply_is_binary_double_and_other_readers_agree(tmp_path):
    m = _awkward()
    path = save_mesh(m, tmp_path / "m.ply")
    head = path.read_bytes()[:400]
    assert b"format binary_little_endian 1.0" in head
    assert head.count(b"property double") == 3 and b"property float" not in head
    # trimesh's own PLY reader (an independent parser) sees the same float64 values
    tm = trimesh.load(str(path), process=False)
    assert tm.vertices.dtype == np.float64 and np.array_equal(tm.vertices, m.vertices)
    assert np.array_equal(tm.faces, m.faces)
    # and so does MeshLab's (vcglib's) PLY importer
    import pymeshlab

    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(path))
    assert np.array_equal(ms.current_mesh().vertex_matrix(), m.vertices)
    assert np.array_equal(ms.current_mesh().face_matrix(), m.faces)
    # size: header + 24 bytes per vertex + (1 + 12) bytes per face
    body = len(path.read_bytes()) - (path.read_bytes().index(b"end_header\n") + len(b"end_header\n"))
    assert body == 24 * m.n_vertices + 13 * m.n_faces


def test_stl_is_float32_and_says_so(tmp_path):
    a = _awkward()
    v = a.vertices.copy()
    v[1] = [1e30, -1e-30, 123456789.123456789]  # within float32's range
    m = Mesh(v, a.faces)
    with pytest.warns(UserWarning, match="STL stores float32"):
        path = save_mesh(m, tmp_path / "m.stl")
    back = load_mesh(path)
    # STL has no shared vertices: compare the triangles' corners, which are float32 roundings
    assert np.array_equal(back.vertices[back.faces], m.vertices[m.faces].astype(np.float32).astype(np.float64))


def test_stl_refuses_what_float32_cannot_hold(tmp_path):
    from watermark.errors import MeshError

    with pytest.raises(MeshError, match="exceed float32's range"):
        save_mesh(_awkward(), tmp_path / "m.stl")  # 1e149 would be written as inf
    assert not list(tmp_path.iterdir())  # nothing left behind


def test_stl_without_rounding_is_silent(tmp_path):
    s = trimesh.creation.box()  # coordinates +-0.5: exact in float32
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        save_mesh(Mesh(s.vertices, s.faces), tmp_path / "box.stl")


@pytest.mark.parametrize("fmt", ["ply", "obj", "off"])
@pytest.mark.parametrize("method", ["average_normal", "cho2007_mean", "cho2007_variance"])
@pytest.mark.slow
def test_embed_write_read_extract_is_lossless(tmp_path, fmt, method, bunny):
    meth = get_method(method)
    wm, record = meth.embed(bunny, 11)
    back = load_mesh(save_mesh(wm, tmp_path / f"wm.{fmt}"))
    assert back.vertices.tobytes() == wm.vertices.tobytes()
    res = meth.extract(back, record, None if meth.blind else bunny)
    assert res.rho == 1.0
    if res.ber is not None:
        assert res.ber == 0.0
