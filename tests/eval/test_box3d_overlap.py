"""Rotated BEV / 3D box overlaps against shapely (an independent polygon library) and by hand."""

from __future__ import annotations

import numpy as np
import pytest
import shapely
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.eval.box3d_overlap import (
    bev_corners,
    bev_overlap,
    box3d_overlap,
    convex_intersection,
    polygon_area,
)


def _shapely_footprint(box):
    """The devkit's toPolygon, written independently: corners of the l x w rectangle rotated by
    the devkit's matrix [[cos, sin], [-sin, cos]] and moved to (x, z)."""
    x, _, z, _, w, length, ry = box
    c, s = np.cos(ry), np.sin(ry)
    local = [(length / 2, w / 2), (length / 2, -w / 2), (-length / 2, -w / 2), (-length / 2, w / 2)]
    return shapely.Polygon([(c * u + s * v + x, -s * u + c * v + z) for u, v in local])


def _shapely_bev(a, b):
    pa, pb = _shapely_footprint(a), _shapely_footprint(b)
    inter = pa.intersection(pb).area
    return inter / pa.union(pb).area


def _shapely_3d(a, b):
    pa, pb = _shapely_footprint(a), _shapely_footprint(b)
    inter = pa.intersection(pb).area
    # KITTI: y is the bottom (y down), the box spans [y - h, y]
    dy = max(0.0, min(a[1], b[1]) - max(a[1] - a[3], b[1] - b[3]))
    vol_a, vol_b = a[3] * a[4] * a[5], b[3] * b[4] * b[5]
    return inter * dy / (vol_a + vol_b - inter * dy)


def _random_boxes(rng, n, spread=4.0):
    x = rng.uniform(-spread, spread, n)
    y = rng.uniform(1.0, 2.0, n)
    z = rng.uniform(10 - spread, 10 + spread, n)
    h = rng.uniform(1.2, 2.0, n)
    w = rng.uniform(1.4, 2.2, n)
    length = rng.uniform(3.0, 5.5, n)
    ry = rng.uniform(-np.pi, np.pi, n)
    return np.stack([x, y, z, h, w, length, ry], axis=1)


@pytest.mark.parametrize("seed", range(5))
def test_overlaps_agree_with_shapely_on_random_box_sets(seed):
    rng = np.random.default_rng(seed)
    a = _random_boxes(rng, 25)
    # near copies of a (jitter) and independent boxes, so that overlaps span 0..1
    b = np.concatenate(
        [a + rng.normal(0, [0.3, 0.1, 0.3, 0.1, 0.1, 0.2, 0.3], a.shape), _random_boxes(rng, 15)]
    )
    bev, vol = bev_overlap(a, b), box3d_overlap(a, b)
    expected_bev = np.array([[_shapely_bev(p, q) for q in b] for p in a])
    expected_3d = np.array([[_shapely_3d(p, q) for q in b] for p in a])
    np.testing.assert_allclose(bev, expected_bev, atol=1e-9)
    np.testing.assert_allclose(vol, expected_3d, atol=1e-9)
    assert (expected_bev > 0.5).sum() >= 10 and (expected_bev == 0).sum() >= 10


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.floats(-3, 3), min_size=2, max_size=2),
    st.floats(-np.pi, np.pi),
    st.floats(-np.pi, np.pi),
    st.floats(0.5, 5),
    st.floats(0.5, 5),
)
def test_bev_property_matches_shapely(offset, ry_a, ry_b, length, width):
    a = np.array([0.0, 1.5, 10.0, 1.5, width, length, ry_a])
    b = np.array([offset[0], 1.5, 10.0 + offset[1], 1.5, 1.8, 4.2, ry_b])
    assert bev_overlap(a, b)[0, 0] == pytest.approx(_shapely_bev(a, b), abs=1e-9)
    # symmetric in its arguments, 1 with itself
    assert bev_overlap(b, a)[0, 0] == pytest.approx(bev_overlap(a, b)[0, 0], abs=1e-12)
    assert bev_overlap(a, a)[0, 0] == pytest.approx(1.0)


def test_hand_computed_cases():
    # two axis-aligned 4 x 2 footprints (ry = 0: length along x), shifted by 2 m along x:
    # intersection 2 x 2 = 4, union 8 + 8 - 4 = 12
    a = np.array([0.0, 1.5, 10.0, 1.5, 2.0, 4.0, 0.0])
    b = np.array([2.0, 1.5, 10.0, 1.5, 2.0, 4.0, 0.0])
    assert bev_overlap(a, b)[0, 0] == pytest.approx(4 / 12)
    # same footprint, heights [0, 1.5] and [0.5, 2.0] in -y: overlap 1.0 of height 1.5 each
    c = np.array([0.0, 1.0, 10.0, 1.5, 2.0, 4.0, 0.0])
    assert box3d_overlap(a, c)[0, 0] == pytest.approx(8 * 1.0 / (12 + 12 - 8))
    # a quarter turn about y of a 4 x 2 box centred on another's centre: a 2 x 2 square shared
    d = np.array([0.0, 1.5, 10.0, 1.5, 2.0, 4.0, np.pi / 2])
    assert bev_overlap(a, d)[0, 0] == pytest.approx(4 / 12)
    # criterion 0 / 1: over the first / second box's area
    assert bev_overlap(a, b, criterion=0)[0, 0] == pytest.approx(0.5)
    far = np.array([50.0, 1.5, 10.0, 1.5, 2.0, 4.0, 0.0])
    assert bev_overlap(a, far)[0, 0] == 0.0 and box3d_overlap(a, far)[0, 0] == 0.0


def test_corners_follow_the_devkit_rotation():
    # ry = pi/2: the devkit's matrix sends the length axis (1, 0) to (cos, -sin) = (0, -1)
    corners = bev_corners(np.array([0.0, 0.0, 0.0, 1.0, 2.0, 4.0, np.pi / 2]))[0]
    np.testing.assert_allclose(corners[0], [1.0, -2.0], atol=1e-12)
    assert polygon_area(corners) == pytest.approx(8.0)


def test_convex_intersection_of_disjoint_and_nested():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], dtype=float)
    inner = square * 0.5 + 0.5
    assert polygon_area(convex_intersection(square, inner)) == pytest.approx(1.0)
    assert convex_intersection(square, square + 5).shape == (0, 2)
    # orientation of the input does not matter
    assert polygon_area(convex_intersection(square[::-1], inner)) == pytest.approx(1.0)
