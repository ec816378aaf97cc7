"""Issue 16, items 1-3: the embedding checks itself, the frame is stable or refused, permutations
are lossless.

The awkward meshes of the issue (an icosphere, two copies side by side, a half sphere, the same
with two degenerate or ten duplicate faces, scaled by 1e9 and 1e-9) must each either read back
rho = 1 from the mesh as stored or be refused with one line, in memory (both storages) and
through the command line (embed, then extract from the written file against the original).
"""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh

from attacks import apply_attack
from bench.cli import main as cli_main
from bench.sweep.runner import Group, embed_group
from watermark.align import vertex_permutation
from watermark.base import get_method
from watermark.errors import EmbeddingError, MeshmarkError
from watermark.frame import frame_condition
from watermark.mesh import Mesh, load_mesh, save_mesh
from watermark.mesh_arrays import clean_arrays
from watermark.selfcheck import check_embedding, stored

METHODS = ("average_normal", "cho2007_mean", "cho2007_variance")


def _icosphere():
    t = trimesh.creation.icosphere(subdivisions=3)
    return np.asarray(t.vertices, dtype=np.float64), np.asarray(t.faces, dtype=np.int64)


def _half(v, f):
    keep = (v[f][:, :, 2] >= -1e-9).all(axis=1)
    hf = f[keep]
    used = np.unique(hf)
    remap = np.full(len(v), -1)
    remap[used] = np.arange(len(used))
    return v[used], remap[hf]


def awkward_cases() -> dict[str, tuple[np.ndarray, np.ndarray]]:
    v, f = _icosphere()
    hv, hf = _half(v, f)
    edge = hf[:2, :2]  # two zero-area faces: each edge with a new vertex at its midpoint
    degen_v = np.r_[hv, hv[edge].mean(axis=1)]
    degen_f = np.r_[hf, np.c_[edge, len(hv) + np.arange(2)]]
    return {
        "icosphere": (v, f),
        "two_copies": (np.r_[v, v + [3.0, 0.0, 0.0]], np.r_[f, f + len(v)]),
        "half_sphere": (hv, hf),
        "half_two_degenerate": (degen_v, degen_f),
        "half_ten_duplicates": (hv, np.r_[hf, hf[:10]]),
        "icosphere_1e9": (v * 1e9, f),
        "icosphere_1e-9": (v * 1e-9, f),
    }


CASES = awkward_cases()


def _mesh(name, float32_original=False) -> Mesh:
    v, f = CASES[name]
    if float32_original:  # what trimesh's PLY export of the original gives
        v = v.astype(np.float32).astype(np.float64)
    return Mesh(*clean_arrays(v, f), name)


def _one_line(msg: str) -> None:
    assert msg and "\n" not in msg.strip(), msg


# -- item 1 + 2, in memory ---------------------------------------------------------------------

@pytest.mark.parametrize("float32_original", [False, True], ids=["exact", "float32-original"])
@pytest.mark.parametrize("name", list(CASES))
def test_awkward_mesh_reads_back_one_or_is_refused(name, float32_original):
    """Default average_normal: rho = 1 from the mesh stored as float64 and as float32, or refused."""
    m = get_method("average_normal")
    mesh = _mesh(name, float32_original)
    try:
        wm, rec = m.embed(mesh, 1)
    except EmbeddingError as exc:
        _one_line(str(exc))
        return
    for storage in ("float64", "float32"):
        check_embedding(m, mesh, wm, rec, storage=storage)  # raises unless rho = 1
        res = m.extract(stored(wm, storage), rec, mesh)
        assert res.rho == 1.0 and res.extra["erasures"] == 0


def test_paper_conditioning_fails_and_the_check_says_so():
    """conditioning=paper is the old behaviour: on the exact icosphere the frame/amplitudes do not
    read back (the issue's rho 0.56-0.81); check_embedding refuses it with one line."""
    m = get_method("average_normal")
    mesh = _mesh("icosphere")
    wm, rec = m.embed(mesh, 1, conditioning="paper")
    assert m.extract(wm, rec, mesh).rho < 1.0  # the failure the guard prevents
    with pytest.raises(EmbeddingError) as err:
        check_embedding(m, mesh, wm, rec, storage="float32")
    _one_line(str(err.value))
    assert "rho" in str(err.value) and "self-check" in str(err.value)


def test_float32_only_failure_is_named_as_a_storage_problem():
    """A mark that reads 1 in memory but not after float32 rounding: the message says so."""
    m = get_method("average_normal")
    mesh = _mesh("two_copies", float32_original=True)
    wm, rec = m.embed(mesh, 1, conditioning="paper")
    check_embedding(m, mesh, wm, rec, storage="float64")
    with pytest.raises(EmbeddingError, match="does not survive float32 storage"):
        check_embedding(m, mesh, wm, rec, storage="float32")


def test_symmetric_region_is_measured_and_replaced():
    """Two icospheres side by side: the paper's region is a 5-fold symmetric patch whose third
    moment (the sign of u) is zero to rounding; frame_condition reports a sign margin < 1, and
    the guard moves the region to another seed, whose frame is measured stable."""
    m = get_method("average_normal")
    mesh = _mesh("two_copies")
    region_paper = np.asarray(m.embed(mesh, 1, conditioning="paper")[1]["region"])
    delta = 2.0 ** -24 * float(np.abs(mesh.vertices).max())
    bad = frame_condition(mesh.vertices, mesh.faces, region_paper, delta)
    assert bad.sign_margin < 1.0 and bad.sensitivity > 0.1  # the sign of u flips under rounding
    region = np.asarray(m.embed(mesh, 1)[1]["region"])
    assert not np.array_equal(region, region_paper)
    good = frame_condition(mesh.vertices, mesh.faces, region, delta)
    assert good.sign_margin >= 4 and good.sensitivity < 1e-4


def test_frame_condition_of_a_well_defined_region():
    """A random-looking patch (the bunny's region) is well conditioned at float32 precision."""
    m = get_method("average_normal")
    bunny = load_mesh("pymeshlab:bunny")
    region = np.asarray(m.embed(bunny, 5)[1]["region"])
    c = frame_condition(bunny.vertices, bunny.faces, region, 2.0 ** -24 * float(np.abs(bunny.vertices).max()))
    assert c.sign_margin > 4 and c.theta < 1e-2 and c.sensitivity < 1e-5 and 0 < c.gap < 1


def test_guard_leaves_well_conditioned_meshes_unchanged():
    """On the nightly models the guard accepts the paper's region and selection: same vertices."""
    m = get_method("average_normal")
    for spec in ("pymeshlab:bunny", "pymeshlab:cow"):
        mesh = load_mesh(spec)
        a, _ = m.embed(mesh, 3)
        b, _ = m.embed(mesh, 3, conditioning="paper")
        assert np.array_equal(a.vertices, b.vertices), spec


def test_planar_mesh_is_refused():
    rng = np.random.default_rng(0)
    from scipy.spatial import Delaunay

    xy = rng.uniform(size=(200, 2))
    mesh = Mesh(np.c_[xy, np.zeros(len(xy))], Delaunay(xy).simplices.astype(np.int64), "plane")
    with pytest.raises(EmbeddingError, match="planar") as err:
        get_method("average_normal").embed(mesh, 1)
    _one_line(str(err.value))


def test_self_check_passes_for_every_method_on_the_bunny():
    bunny = load_mesh("pymeshlab:bunny")
    for name in METHODS:
        m = get_method(name)
        wm, rec = m.embed(bunny, 11)
        for storage in ("float64", "float32"):
            check_embedding(m, bunny, wm, rec, storage=storage)


def test_cho_embedding_that_misses_a_bin_is_refused():
    """Cho 2007 on the cow with key 1 cannot move its outermost bin (the record's failed_bins):
    without attack it reads rho 0.969, so the self-check refuses it and names the bins."""
    m = get_method("cho2007_mean")
    cow = load_mesh("pymeshlab:cow")
    wm, rec = m.embed(cow, 1)
    assert rec["failed_bins"] and m.extract(wm, rec, cow).rho < 1.0
    with pytest.raises(EmbeddingError, match="could not move") as err:
        check_embedding(m, cow, wm, rec)
    _one_line(str(err.value))


# -- item 1: the CLI and the sweep ---------------------------------------------------------------

@pytest.mark.parametrize("name", list(CASES))
def test_cli_embed_reads_back_from_its_file_or_exits_2(name, tmp_path, capsys):
    """meshmark embed, then meshmark extract of the written file against the original."""
    v, f = CASES[name]
    src = tmp_path / f"{name}.ply"
    trimesh.Trimesh(v, f, process=False).export(src)  # float32 PLY, with the duplicate/degenerate faces
    out = tmp_path / "wm.ply"
    capsys.readouterr()
    rc = cli_main(["embed", str(src), "--method", "average_normal", "--key", "4", "--out", str(out)])
    cap = capsys.readouterr()
    if rc == 2:
        _one_line(cap.err)
        assert cap.err.startswith("meshmark: error: ") and not out.exists()
        assert not out.with_suffix(".json").exists()
        return
    assert rc == 0, cap.err
    rc = cli_main(["extract", str(out), "--record", str(out.with_suffix(".json")), "--original", str(src)])
    res = json.loads(capsys.readouterr().out)
    assert rc == 0 and res["rho"] == 1.0


def test_cli_embed_refusal_leaves_no_files(tmp_path, capsys):
    """A failing self-check (forced: conditioning=paper on the exact icosphere) exits 2 with one
    line and leaves neither the mesh nor the record (nor touches ones already there); --no-check
    writes them."""
    src = tmp_path / "ico.obj"
    save_mesh(_mesh("icosphere"), src)  # 17 digits: the symmetry survives the file
    out = tmp_path / "wm.obj"
    args = ["embed", str(src), "--method", "average_normal", "--key", "1", "--out", str(out),
            "--param", "conditioning=paper"]
    capsys.readouterr()
    assert cli_main(args) == 2
    err = capsys.readouterr().err
    _one_line(err)
    assert "self-check" in err and not out.exists() and not out.with_suffix(".json").exists()
    assert cli_main(args + ["--no-check"]) == 0
    assert out.exists() and out.with_suffix(".json").exists()
    # a refused embedding over files that exist leaves them as they were, and no temporary file
    before = {p.name: p.read_bytes() for p in tmp_path.iterdir()}
    assert cli_main(args) == 2
    assert {p.name: p.read_bytes() for p in tmp_path.iterdir()} == before


def test_sweep_records_a_failed_self_check_as_an_embed_error(tmp_path):
    src = tmp_path / "ico.obj"
    save_mesh(_mesh("icosphere"), src)
    group = Group(0, "ico", str(src), "average_normal", "paper", {"conditioning": "paper"}, 1)
    emb = embed_group(group, ["mrms"])
    assert emb.watermarked is None and emb.error.startswith("embed: EmbeddingError: ")
    assert "self-check" in emb.error
    ok = embed_group(Group(0, "ico", str(src), "average_normal", "guard", {}, 1), ["mrms"])
    assert ok.watermarked is not None and ok.error is None


# -- item 3: permutations ----------------------------------------------------------------------

def test_vertex_permutation_exact_and_none():
    rng = np.random.default_rng(3)
    ref = rng.normal(size=(500, 3))
    ref[10] = ref[20]  # a repeated vertex
    perm = rng.permutation(len(ref))
    tested = ref[perm]
    idx = vertex_permutation(tested, ref)
    assert idx is not None and np.array_equal(tested[idx], ref)
    assert sorted(idx.tolist()) == list(range(len(ref)))  # a bijection, also with the repeat
    other = tested.copy()
    other[0, 0] = np.nextafter(other[0, 0], np.inf)  # one ulp off
    assert vertex_permutation(other, ref) is None
    assert vertex_permutation(tested[:-1], ref[:-1][rng.permutation(499)][:-1]) is None  # other shapes
    dup = ref.copy()
    dup[30] = dup[31]  # same count, a different multiset
    assert vertex_permutation(dup, ref) is None
    assert vertex_permutation(ref, ref) is not None


@pytest.mark.parametrize("spec", ["pymeshlab:bunny", "pymeshlab:cow"])
def test_reorder_reads_exactly_one_for_every_method(spec):
    """The reorder file attack on every method and nightly model: rho = 1.000, BER 0 (or None)."""
    mesh = load_mesh(spec)
    for name in METHODS:
        m = get_method(name)
        for key in (106507153, 1471173058):
            wm, rec = m.embed(mesh, key)
            base = m.extract(wm, rec, mesh)
            assert base.rho == 1.0
            res = m.extract(apply_attack("reorder", wm, key % 1000), rec, mesh)
            assert res.rho == 1.0 and res.ber in (None, 0.0), (name, key)
            if name == "average_normal":
                assert res.extra["resample"] == "permutation"


def test_reordered_unwatermarked_original_reads_nothing():
    """A renumbered *original* (null run) is matched to the original: every move is 0, erasures."""
    m = get_method("average_normal")
    cow = load_mesh("pymeshlab:cow")
    _, rec = m.embed(cow, 2)
    res = m.extract(apply_attack("reorder", cow, 9), rec, cow)
    assert res.extra["resample"] == "permutation" and res.rho == 0.0
    assert res.extra["erasures"] == res.n_watermarked


def test_reorder_through_float32_file(tmp_path):
    """A float32 file of the watermarked mesh, renumbered: matched to the watermarked positions
    rounded to float32, still exact."""
    m = get_method("average_normal")
    cow = load_mesh("pymeshlab:cow")
    wm, rec = m.embed(cow, 2)
    tested = apply_attack("reorder", stored(wm, "float32"), 1)
    res = m.extract(tested, rec, cow)
    assert res.extra["resample"] == "permutation" and res.rho == 1.0
