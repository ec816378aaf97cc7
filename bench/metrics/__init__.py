"""Distortion metrics between two meshes, by name.

``mrms`` and ``hausdorff`` come from one two-way surface sampling (``bench.metrics.distance``),
``msdm2`` from ``bench.metrics.msdm2``, ``msdm`` (Lavoué 2006, the Wang 2010 benchmark's
perceptual metric, as MEPP v1 computes it) from ``bench.metrics.msdm``; all are relative (MRMS and
Hausdorff to the reference's bounding-box diagonal, MSDM2 and MSDM in [0, 1]). MSDM needs vertex
correspondence: on a pair with different vertex or face counts (a remeshing attack) ``measure``
gives NaN for it (the function itself raises).
"""
from __future__ import annotations

from watermark.mesh import Mesh
from watermark.topology import cached

NAMES = ("mrms", "hausdorff", "msdm2", "msdm")


def measure(names, reference: Mesh, other: Mesh) -> dict[str, float]:
    """Values of the named metrics of ``other`` against ``reference``.

    Each value is computed once per pair: it is kept with ``other`` (keyed by the reference's
    content hash), so the strength calibration's last measurement is the embedding metric the
    sweep reports, and ``mrms`` and ``hausdorff`` share one sampling. The reference's own
    preparation (Metro samples, search structures, MSDM2's curvatures) is kept with it."""
    known = cached(other, ("measured", reference.sha256), dict, freeze=lambda d: d)
    todo = [n for n in names if n not in known]
    if {"mrms", "hausdorff"} & set(todo):
        from .distance import surface_distance

        d = surface_distance(reference, other)
        known.update(mrms=float(d["mrms"]), hausdorff=float(d["hausdorff"]))
    if "msdm2" in todo:
        from .msdm2 import msdm2, prepare

        prep = cached(reference, "msdm2_prep", lambda: prepare(reference.vertices, reference.faces), freeze=lambda p: p)
        known["msdm2"] = float(msdm2(other.vertices, other.faces, reference.vertices, reference.faces,
                                     prep_y=prep)["msdm2"])
    if "msdm" in todo:
        if (reference.n_vertices, reference.n_faces) != (other.n_vertices, other.n_faces):
            known["msdm"] = float("nan")  # no correspondence, no MSDM
        else:
            from .msdm import msdm, prepare

            prep = cached(reference, "msdm_prep", lambda: prepare(reference.vertices, reference.faces),
                          freeze=lambda p: p)
            known["msdm"] = float(msdm(reference.vertices, reference.faces, other.vertices, other.faces,
                                       prep_ref=prep)["msdm"])
    return {n: known[n] for n in names if n in known}


def release(reference: Mesh) -> None:
    """Drop the Metro samples and search structures ``measure`` keeps with a large ``reference``
    (``bench.metrics.distance.release``): the sweep calls it on the original once the embedding is
    measured, since the attacks are measured against the watermarked copy."""
    from .distance import release as release_distance

    release_distance(reference)
