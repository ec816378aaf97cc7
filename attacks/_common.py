"""Small pieces shared by several attack modules: directions, cross-parameter checks, compaction."""
from __future__ import annotations

import numpy as np

from watermark.errors import ParameterError
from watermark.params import Param

#: Unit vectors named by the ``axis`` parameters.
NAMED_AXES = {"x": (1.0, 0.0, 0.0), "y": (0.0, 1.0, 0.0), "z": (0.0, 0.0, 1.0)}

#: Doc text of every ``axis``-like parameter.
AXIS_DOC = "'x', 'y', 'z', 'random' (uniform on the unit sphere, drawn from the seed) or a 3-vector [ax, ay, az]"


def check_direction(value, label: str):
    """Normalise a direction parameter: one of 'x','y','z','random', or a list of 3 floats, not zero."""
    if isinstance(value, str):
        v = value.strip().lower()
        if v in NAMED_AXES or v == "random":
            return v
        raise ParameterError(f"{label} = {value!r}: expected {AXIS_DOC}")
    if isinstance(value, (list, tuple)) and len(value) == 3:
        if all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in value):
            vec = [float(c) for c in value]
            if np.isfinite(vec).all() and np.linalg.norm(vec) > 0:
                return vec
    raise ParameterError(f"{label} = {value!r}: expected {AXIS_DOC}")


def check_vector3(value, label: str) -> list[float]:
    """A list of three finite numbers (as floats)."""
    if (
        isinstance(value, (list, tuple))
        and len(value) == 3
        and all(isinstance(c, (int, float)) and not isinstance(c, bool) for c in value)
        and np.isfinite([float(c) for c in value]).all()
    ):
        return [float(c) for c in value]
    raise ParameterError(f"{label} = {value!r}: expected three finite numbers [x, y, z]")


def unit_direction(axis, rng: np.random.Generator) -> np.ndarray:
    """The unit vector for a checked direction; 'random' draws 3 normal deviates from ``rng``."""
    if isinstance(axis, str):
        if axis == "random":
            d = rng.standard_normal(3)
            while np.linalg.norm(d) < 1e-12:  # practically never
                d = rng.standard_normal(3)
        else:
            d = np.array(NAMED_AXES[axis])
    else:
        d = np.asarray(axis, dtype=np.float64)
    return d / np.linalg.norm(d)


def at_most_one(params: dict, names: tuple[str, str], default: tuple[str, float], where: str) -> dict:
    """Check that at most one of two nullable parameters is set; when neither is, set ``default``."""
    given = [n for n in names if params[n] is not None]
    if len(given) > 1:
        raise ParameterError(f"{where}: give only one of {names[0]!r} and {names[1]!r}, not both")
    if not given:
        params = dict(params)
        params[default[0]] = default[1]
    return params


def trim_far_faces(vertices: np.ndarray, faces: np.ndarray, surface, limit: float) -> np.ndarray:
    """The faces of (``vertices``, ``faces``) whose three corners lie within ``limit`` of the mesh
    ``surface`` (libigl's exact point-to-triangle distance): an iso-surface cut back to the input
    (what runs on beyond an open boundary goes)."""
    import igl

    d2, _, _ = igl.point_mesh_squared_distance(vertices, surface.vertices, surface.faces)
    return faces[(d2[faces] <= limit ** 2).all(axis=1)]


def grid_params(resolution: int, high: int, trim: float) -> tuple[Param, Param]:
    """The two parameters of an attack that re-extracts the surface from a grid (``voxel_remesh``,
    ``sdf_remesh``): cells along the longest side, and the trim distance in cells."""
    return (
        Param("resolution", "int", resolution, "grid cells along the longest bounding-box side", unit="cells",
              low=8, high=high),
        Param("trim", "float", trim, "faces with a corner farther than this from the input surface are cut (the "
              "iso-surface beyond an open boundary)", unit="cells", low=0.0, low_open=True),
    )
