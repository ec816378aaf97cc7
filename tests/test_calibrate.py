import pytest

from bench.sweep.calibrate import calibrate
from bench.metrics import measure
from watermark.base import get_method
from watermark.errors import MeshmarkError
from watermark.mesh import load_mesh


@pytest.fixture(scope="module")
def cow():
    return load_mesh("pymeshlab:cow")


@pytest.mark.parametrize("method, target", [("average_normal", 2e-4), ("cho2007_mean", 5e-4)])
@pytest.mark.slow
def test_calibration_reaches_the_target_mrms(cow, method, target):
    m = get_method(method)
    params = {"capacity": 0.05} if method == "average_normal" else {}
    c = calibrate(m, cow, 3, params, "mrms", target)
    assert abs(c.reached / target - 1) <= 0.02
    # independent check: re-embed with the strength found and measure again
    wm, _ = m.embed(cow, 3, **dict(params, alpha=c.strength))
    assert measure(["mrms"], cow, wm)["mrms"] == pytest.approx(c.reached, rel=1e-12)
    assert c.evaluations <= 12


@pytest.mark.slow
def test_unreachable_target_is_a_clear_error(cow):
    with pytest.raises(MeshmarkError, match="did not reach"):
        calibrate(get_method("cho2007_mean"), cow, 1, {}, "mrms", 0.5, max_evaluations=6)


def test_each_metric_is_computed_once_per_pair(monkeypatch):
    """Issue 15: ``measure`` keeps each value with the measured mesh, keyed by the reference's
    content: the calibration's last measurement is the sweep's embedding metric (no second
    sampling), mrms and hausdorff share one, and another reference is measured anew."""
    import trimesh

    from bench import metrics
    from bench.metrics import distance
    from watermark.mesh import Mesh

    calls = []
    real = distance.surface_distance
    monkeypatch.setattr(distance, "surface_distance", lambda a, b, **kw: calls.append(1) or real(a, b, **kw))
    s = trimesh.creation.icosphere(subdivisions=3)
    ref = Mesh(s.vertices, s.faces, "ico")
    other = ref.with_vertices(ref.vertices * 1.001)
    first = metrics.measure(["mrms"], ref, other)
    both = metrics.measure(["mrms", "hausdorff"], ref, other)
    assert len(calls) == 1 and both["mrms"] == first["mrms"]
    assert both["hausdorff"] == real(ref, other)["hausdorff"]
    moved = Mesh(ref.vertices + 0.01, ref.faces, "moved")  # another reference, same connectivity
    assert metrics.measure(["mrms"], moved, other)["mrms"] != first["mrms"]
    assert len(calls) == 2
