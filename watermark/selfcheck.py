"""The embedding checks itself (issue 16, item 1; criteria: issue 35): extract from the
watermarked mesh as it will be stored and require what the method promises of its own mark.

The **criterion** (:data:`CRITERIA`) is declared by the method (``Method.selfcheck``) and may be
overridden per setting (a config's ``selfcheck:`` on a method entry, ``meshmark embed --selfcheck``):

- ``exact`` (the built-ins' default): rho = 1 and BER 0 (BER None for a zero-bit watermark). A
  detector that reads back exactly what it wrote.
- ``detect``: ``detected`` at the method's own threshold and a p-value below the method's
  ``selfcheck_p_max`` (default 1e-3). For a detector that aligns (ICP), resamples or estimates and
  so never reads exactly 1 from its own mesh (issue 35: rho 0.98-0.99 at p 5e-6). A result without
  a p-value fails it: the bound cannot be checked.
- ``off``: no read-back.

``check_embedding(method, original, watermarked, record, storage, criterion)`` works for every method
through the :class:`~watermark.base.Method` interface alone: it rounds the watermarked
coordinates as the storage would (``STORAGES``), calls ``method.extract`` (with the original for a
non-blind method) and raises :class:`~watermark.errors.EmbeddingError` with one line naming the
criterion, the figures read and what to change. Where it is wired in:

- ``meshmark embed`` (``bench/cli.py``): after the mesh and record are written, both are read
  back from their files (``storage="float64"``: the file itself did the rounding); on failure
  both files are deleted and the command exits 2 with that line. ``--selfcheck off`` (or
  ``--no-check``) skips it.
- the sweep (``bench/sweep/runner.py``, ``embed_group``): after embedding and calibration, with the
  storage of the format the run writes its meshes in (:func:`storage_for`, PLY); a failure is an
  ``embed:`` error row for the whole group, never a watermarked mesh. The criterion each setting
  ran under is in the run's ``manifest.json`` (``settings``).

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


#: the read-back criteria (module docstring)
CRITERIA = ("exact", "detect", "off")


def criterion_of(method, override: str | None = None) -> tuple[str, float]:
    """(criterion, p-value bound) of ``method``'s self-check: ``override`` when given, else the
    method's declared ``selfcheck``; a name outside :data:`CRITERIA` is a ``ParameterError``."""
    name = override if override is not None else getattr(method, "selfcheck", "exact")
    if name not in CRITERIA:
        where = "self-check criterion" if override is not None else f"method {method.name}: its declared selfcheck"
        raise ParameterError(f"{where} {name!r}: use one of {', '.join(CRITERIA)}")
    p_max = float(getattr(method, "selfcheck_p_max", 1e-3))
    if name == "detect" and not 0 < p_max < 1:
        raise ParameterError(f"method {method.name}: selfcheck_p_max {p_max!r} must be in (0, 1)")
    return name, p_max


def _ok(result, criterion: str = "exact", p_max: float = 1e-3) -> bool:
    if criterion == "detect":
        return bool(result.detected) and result.p_value is not None and result.p_value < p_max
    return result.rho >= RHO_ONE and (result.ber is None or result.ber == 0)


def _figures(result) -> str:
    ber = "" if result.ber is None else f", BER {result.ber:.4g}"
    erasures = result.extra.get("erasures") if isinstance(result.extra, dict) else None
    p = "" if result.p_value is None else f", p {result.p_value:.2g}"
    return (f"rho {result.rho:.4g}{ber}" + (f", {erasures} erasures" if erasures else "")
            + f", {'detected' if result.detected else 'not detected'}{p}")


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


def _wanted(criterion: str, p_max: float) -> str:
    return ("rho 1 and BER 0" if criterion == "exact"
            else f"detected at the method's threshold with p < {p_max:g}")


def _advice(method, result, criterion: str, p_max: float) -> str:
    """What to change, for the criterion that failed and what was read."""
    if criterion == "exact" and _ok(result, "detect", p_max):
        return (f"the mark IS detected (p < {p_max:g}); a detector that aligns, resamples or estimates never "
                f"reads exactly 1: set 'selfcheck: detect' on the config's method entry (meshmark embed "
                f"--selfcheck detect), or declare selfcheck = \"detect\" on the method")
    if criterion == "detect" and result.detected and result.p_value is None:
        return ("the result has no p-value, so the bound cannot be checked: report one (score_rho with "
                "n_watermarked, or ExtractionResult.p_value), or use 'selfcheck: off'")
    return ("the mesh is too small, planar or symmetric for this setting; raise the strength, lower the "
            "capacity, or use another mesh")


def check_embedding(method, original: Mesh, watermarked: Mesh, record: dict, storage: str = "float64",
                    criterion: str | None = None) -> None:
    """Raise :class:`EmbeddingError` unless ``method`` reads its mark back from ``watermarked`` stored
    as ``storage`` under ``criterion`` (None: the method's declared ``selfcheck``; module docstring).
    ``original`` is passed to a non-blind method's extraction. The message is one line: the
    criterion, the figures read, the likely cause, what to change."""
    criterion, p_max = criterion_of(method, criterion)
    if criterion == "off":
        return
    orig = None if method.blind else original
    try:
        result = method.extract(stored(watermarked, storage), record, orig)
    except EmbeddingError:
        raise
    except Exception as exc:  # noqa: BLE001 - any failure to read back is a failed embedding
        raise EmbeddingError(f"method {method.name}: self-check: extraction from the watermarked mesh as "
                             f"stored ({storage}) failed: {type(exc).__name__}: "
                             f"{str(exc).strip().splitlines()[0] if str(exc).strip() else ''}") from None
    if _ok(result, criterion, p_max):
        return
    figures = _figures(result)
    failed = record.get("failed_bins") if isinstance(record, dict) else None
    if failed:  # a method that says in its record what it could not embed (Cho 2007's bins)
        figures += f"; the record lists {len(failed)} bin(s) the embedding could not move: {failed[:8]}"
    head = f"method {method.name}: self-check ({criterion}: {_wanted(criterion, p_max)}) failed"
    if storage != "float64":
        in_memory = method.extract(watermarked, record, orig)
        if _ok(in_memory, criterion, p_max):
            raise EmbeddingError(
                f"{head}: the watermark does not survive {storage} storage "
                f"({figures} read from the rounded mesh, passes in memory{_moves(original, watermarked, storage)}): "
                f"an amplitude below the storage precision or a reference frame that rounding moves; "
                f"raise the strength, store float64 coordinates (PLY, OBJ or OFF as meshmark writes them), "
                f"or change the region")
    raise EmbeddingError(f"{head}: read from the mesh as stored ({storage}): {figures}; "
                         f"{_advice(method, result, criterion, p_max)}")
