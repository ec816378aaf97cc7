"""Attacks a published mesh meets on its way to other hands: storage, web compression, print and scan.

Issue 13. None of these is in Wang et al. 2010 (whose attacks are signal-processing operations);
each stands for a real tool or standard, named in its docstring and in ``docs/attacks.md``:

- ``float32``: float32 storage (PLY ``float``, STL, glTF ``POSITION`` accessors);
- ``obj_text``: an OBJ written with a given number of significant digits, read back;
- ``gltf``: a binary glTF (GLB) round trip through trimesh's exporter and loader;
- ``draco``: Google Draco compression (glTF ``KHR_draco_mesh_compression``) through DracoPy;
- ``rescan``: print and scan: surface samples with noise, screened Poisson reconstruction;
- ``voxel_remesh``: the voxel view of a slicer: a uniform grid and marching cubes.

All are deterministic except ``rescan`` (its samples and noise come from ``rng``).
"""
from __future__ import annotations

import io

import numpy as np

from watermark.errors import MeshError
from watermark.mesh import Mesh
from watermark.mesh_arrays import clean_arrays, drop_unreferenced
from watermark.params import Param

from ._common import grid_params, trim_far_faces
from .registry import attack


def _clean(vertices: np.ndarray, faces: np.ndarray, name: str, what: str) -> Mesh:
    """A :class:`Mesh` from a tool's arrays, unreferenced vertices dropped; refuses an empty result."""
    v = np.asarray(vertices, dtype=np.float64).reshape(-1, 3)
    f = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if len(f) == 0:
        raise MeshError(f"{what} of mesh {name} produced no faces")
    v, f = drop_unreferenced(v, f)
    return Mesh(v, f, name)


def _check_float32_range(mesh: Mesh, what: str) -> None:
    """float32 storage cannot hold coordinates beyond 3.4e38 (they would become inf)."""
    big, top = float(np.abs(mesh.vertices).max()), float(np.finfo(np.float32).max)
    if big > top:
        raise MeshError(f"{what} of mesh {mesh.name}: coordinates up to {big:.3g} exceed float32's range "
                        f"({top:.3g})")


# -- storage ----------------------------------------------------------------------------------
@attack("float32", family="distribution")
def float32(mesh: Mesh, rng) -> Mesh:
    """Every coordinate rounded to the nearest float32 (round half to even, IEEE 754).

    What storing the mesh as PLY ``property float``, binary STL or a glTF ``POSITION`` accessor
    (``FLOAT``, the only type glTF 2.0 allows for positions without quantization extensions) does.
    The relative change of a coordinate is at most 2^-24 (about 6e-8). Connectivity and vertex
    order are kept; vertices are not merged even if two become equal (a reader may merge them).
    """
    _check_float32_range(mesh, "float32")
    return mesh.with_vertices(mesh.vertices.astype(np.float32).astype(np.float64))


@attack(
    "obj_text",
    params=(
        Param("digits", "int", 6, "significant digits of each coordinate (printf %.<digits>g); 6 is C's "
              "and many exporters' default, 17 is exact for float64", unit="significant digits", low=1, high=17),
    ),
    family="distribution",
)
def obj_text(mesh: Mesh, rng, digits) -> Mesh:
    """An OBJ round trip: coordinates printed with ``%.<digits>g``, parsed back, loader's repairs.

    ``%g`` keeps ``digits`` *significant* digits (relative precision, unlike the fixed ``%.6f`` of
    some exporters, which is absolute). The vertex lines are formatted exactly as an OBJ file
    holds them (``np.savetxt``, C's printf) and parsed back by numpy (correctly rounded, as
    ``float()``); face indices are integers, exact in text. Then ``clean_arrays``, the repairs
    ``load_mesh`` makes on reading the file: vertices the rounding makes identical are merged
    (first occurrence kept) and faces that become degenerate or duplicate are dropped. The result
    equals writing the file and reading it with ``load_mesh`` (tested), without the per-line
    parsing; when nothing merges, the vertex order and connectivity are the input's.
    """
    buf = io.StringIO()
    np.savetxt(buf, mesh.vertices, fmt=f"%.{digits}g %.{digits}g %.{digits}g")
    vertices = np.array(buf.getvalue().split(), dtype=np.float64).reshape(-1, 3)
    v, f = clean_arrays(vertices, mesh.faces, where=f"obj_text of mesh {mesh.name}")
    return Mesh(v, f, mesh.name)


@attack("gltf", family="distribution")
def gltf(mesh: Mesh, rng) -> Mesh:
    """A binary glTF 2.0 (GLB) round trip through trimesh's exporter and loader, in memory.

    glTF stores positions as float32 and indices as unsigned ints; trimesh writes one primitive
    with the vertices in their order and reads it back with ``process=False`` (no merging). So
    this is ``float32`` plus the real container: vertex order and faces are kept. Exporters such
    as Blender's also split vertices along UV seams and normal creases and reorder them for the
    vertex cache; trimesh does neither for a mesh without attributes, so that re-indexing is not
    simulated here (``reorder`` and ``draco`` cover renumbering).
    """
    import trimesh

    _check_float32_range(mesh, "glTF round trip")
    data = mesh.to_trimesh().export(file_type="glb")
    loaded = trimesh.load(io.BytesIO(data), file_type="glb", process=False, force="mesh")
    return _clean(loaded.vertices, loaded.faces, mesh.name, "glTF round trip")


# -- web compression --------------------------------------------------------------------------
def draco_step(mesh: Mesh, bits: int) -> float:
    """Draco's position quantisation step: the largest bounding-box side / (2^bits - 1).

    Draco (``AttributeQuantizationTransform``) quantises every axis over one cube whose side is
    the largest extent of the positions, with 2^bits - 1 intervals, rounding to the nearest node;
    so no coordinate moves more than half a step (plus the float32 rounding of the output).
    """
    return float((mesh.bounds[1] - mesh.bounds[0]).max()) / (2**bits - 1)


@attack(
    "draco",
    params=(
        Param("quantization_bits", "int", 14, "position quantisation bits (glTF tools: Blender 14, "
              "gltf-pipeline 11)", unit="bits", low=8, high=16),
        Param("compression_level", "int", 7, "Draco encoder speed/compression trade-off (draco_encoder "
              "-cl, default 7; 0 fastest, 10 smallest)", low=0, high=10),
        Param("preserve_order", "bool", False, "keep the vertex and face order (Draco's sequential "
              "encoder); glTF tools use Edgebreaker, which reorders"),
    ),
    family="distribution",
)
def draco(mesh: Mesh, rng, quantization_bits, compression_level, preserve_order) -> Mesh:
    """A real Draco encode/decode (DracoPy), as glTF's KHR_draco_mesh_compression stores a web mesh.

    DracoPy wraps Google's Draco library. Positions are quantised in the mesh's own bounding cube (step ``draco_step``: the largest
    side / (2^bits − 1)) and decoded as float32. Draco reorders: with the default Edgebreaker
    connectivity coder the vertices and faces come back in traversal order, so the output's
    vertex *i* is in general not the input's vertex *i* (a method must resynchronise by
    geometry, as after ``reorder``). Draco does not merge vertices by position, even where the
    quantisation makes two coincide, but it drops unreferenced vertices and may split a
    non-manifold vertex; the vertex count is the input's on a clean manifold mesh. Degenerate
    faces that quantisation creates are kept (as the ``quantize`` attack keeps them).
    Deterministic.
    """
    import DracoPy

    _check_float32_range(mesh, "Draco round trip")
    data = DracoPy.encode(mesh.vertices, mesh.faces.astype(np.uint32), quantization_bits=quantization_bits,
                          compression_level=compression_level, preserve_order=preserve_order)
    decoded = DracoPy.decode(data)
    return _clean(decoded.points, decoded.faces, mesh.name, "Draco round trip")


# -- print and scan ---------------------------------------------------------------------------
def sample_surface(mesh: Mesh, n: int, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``n`` points uniform on the surface (face by area, then uniform barycentric), and the unit
    normals of their faces. Degenerate (zero-area) faces are never drawn."""
    cdf = np.cumsum(mesh.face_areas)
    if cdf[-1] <= 0:
        raise MeshError(f"mesh {mesh.name} has zero surface area: nothing to scan")
    face = np.minimum(np.searchsorted(cdf, rng.random(n) * cdf[-1], side="right"), mesh.n_faces - 1)
    s, t = np.sqrt(rng.random(n)), rng.random(n)
    weights = np.c_[1.0 - s, s * (1.0 - t), s * t]
    corners = mesh.vertices[mesh.faces[face]]
    return np.einsum("ij,ijk->ik", weights, corners), mesh.face_normals[face]


@attack(
    "rescan",
    params=(
        Param("points", "int", 50000, "surface samples the scanner returns", unit="count", low=100,
              high=10_000_000),
        Param("noise", "float", 0.0002, "standard deviation of the scanner's noise on each coordinate",
              unit="fraction of the bbox diagonal", low=0.0, high=0.1),
        Param("depth", "int", 8, "screened Poisson octree depth (the reconstruction grid is about 2^depth "
              "cells along the longest side)", low=4, high=12),
        Param("trim", "float", 2.5, "faces farther than this from every sample are cut (open scans)",
              unit="mean sample spacings sqrt(area/points)", low=0.0, low_open=True),
    ),
    family="distribution",
    random=True,
)
def rescan(mesh: Mesh, rng, points, noise, depth, trim) -> Mesh:
    """A simulated print and scan: noisy surface samples rebuilt by screened Poisson reconstruction.

    1. ``points`` samples uniform on the surface (``sample_surface``), each moved by isotropic
       Gaussian noise of standard deviation ``noise`` × the bounding-box diagonal (a structured-
       light or laser scanner's depth noise; 0.0002 is about 0.04 mm on a 20 cm object);
    2. the samples carry the exact normals of the faces they lie on: the best case of a scan,
       whose normals would be estimated from the points (a simplification of ours);
    3. pymeshlab's ``generate_surface_reconstruction_screened_poisson`` (Kazhdan & Hoppe 2013;
       ``depth``, the other options at their defaults, one thread so that the result is
       deterministic) builds a closed surface;
    4. faces with a corner farther than ``trim`` mean sample spacings from every sample (the
       caps Poisson invents over holes and open boundaries, where nothing was scanned) are
       removed, as MeshLab users trim by density.

    The result has unrelated connectivity and a vertex count set by ``depth``, not by the input.
    """
    import pymeshlab
    from scipy.spatial import cKDTree

    samples, normals = sample_surface(mesh, points, rng)
    if noise > 0:
        samples = samples + rng.normal(0.0, noise * mesh.bbox_diagonal, size=samples.shape)
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=samples, v_normals_matrix=normals), "scan")
    try:
        ms.apply_filter("generate_surface_reconstruction_screened_poisson", depth=depth, threads=1)
    except pymeshlab.PyMeshLabException as exc:
        raise MeshError(f"screened Poisson reconstruction of mesh {mesh.name} failed: "
                        f"{str(exc).strip().splitlines()[-1]}") from None
    rec = ms.current_mesh()
    v = np.asarray(rec.vertex_matrix(), dtype=np.float64)
    f = np.asarray(rec.face_matrix(), dtype=np.int64)
    spacing = np.sqrt(mesh.face_areas.sum() / points)
    dist, _ = cKDTree(samples).query(v)
    keep = (dist[f] <= trim * spacing).all(axis=1)
    return _clean(v, f[keep], mesh.name, "rescan (Poisson reconstruction, trimmed)")


@attack(
    "voxel_remesh",
    params=grid_params(256, 1024, 0.5),
    family="distribution",
)
def voxel_remesh(mesh: Mesh, rng, resolution, trim) -> Mesh:
    """Voxelise at ``resolution`` cells along the longest side, then marching cubes (a slicer's view).

    What a 3D-printing slicer or a voxel remesher (Blender's Voxel Remesh) sees of the model.
    pymeshlab's ``generate_resampled_uniform_mesh`` (VCG's resampler): the signed distance to the
    surface on a uniform grid of cell size = the longest side / ``resolution``, then marching
    cubes at distance 0 (``offset`` 0), with close vertices merged (``mergeclosevert``). The sign
    comes from the surface normal at the closest point, so on an open surface (a boundary) the
    iso-surface runs on beyond the rim; faces with a corner farther than ``trim`` cells from the
    input surface (libigl's exact point-to-surface distance) are therefore cut, which leaves a
    closed mesh closed (its marching-cubes vertices lie within 0.2 cells of the input on the
    bunny) and an open one open. A slicer would refuse an open surface; this is our reading
    of "voxelise it anyway". Every vertex is new. Deterministic.
    """
    import pymeshlab

    from ._pymeshlab import to_meshset

    cell = float((mesh.bounds[1] - mesh.bounds[0]).max()) / resolution
    ms = to_meshset(mesh)
    try:
        ms.apply_filter("generate_resampled_uniform_mesh", cellsize=pymeshlab.PureValue(cell),
                        offset=pymeshlab.PureValue(0.0), mergeclosevert=True)
    except pymeshlab.PyMeshLabException as exc:
        raise MeshError(f"voxel remeshing of mesh {mesh.name} failed: {str(exc).strip().splitlines()[-1]}") from None
    out = ms.current_mesh()
    v = np.asarray(out.vertex_matrix(), dtype=np.float64)
    f = np.asarray(out.face_matrix(), dtype=np.int64)
    if len(f) == 0:
        raise MeshError(f"voxel remeshing of mesh {mesh.name} produced no faces (resolution {resolution} "
                        f"too coarse?)")
    return _clean(v, trim_far_faces(v, f, mesh, trim * cell), mesh.name, "voxel remeshing (trimmed)")
