"""``example_jitter``: an attack declared by a plugin (its import registers it)."""
from __future__ import annotations

from attacks.registry import attack
from watermark.params import Param


@attack("example_jitter", family="example", random=True, params=(
    Param("share", "float", 0.1, "share of the vertices moved", low=0, high=1),
    Param("amplitude", "float", 0.001, "uniform offset per coordinate", unit="fraction of the diagonal", low=0),
))
def example_jitter(mesh, rng, share, amplitude):
    """Sparse jitter: a random ``share`` of the vertices moved by U[-A, A] per coordinate, A = amplitude x diagonal."""
    moved = mesh.vertices.copy()
    pick = rng.random(mesh.n_vertices) < share
    a = amplitude * mesh.bbox_diagonal
    moved[pick] += rng.uniform(-a, a, size=(int(pick.sum()), 3))
    return mesh.with_vertices(moved)
