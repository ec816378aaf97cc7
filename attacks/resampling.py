"""Attacks that resample the surface with fewer or other vertices: simplification and remeshing."""
from __future__ import annotations

import numpy as np

from watermark.errors import MeshError
from watermark.mesh import Mesh

from watermark.mesh_arrays import drop_unreferenced
from watermark.params import Param

from ._common import at_most_one, grid_params
from .lindstrom_turk import CGAL_WEIGHTS, collapse_to_edge_count
from ._pymeshlab import run_filter
from .registry import attack

_SHARE = dict(unit="fraction", low=0.0, high=1.0, high_open=True, nullable=True)


def _check_simplify(p: dict, where: str) -> dict:
    return at_most_one(p, ("faces_removed", "edges_removed"), ("edges_removed", 0.5), where)


@attack(
    "simplify",
    params=(
        Param("edges_removed", "float", None,
              "share of the edges to remove (benchmark levels 0.1, 0.3, 0.5, 0.7, 0.9); default 0.5 when "
              "faces_removed is empty", **_SHARE),
        Param("faces_removed", "float", None, "share of the faces to remove; give this or edges_removed", **_SHARE),
        Param("preserve_boundary", "bool", False, "pymeshlab preserveboundary: do not move boundary vertices"),
        Param("preserve_topology", "bool", False, "pymeshlab preservetopology: forbid collapses that change the genus"),
        Param("preserve_normal", "bool", False, "pymeshlab preservenormal: forbid collapses that flip a face"),
        Param("optimal_placement", "bool", True, "pymeshlab optimalplacement: put the new vertex at the quadric's minimum"),
        Param("quality_threshold", "float", 0.3, "pymeshlab qualitythr: penalise collapses making faces worse than this",
              unit="ratio", low=0.0, high=1.0),
    ),
    family="simplification",
    check=_check_simplify,
)
def simplify(mesh: Mesh, rng, edges_removed, faces_removed, preserve_boundary, preserve_topology,
             preserve_normal, optimal_placement, quality_threshold) -> Mesh:
    """Quadric edge-collapse simplification (pymeshlab) removing a share of edges or faces.

    pymeshlab's ``meshing_decimation_quadric_edge_collapse`` (Garland-Heckbert quadrics; the
    options not exposed stay at pymeshlab's defaults: planarquadric off, boundaryweight 1,
    qualityweight off, autoclean on).

    Wang 2010 collapses edges with CGAL's Lindstrom-Turk cost and placement until the given share
    of *edges* is gone (MEPP ``Simplification``, CGAL ``Count_stop_predicate``); quadric decimation
    is the variant used here. pymeshlab targets a face count: the target is
    round((1 − s)·F) for either share s. On a closed manifold mesh E = 3F/2, so removing a share of
    the edges and removing the same share of the faces are the same target (exact up to one
    collapse); on a mesh with a boundary (E = (3F + B)/2) the edge share is matched only when the
    boundary shrinks in proportion, which is close but not exact. ``faces_removed`` says the target
    is meant as faces. The result has no unreferenced vertices. Deterministic.
    """
    share = faces_removed if faces_removed is not None else edges_removed
    target = int(round((1.0 - share) * mesh.n_faces))
    if target >= mesh.n_faces:
        return mesh
    return run_filter(
        mesh,
        "meshing_decimation_quadric_edge_collapse",
        targetfacenum=max(target, 1),
        qualitythr=quality_threshold,
        preserveboundary=preserve_boundary,
        preservenormal=preserve_normal,
        preservetopology=preserve_topology,
        optimalplacement=optimal_placement,
    )


@attack(
    "simplify_lindstrom_turk",
    params=(
        Param("edges_removed", "float", 0.5,
              "share of the edges to remove: collapse until fewer than round((1 - share) x edges) remain "
              "(benchmark levels 0.1, 0.3, 0.5, 0.7, 0.9)", unit="fraction", low=0.0, high=1.0, high_open=True),
        Param("volume_weight", "float", CGAL_WEIGHTS[0], "Lindstrom-Turk volume weight (CGAL default 0.5)",
              unit="weight", low=0.0),
        Param("boundary_weight", "float", CGAL_WEIGHTS[1], "Lindstrom-Turk boundary weight (CGAL default 0.5)",
              unit="weight", low=0.0),
        Param("shape_weight", "float", CGAL_WEIGHTS[2], "Lindstrom-Turk triangle-shape weight (CGAL default 0)",
              unit="weight", low=0.0),
    ),
    family="simplification",
)
def simplify_lindstrom_turk(mesh: Mesh, rng, edges_removed, volume_weight, boundary_weight, shape_weight) -> Mesh:
    """Edge collapse with Lindstrom-Turk cost and placement to an edge count: the benchmark's tool.

    MEPP v1 ``Various_Processing_Component::Simplification`` (cpp lines 404-432) runs CGAL's
    ``edge_collapse`` with ``Count_stop_predicate(targetEdgeNum)`` and CGAL's default policies,
    ``LindstromTurk_cost`` / ``LindstromTurk_placement`` with weights (0.5, 0.5, 0). Here the target
    is round((1 - edges_removed) x E) for the input's E edges and, as in CGAL, collapsing stops
    at the first popped edge when fewer than the target remain: a closed mesh ends 1 to 3 edges
    below it (a collapse removes 3 edges, 2 on the border). ``edges_removed`` 0 returns the mesh.
    Our implementation of CGAL 5.5's algorithm (``attacks/lindstrom_turk.py``), checked against
    CGAL itself (``tests/data/cgal_lindstrom_turk/``); it differs in breaking exact cost ties by
    edge id and in refusing, with an error, a target it cannot reach. Surviving vertices and faces
    keep their input order; unreferenced vertices are dropped. Deterministic.
    """
    if edges_removed == 0.0:
        return mesh
    n_edges = len(mesh.edges_unique)
    target = int(round((1.0 - edges_removed) * n_edges))
    v, f, _ = collapse_to_edge_count(mesh.vertices, mesh.faces, target,
                                     (volume_weight, boundary_weight, shape_weight), where=mesh.name)
    return Mesh(v, f, mesh.name)


@attack(
    "simplify_fast",
    params=(
        Param("faces_removed", "float", 0.5, "share of the faces to remove (target_reduction)", unit="fraction",
              low=0.0, high=1.0, high_open=True),
        Param("aggressiveness", "float", 7.0, "fast-simplification agg: higher is faster and coarser", low=0.0,
              high=10.0),
        Param("preserve_border", "bool", False, "do not collapse edges that touch a boundary vertex"),
    ),
    family="simplification",
)
def simplify_fast(mesh: Mesh, rng, faces_removed, aggressiveness, preserve_border) -> Mesh:
    """Fast quadric simplification (fast-simplification) removing a share of the faces.

    Sven Forstmann's Fast-Quadric-Mesh-
    Simplification): ``fast_simplification.simplify(points, faces, target_reduction=faces_removed,
    agg=aggressiveness, preserve_border=...)``. A fast variant of ``simplify``; it reaches the
    target face count only approximately. Not the Wang 2010 definition (Lindstrom-Turk, edges).
    Unreferenced vertices are dropped. Deterministic.
    """
    if faces_removed == 0.0:
        return mesh
    import fast_simplification

    v, f = fast_simplification.simplify(
        mesh.vertices.copy(), mesh.faces.astype(np.int32), target_reduction=faces_removed,
        agg=aggressiveness, preserve_border=preserve_border,
    )
    v, f = drop_unreferenced(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64))
    return Mesh(v, f, mesh.name)


@attack(
    "remesh",
    params=(
        Param("target_edge", "float", 0.01, "target edge length", unit="fraction of the bbox diagonal", low=0.0,
              low_open=True, high=1.0),
        Param("iterations", "int", 5, "remeshing passes (split, collapse, flip, smooth, reproject)", unit="count",
              low=1, high=1000),
        Param("feature_degrees", "float", 30.0, "dihedral angle above which an edge is a crease and kept",
              unit="degrees", low=0.0, high=180.0),
        Param("max_surface_distance", "float", 0.01, "largest allowed distance from the input surface",
              unit="fraction of the bbox diagonal", low=0.0, low_open=True, high=1.0),
    ),
    family="remeshing",
)
def remesh(mesh: Mesh, rng, target_edge, iterations, feature_degrees, max_surface_distance) -> Mesh:
    """Isotropic remeshing (pymeshlab) to a target edge length relative to the diagonal.

    pymeshlab's ``meshing_isotropic_explicit_remeshing``: targetlen and maxsurfdist given as
    ``PureValue`` = fraction × the input's bounding-box diagonal (the same as pymeshlab's
    PercentageValue(100 × fraction)); featuredeg; adaptive off, checksurfdist on, split/collapse/swap/smooth/reproject all on). Resamples the whole
    surface: no vertex of the input survives as such. Not in Wang 2010. Deterministic.
    """
    import pymeshlab

    d = mesh.bbox_diagonal
    return run_filter(
        mesh,
        "meshing_isotropic_explicit_remeshing",
        iterations=iterations,
        adaptive=False,
        targetlen=pymeshlab.PureValue(target_edge * d),
        featuredeg=feature_degrees,
        checksurfdist=True,
        maxsurfdist=pymeshlab.PureValue(max_surface_distance * d),
    )


@attack(
    "sdf_remesh",
    params=grid_params(128, 512, 1.0),
    family="remeshing",
)
def sdf_remesh(mesh: Mesh, rng, resolution, trim) -> Mesh:
    """Signed distance field on a grid, extracted back by marching cubes (FuncEvade's refit).

    Zhu et al. 2023 ("Mesh Watermark Removal Attack and Mitigation", FuncEvade) fit a signed
    distance *function* to the watermarked mesh and isosurface it again; here the function is the
    exact signed distance itself, sampled on a uniform grid: cell = the longest bounding-box side /
    ``resolution``, the box padded by 2 cells. libigl (already a dependency): the exact
    point-to-triangle distance (``igl.signed_distance``, unsigned, bounded to a band of 2 cells:
    only the corners next to the surface need it, and the bound makes the far ones cheap), the sign
    from the fast generalised winding number (``igl.fast_winding_number``; Barill et al. 2018,
    robust on a mesh with holes or self-intersections, where a pseudonormal sign flips) at the band's
    corners and at one corner of each connected region of the grid outside the band (the sign is
    constant there: no surface crosses it); then ``igl.marching_cubes`` at 0. On the 28k-vertex
    bunny at resolution 128 this takes ~5 s, where the winding number at every corner took 75 s. The learned network of FuncEvade
    is left out (a network smooths further; the exact field is its best case, so this attack is the
    milder end). Faces with a corner farther than ``trim`` cells from the input surface are cut: on
    an open surface the winding number's sign changes across the hole, where the field is not zero.
    Every vertex is new, the triangulation is the grid's (not the surface-following one of
    ``remesh``), and unlike ``voxel_remesh`` (VCG's resampler, sign from the closest point's normal)
    the sign is the winding number's. Deterministic.
    """
    import igl

    from ._common import trim_far_faces

    lo, hi = mesh.bounds
    cell = float((hi - lo).max()) / resolution
    lo, hi = lo - 2 * cell, hi + 2 * cell
    n = np.maximum(np.ceil((hi - lo) / cell).astype(np.int64) + 1, 2)
    axes = [lo[i] + cell * np.arange(n[i]) for i in range(3)]
    gx, gy, gz = np.meshgrid(*axes, indexing="ij")  # marching_cubes wants x fastest: Fortran order
    grid = np.column_stack([g.ravel(order="F") for g in (gx, gy, gz)])
    s = _signed_distance_band(grid, tuple(int(x) for x in n), mesh, 2.0 * cell)
    v, f, _ = igl.marching_cubes(s, grid, int(n[0]), int(n[1]), int(n[2]), 0.0)
    f = trim_far_faces(np.asarray(v, dtype=np.float64), np.asarray(f, dtype=np.int64), mesh, trim * cell)
    if len(f) == 0:
        raise MeshError(f"sdf_remesh of mesh {mesh.name} produced no faces (resolution {resolution} too coarse?)")
    v, f = drop_unreferenced(np.asarray(v, dtype=np.float64), f)
    return Mesh(v, f, mesh.name)


def _signed_distance_band(grid: np.ndarray, shape: tuple[int, int, int], mesh: Mesh, band: float) -> np.ndarray:
    """Signed distance at the grid corners (x fastest), exact within ``band`` of the surface and
    +-``band`` beyond it, signed by the winding number (> 1/2: inside, negative)."""
    import igl
    from scipy import ndimage

    d, _, _, _ = igl.signed_distance(grid, mesh.vertices, mesh.faces, sign_type=igl.SIGNED_DISTANCE_TYPE_UNSIGNED,
                                     lower_bound=-band, upper_bound=band)
    d = np.where(np.isfinite(d), np.minimum(np.abs(d), band), band)  # beyond the bound libigl may leave NaN
    near = d < band
    inside = np.zeros(len(d), dtype=bool)
    inside[near] = igl.fast_winding_number(mesh.vertices, mesh.faces, grid[near]) > 0.5
    labels, count = ndimage.label((~near).reshape(shape, order="F"))
    labels = labels.ravel(order="F")
    if count:
        first = ndimage.minimum(np.arange(len(d)), labels, index=np.arange(1, count + 1)).astype(np.int64)
        region_inside = igl.fast_winding_number(mesh.vertices, mesh.faces, grid[first]) > 0.5
        far = labels > 0
        inside[far] = region_inside[labels[far] - 1]
    return np.where(inside, -d, d)
