"""The embedding checks itself (issue 16, item 1): extract from the watermarked mesh as it will be
stored and require rho = 1 and BER 0 (BER None for a zero-bit watermark).

``check_embedding(method, original, watermarked, record, storage)`` works for every method
through the :class:`~watermark.base.Method` interface alone: it rounds the watermarked
coordinates as the storage would (``STORAGES``), calls ``method.extract`` (with the original for a
non-blind method) and raises :class:`~watermark.errors.EmbeddingError` with one line saying why
and what to change when the read-back is not perfect. Where it is wired in:

- ``meshmark embed`` (``bench/cli.py``): after the mesh and record are written, both are read
  back from their files (``storage="float64"``: the file itself did the rounding); on failure
  both files are deleted and the command exits 2 with that line. ``--no-check`` skips it.
- the sweep (``bench/sweep/runner.py``, ``embed_group``): after embedding and calibration, with the
  storage of the format the run writes its meshes in (:func:`storage_for`, PLY); a failure is an
  ``embed:`` error row for the whole group, never a watermarked mesh.

The paper (Sec. 2.5) reads the watermark from the mesh it made; it does not consider that a
file may round the coordinates, or that a frame (Sec. 2.1) on a symmetric patch may not be
defined. Cost: one extraction per embedding (``benchmarks/bench_methods.py`` prints it).
"""
from __future__ import annotations

import functools
import tempfile
from pathlib import Path

import numpy as np

from .errors import EmbeddingError, ParameterError
from .mesh import Mesh

#: storage name -> what it does to the coordinates
STORAGES = {
    "float64": "as they are (float64; OBJ/OFF written with 17 significant digits)",
    "float32": "every coordinate rounded to the nearest float32 (STL, a PLY with float vertex properties)",
}
#: rho at or above this is a perfect read-back (rho of two equal +-1 vectors is 1 up to rounding)
RHO_ONE = 1.0 - 1e-12
#: a move shorter than this many times the storage's rounding is called below its precision
PRECISION_GUARD = 16.0


def stored(mesh: Mesh, storage: str) -> Mesh:
    """``mesh`` with its coordinates as ``storage`` keeps them (``STORAGES``)."""
    if storage == "float64":
        return mesh
    if storage == "float32":
        return mesh.with_vertices(mesh.vertices.astype(np.float32).astype(np.float64))
    raise ParameterError(f"unknown storage {storage!r}; known: {', '.join(STORAGES)}")


@functools.lru_cache(maxsize=None)
def storage_for(suffix: str) -> str:
    """The storage ``watermark.mesh.save_mesh`` gives a file of this suffix, found by writing and
    re-reading one triangle whose coordinates are not float32 numbers (once per process)."""
    from .mesh import load_mesh, save_mesh

    v = np.array([[0.1, 0.2, 0.3], [1.1, 0.2, 0.3], [0.1, 1.3, 0.7]])
    with tempfile.TemporaryDirectory() as tmp:
        path = save_mesh(Mesh(v, np.array([[0, 1, 2]])), Path(tmp) / f"probe{suffix}")
        back = load_mesh(path).vertices
    return "float64" if np.array_equal(back, v) else "float32"


def _ok(result) -> bool:
    return result.rho >= RHO_ONE and (result.ber is None or result.ber == 0)


def _figures(result) -> str:
    ber = "" if result.ber is None else f", BER {result.ber:.4g}"
    erasures = result.extra.get("erasures") if isinstance(result.extra, dict) else None
    return f"rho {result.rho:.4g}{ber}" + (f", {erasures} erasures" if erasures else "")


def _moves(original: Mesh, watermarked: Mesh, storage: str) -> str:
    """'k of m moved vertices move less than 16x the float32 rounding' (same vertex ids only)."""
    if storage == "float64" or watermarked.n_vertices != original.n_vertices:
        return ""
    move = np.linalg.norm(watermarked.vertices - original.vertices, axis=1)
    moved = move > 0
    if not moved.any():
        return "; no vertex moved"
    rounding = float(np.abs(watermarked.vertices).max()) * 2.0 ** -24
    small = int((move[moved] < PRECISION_GUARD * rounding).sum())
    return (f"; {small} of {int(moved.sum())} moved vertices move less than {PRECISION_GUARD:g}x the "
            f"{storage} rounding ({rounding:.2g})") if small else ""


def check_embedding(method, original: Mesh, watermarked: Mesh, record: dict, storage: str = "float64") -> None:
    """Raise :class:`EmbeddingError` unless ``method`` reads rho = 1 and BER 0 (or None) from
    ``watermarked`` stored as ``storage``. ``original`` is passed to a non-blind method's
    extraction. The message is one line: the figures read, the likely cause, what to change."""
    orig = None if method.blind else original
    try:
        result = method.extract(stored(watermarked, storage), record, orig)
    except EmbeddingError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure to read back is a failed embedding
        raise EmbeddingError(f"method {method.name}: self-check: extraction from the watermarked mesh as "
                             f"stored ({storage}) failed: {type(exc).__name__}: "
                             f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''}") from None
    if _ok(result):
        return
    figures = _figures(result)
    failed = record.get("failed_bins") if isinstance(record, dict) else None
    if failed:  # a method that says in its record what it could not embed (Cho 2007's bins)
        figures += f"; the record lists {len(failed)} bin(s) the embedding could not move: {failed[:8]}"
    if storage != "float64":
        in_memory = method.extract(watermarked, record, orig)
        if _ok(in_memory):
            raise EmbeddingError(
                f"method {method.name}: self-check: the watermark does not survive {storage} storage "
                f"({figures} read from the rounded mesh, 1 in memory{_moves(original, watermarked, storage)}): "
                f"an amplitude below the storage precision or a reference frame that rounding moves; "
                f"raise the strength, store float64 coordinates (PLY, OBJ or OFF as meshmark writes them), "
                f"or change the region")
    raise EmbeddingError(
        f"method {method.name}: self-check: the watermark does not read back from the mesh as stored "
        f"({storage}: {figures}, not 1): the mesh is too small, planar or symmetric for this setting; "
        f"raise the strength, lower the capacity, or use another mesh")
