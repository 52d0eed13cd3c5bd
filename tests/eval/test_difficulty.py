"""KITTI difficulty boundaries: height >= 40/25/25 px, occlusion <= 0/1/2, truncation <=
0.15/0.30/0.50 (devkit), each limit inclusive and the levels cumulative.
"""

from __future__ import annotations

import pytest

from vehrecon_jax.eval.difficulty import (
    detection_height_px,
    easiest_level,
    exceeds_level,
    within_level,
)


def box(height):
    return (100.0, 200.0, 150.0, 200.0 + height)


@pytest.mark.parametrize(
    ("truncated", "occluded", "height", "expected"),
    [
        (0.0, 0, 40.0, "easy"),  # every limit exactly at the easy bound
        (0.15, 0, 40.0, "easy"),
        (0.0, 0, 39.99, "moderate"),  # just too small for easy
        (0.1501, 0, 60.0, "moderate"),  # just too truncated for easy
        (0.0, 1, 60.0, "moderate"),
        (0.30, 1, 25.0, "moderate"),  # every limit at the moderate bound
        (0.3001, 0, 60.0, "hard"),
        (0.0, 2, 60.0, "hard"),
        (0.50, 2, 25.0, "hard"),  # every limit at the hard bound
        (0.5001, 0, 60.0, None),
        (0.0, 3, 60.0, None),  # occlusion 3 = unknown: no level
        (0.0, 0, 24.99, None),
    ],
)
def test_levels_at_their_boundaries(truncated, occluded, height, expected):
    assert easiest_level(truncated, occluded, box(height)) == expected


def test_levels_are_cumulative():
    assert within_level(0.0, 0, box(50), "easy")
    assert within_level(0.0, 0, box(50), "moderate")
    assert within_level(0.0, 0, box(50), "hard")
    assert exceeds_level(0.2, 0, box(50), "easy")
    assert not exceeds_level(0.2, 0, box(50), "moderate")


def test_unknown_level_is_rejected():
    with pytest.raises(ValueError, match="difficulty"):
        within_level(0.0, 0, box(50), "medium")


def test_detection_height_is_truncated_like_the_devkit():
    assert detection_height_px((0, 10.0, 5, 34.99)) == 24
    assert detection_height_px((0, 34.99, 5, 10.0)) == 24  # fabs of y1 - y2
    assert detection_height_px((0, 10.0, 5, 35.0)) == 25
