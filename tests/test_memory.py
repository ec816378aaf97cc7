"""Issue 27, item 4: what a large mesh keeps alive between cells, and what the process gives back.

- A reference of more than ``INLINE_GRID_FACES`` faces keeps no face tree, and ``release`` drops
  its grid and samples (the runner calls it on the original once the embedding is measured); a
  smaller one keeps both. Either way the floats are the cached path's.
- ``clear_cache`` with a key filter drops exactly the chosen entries.
- A large file read through trimesh leaves no Trimesh behind for the garbage collector.
- ``return_free_memory`` gives freed heap pages back (glibc).
"""
from __future__ import annotations

import gc
import os
import sys

import numpy as np
import pytest

from attacks import apply_attack
from bench import metrics as metric_lib
from bench.metrics import distance as D
from bench.metrics.distance import surface_distance
from bench.sweep.memory import _malloc_trim, return_free_memory
from watermark import mesh_formats
from watermark.mesh import Mesh, load_mesh, save_mesh
from watermark.topology import _CACHE, cached, clear_cache


def _metro_keys(mesh: Mesh) -> set:
    return {k if isinstance(k, str) else k[0] for k in mesh.__dict__.get(_CACHE, {})} & set(D._CACHED)


@pytest.fixture
def cow():
    return load_mesh("pymeshlab:cow")


def test_a_small_reference_keeps_its_grid_samples_and_tree(cow):
    far = apply_attack("translate", cow, 0, offset=[0.3, 0.0, 0.0])  # far: the trees answer
    surface_distance(cow, far)
    assert _metro_keys(cow) == {"metro_grid", "metro_samples", "metro_order", "metro_tree"}
    metric_lib.release(cow)
    assert _metro_keys(cow) == {"metro_grid", "metro_samples", "metro_order", "metro_tree"}


def test_a_large_reference_keeps_no_tree_and_releases_the_rest_with_the_same_floats(cow, monkeypatch):
    far = apply_attack("translate", cow, 0, offset=[0.3, 0.0, 0.0])
    near = apply_attack("noise_uniform", cow, 1, amplitude=0.002)
    expected = [surface_distance(Mesh(cow.vertices, cow.faces, cow.name), other) for other in (far, near)]
    monkeypatch.setattr(D, "INLINE_GRID_FACES", cow.n_faces - 1)  # the cow counts as large
    got = [surface_distance(cow, far)]
    assert _metro_keys(cow) == {"metro_grid", "metro_samples", "metro_order"}  # the tree was built and dropped
    metric_lib.release(cow)
    assert _metro_keys(cow) == set()
    got.append(surface_distance(cow, near))  # rebuilt after the release
    assert got == expected
    assert got[0]["mrms"] > 0.1 and 0 < got[1]["mrms"] < 0.01  # far and near: both trees and grids ran


def test_clear_cache_with_a_key_filter_drops_only_those_entries(cow):
    cached(cow, "a", lambda: [1], freeze=lambda v: v)
    cached(cow, ("b", 2), lambda: [2], freeze=lambda v: v)
    cached(cow, ("c", 3), lambda: [3], freeze=lambda v: v)
    clear_cache(cow, lambda key: key == "a" or key[0] == "b")
    assert list(cow.__dict__[_CACHE]) == [("c", 3)]
    clear_cache(cow)
    assert _CACHE not in cow.__dict__


def test_a_large_file_read_through_trimesh_leaves_no_trimesh_to_collect(tmp_path, cow, monkeypatch):
    import trimesh

    path = tmp_path / "cow.ply"
    save_mesh(cow, path)
    monkeypatch.setattr(mesh_formats, "_COLLECT_FROM_FACES", cow.n_faces - 1)  # the cow counts as large
    gc.collect()
    gc.disable()  # only the reader's own collection may free them
    try:
        loaded = load_mesh(path)
        left = [o for o in gc.get_objects() if isinstance(o, trimesh.Trimesh)]
    finally:
        gc.enable()
    assert np.array_equal(loaded.vertices, cow.vertices) and np.array_equal(loaded.faces, cow.faces)
    assert left == []


def _rss_bytes() -> int:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


@pytest.mark.skipif(not sys.platform.startswith("linux") or _malloc_trim() is None,
                    reason="malloc_trim is glibc's")
def test_return_free_memory_gives_freed_heap_pages_back():
    # 64 KB blocks stay in glibc's heap (below its mmap threshold); keeping every 16th one keeps
    # the heap from shrinking by itself when the others are freed
    blocks = [bytearray(64 * 1024) for _ in range(3200)]  # 200 MB, every page touched
    kept = blocks[::16]
    del blocks
    before = _rss_bytes()
    return_free_memory()
    after = _rss_bytes()
    assert before - after > 100 * 2**20, (before, after)
    assert len(kept) == 200


def test_surface_moments_in_place_are_the_plain_expressions_floats(cow):
    """``align.surface_moments`` builds its products in place: the centroid, axes and radius of the
    plain array expressions, bit for bit (a noisy and a subdivided copy too)."""
    from watermark.align import surface_moments

    def plain(mesh):
        p = mesh.vertices[mesh.faces]
        w = mesh.face_areas / mesh.face_areas.sum()
        centres = p.mean(axis=1)
        c = w @ centres
        d = centres - c
        evals, evecs = np.linalg.eigh((d * w[:, None]).T @ d)
        axes = evecs[:, ::-1].T.copy()
        third = (w[:, None] * (d @ axes.T) ** 3).sum(axis=0)
        axes[third < 0] *= -1
        if np.linalg.det(axes) < 0:
            axes[np.argmin(np.abs(third))] *= -1
        return c, axes, float(np.sqrt(evals.sum()))

    for mesh in (cow, apply_attack("noise_uniform", cow, 3, amplitude=0.003), apply_attack("subdivide_midpoint", cow, 0)):
        got, expected = surface_moments(mesh), plain(mesh)
        assert all(np.array_equal(a, b) for a, b in zip(got, expected))
        assert np.allclose(got[1] @ got[1].T, np.eye(3)) and np.linalg.det(got[1]) > 0
