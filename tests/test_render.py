"""The headless renderer (bench.report.render): deterministic, and the pixels follow the mesh."""
import numpy as np
import pytest

from bench.report.render import Camera, rasterize, render
from watermark.mesh import Mesh


@pytest.fixture(scope="module")
def camera(sphere):
    return Camera.fit(sphere)


def test_same_mesh_gives_identical_pixels(sphere, camera):
    a = render(sphere, camera, 96, 80)
    b = render(Mesh(sphere.vertices.copy(), sphere.faces.copy()), camera, 96, 80)
    assert a.dtype == np.uint8 and a.shape == (80, 96, 3)
    assert np.array_equal(a, b)


def test_pixels_change_when_the_mesh_changes(sphere, camera):
    a = render(sphere, camera, 96, 96)
    v = sphere.vertices.copy()
    front = np.argsort(-v[:, 2])[:30]  # a bump on the side facing the camera (+z)
    v[front] *= 1.03
    b = render(sphere.with_vertices(v), camera, 96, 96)
    changed = np.any(a != b, axis=2)
    assert changed.sum() > 20
    # only the middle of the image (where the front vertices project) changes
    assert not changed[:, :10].any() and not changed[:, -10:].any()


def test_shape_fills_the_frame_and_background_is_white(sphere, camera):
    img = render(sphere, camera, 64, 64, supersample=1)
    assert (img[0, 0] == 255).all() and (img[-1, -1] == 255).all()
    assert (img[32, 32] < 255).any()
    fid, bary = rasterize(sphere.vertices, sphere.faces, camera, 64, 64)
    covered = fid >= 0
    # an orthographic unit sphere fitted with a 4 % margin covers pi/4 / 1.04^2 of the square
    assert abs(covered.mean() - np.pi / 4 / 1.04 ** 2) < 0.03
    assert np.allclose(bary[covered].sum(axis=1), 1.0)
    assert (bary[covered] >= -1e-12).all()


def test_the_nearest_surface_wins(camera):
    # two parallel squares, the front one (z = 1) hides the back one (z = -1) where they overlap
    sq = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    v = np.r_[sq + [0, 0, -1], sq * 0.5 + [0, 0, 1]]
    f = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]])
    cam = Camera(np.eye(3), np.zeros(3), 1.0)
    fid, _ = rasterize(v, f, cam, 40, 40)
    assert set(np.unique(fid[15:25, 15:25])) <= {2, 3}
    assert set(np.unique(fid[1:5, 1:5])) <= {0, 1}
    # the same with the faces listed the other way round: same winner
    fid2, _ = rasterize(v, f[::-1], cam, 40, 40)
    assert set(np.unique(fid2[15:25, 15:25])) <= {0, 1}  # ids of the front faces after reversal


def test_heat_map_colours_follow_the_scalars(sphere, camera):
    scal = sphere.vertices[:, 0]
    img = render(sphere, camera, 64, 64, supersample=1, vertex_scalars=scal, cmap="coolwarm")
    left, right = img[32, 12].astype(int), img[32, 52].astype(int)
    assert left[2] > left[0] and right[0] > right[2]  # blue on the -x side, red on the +x side
    flat = render(sphere, camera, 64, 64, supersample=1, face_scalars=np.zeros(sphere.n_faces))
    assert np.array_equal(flat, render(sphere, camera, 64, 64, supersample=1, face_scalars=np.zeros(sphere.n_faces)))
