"""The z-buffer rasteriser against independent references: OpenCV polygon filling for coverage,
analytic plane depth, occlusion order, perspective-correct interpolation."""

from __future__ import annotations

import cv2
import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from vehrecon_jax.render.rasterizer import Intrinsics, interpolate, project_points, rasterize

K = Intrinsics(100.0, 100.0, 31.5, 23.5, 64, 48)


def _quad(z: float, half: float = 0.5, x: float = 0.0):
    """A square facing the camera at depth z, centred on the optical axis (shifted by x)."""
    vertices = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    vertices[:, 0] += x
    return vertices, np.array([[0, 1, 2], [0, 2, 3]])


def test_square_covers_exactly_the_pixel_centres_inside():
    vertices, faces = _quad(4.0, 0.5)  # projects to u in [19, 44], v in [11, 36]
    fragments = rasterize(vertices, faces, K)
    uv = project_points(vertices, K)
    cols, rows = np.arange(K.width), np.arange(K.height)
    inside = (
        (cols[None, :] >= uv[:, 0].min())
        & (cols[None, :] <= uv[:, 0].max())
        & (rows[:, None] >= uv[:, 1].min())
        & (rows[:, None] <= uv[:, 1].max())
    )
    np.testing.assert_array_equal(fragments.face >= 0, inside)
    np.testing.assert_allclose(fragments.depth[inside], 4.0, rtol=1e-6)
    assert np.all(np.isinf(fragments.depth[~inside]))


def test_nearer_surface_wins_whatever_the_drawing_order():
    near_v, near_f = _quad(3.0, 0.3)
    far_v, far_f = _quad(6.0, 1.0)
    for first, second in (((near_v, near_f), (far_v, far_f)), ((far_v, far_f), (near_v, near_f))):
        vertices = np.concatenate([first[0], second[0]])
        faces = np.concatenate([first[1], second[1] + 4])
        fragments = rasterize(vertices, faces, K)
        centre = fragments.depth[int(K.cy), int(K.cx)]
        assert np.isclose(centre, 3.0, rtol=1e-6)
        assert np.isclose(fragments.depth[23, 17], 6.0)


def test_groups_report_unoccluded_coverage():
    near_v, near_f = _quad(3.0, 0.3)
    far_v, far_f = _quad(6.0, 0.6)
    vertices = np.concatenate([near_v, far_v])
    faces = np.concatenate([near_f, far_f + 4])
    groups = np.array([0, 0, 1, 1])
    fragments = rasterize(vertices, faces, K, groups=groups, n_groups=2)
    alone = rasterize(far_v, far_f, K)
    np.testing.assert_array_equal(fragments.coverage[1], alone.face >= 0)
    visible_far = np.isin(fragments.face, [2, 3])
    assert visible_far.sum() < fragments.coverage[1].sum()  # the near square hides part of it


def test_slanted_plane_depth_and_perspective_correct_interpolation():
    # a road-like plane y = 1 from z = 2 to z = 20: depth at row v is exactly fy * 1 / (v - cy)
    vertices = np.array([[-5, 1.0, 2.0], [5, 1.0, 2.0], [5, 1.0, 20.0], [-5, 1.0, 20.0]])
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    fragments = rasterize(vertices, faces, K)
    rows = np.arange(K.height)
    drawn = fragments.face >= 0
    for v in rows[rows > K.cy + 6]:
        expected = K.fy / (v - K.cy)
        got = fragments.depth[v][drawn[v]]
        assert got.size
        np.testing.assert_allclose(got, expected, rtol=2e-5)
    # interpolating the vertices' own z reproduces the depth (perspective-correct weights)
    z = interpolate(fragments, faces, vertices[:, 2:3])[..., 0]
    np.testing.assert_allclose(z[drawn], fragments.depth[drawn], rtol=1e-4)


@given(
    corners=st.lists(
        st.tuples(st.floats(-0.8, 0.8), st.floats(-0.6, 0.6), st.floats(2.0, 8.0)),
        min_size=3,
        max_size=3,
    )
)
@example(corners=[(0.0, 0.0, 2.0), (-0.75, 0.0, 2.0), (-0.75, 0.0, 2.0)])  # collinear: no area
def test_coverage_matches_opencv_polygon_fill(corners):
    vertices = np.array(corners, dtype=np.float64)
    faces = np.array([[0, 1, 2]])
    uv = project_points(vertices, K)
    e1, e2 = uv[1] - uv[0], uv[2] - uv[0]
    fragments = rasterize(vertices, faces, K)
    reference = np.zeros((K.height, K.width), np.uint8)
    cv2.fillPoly(reference, [np.round(uv * 256).astype(np.int32)], 1, lineType=cv2.LINE_8, shift=8)
    ours = fragments.face >= 0
    # both sample pixel centres; they may differ only on pixels the edges pass through
    disagreement = np.logical_xor(ours, reference.astype(bool)).sum()
    perimeter = sum(np.linalg.norm(uv[i] - uv[(i + 1) % 3]) for i in range(3))
    assert disagreement <= perimeter + 3
    # the part of the triangle inside the image (pixel centres 0 .. W-1, 0 .. H-1): a large
    # triangle may lie mostly off the image (seen: a 39 px^2 sliver just below its last row)
    image = np.array(
        [
            [-0.5, -0.5],
            [K.width - 0.5, -0.5],
            [K.width - 0.5, K.height - 0.5],
            [-0.5, K.height - 0.5],
        ],
        np.float32,
    )
    triangle = uv.astype(np.float32)
    if e1[0] * e2[1] - e1[1] * e2[0] < 0:
        triangle = triangle[::-1].copy()  # counter-clockwise, as the image rectangle
    visible_area, _ = cv2.intersectConvexConvex(triangle, image)
    # OpenCV returns the whole rectangle's area for a degenerate (collinear) triangle (seen:
    # 3072 px^2 for corners on one line); the intersection is never larger than the triangle
    visible_area = min(visible_area, 0.5 * abs(e1[0] * e2[1] - e1[1] * e2[0]))
    if visible_area > 30:
        assert ours.sum() > 0.5 * visible_area


def test_faces_behind_the_near_plane_are_dropped_and_empty_input_is_fine():
    vertices, faces = _quad(0.01)
    assert (rasterize(vertices, faces, K).face < 0).all()
    empty = rasterize(np.zeros((0, 3)), np.zeros((0, 3), int), K)
    assert (empty.face < 0).all() and empty.coverage.shape == (0, K.height, K.width)
