"""Compiled soft-cell accumulation of ``watermark.cylinder_cells`` (issue 27, item 3).

``soft_accumulate`` adds, for every sample point of every face, its bilinear weights about the 4
nearest cell centres times the face's value into the cells' totals: what ``Cells._bilinear``,
the weights' reshape and ``np.bincount`` do in numpy, without their (points, 4) temporaries. Each
float is computed by the numpy version's operations in its order (no fast-math, no contraction),
and the totals are added point after point, corner after corner, as ``np.bincount`` adds them,
so the result is the numpy result bit for bit (``tests/test_wang2011.py``). The angle of each point
is computed by numpy's ``arctan2`` before (numba's would call the C library's, which need not be
numpy's on every machine).
"""
from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True, error_model="numpy")
def soft_accumulate(out, angle, z, face_value, n_samples, n_theta, n_z, lo, width):
    """``out[cell] += (w / n_samples) * face_value[f]`` for the 4 cells around every point (point i
    belongs to face ``i // n_samples``); ``angle``: ``arctan2(y, x)`` of the points."""
    nt = float(n_theta)
    nz = float(n_z)
    s_top = nz - 1.0
    s_cap = float(max(n_z - 2, 0))
    for i in range(angle.shape[0]):
        t = (angle[i] + np.pi) / (2 * np.pi) * nt - 0.5
        s = (z[i] - lo) / width * nz - 0.5
        s = min(max(s, 0.0), s_top)  # np.clip
        t0 = np.floor(t)
        s0 = min(np.floor(s), s_cap)
        a = t - t0
        b = s - s0
        it0 = int(t0) % n_theta
        is0 = int(s0)
        it1 = (it0 + 1) % n_theta
        is1 = min(is0 + 1, n_z - 1)
        if is1 == is0:
            b = 0.0
        v = face_value[i // n_samples]
        out[is0 * n_theta + it0] += ((1 - a) * (1 - b)) / n_samples * v
        out[is0 * n_theta + it1] += (a * (1 - b)) / n_samples * v
        out[is1 * n_theta + it0] += ((1 - a) * b) / n_samples * v
        out[is1 * n_theta + it1] += (a * b) / n_samples * v
