"""experiments/cnn_on_scenes.py's helpers on hand-computed cases (the CNN run itself is an
experiment, not a test)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.experiments.scripts import load_script


@pytest.fixture(scope="module")
def script():
    return load_script("cnn_on_scenes")


def test_angular_error_wraps_around(script):
    assert script.angular_error_deg(np.radians(350), np.radians(10)) == pytest.approx(20.0)
    assert script.angular_error_deg(0.0, np.pi) == pytest.approx(180.0)
    assert script.angular_error_deg(1.0, 1.0) == 0.0


def test_peak_positions_map_crop_pixels_to_the_box(script):
    heat = np.zeros((4, 4, 2), np.float32)
    heat[1, 2, 0] = 0.9  # row 1, column 2
    heat[3, 0, 1] = 0.2
    positions, maxima = script.peak_positions(heat, (0.0, 10.0, 8.0, 18.0))  # 2 px per crop px
    np.testing.assert_allclose(positions, [[5.0, 13.0], [1.0, 17.0]])
    np.testing.assert_allclose(maxima, [0.9, 0.2])


def test_summary_counts_shares_and_medians(script):
    records = [
        {
            "viewpoint_error_deg": 10.0,
            "type_correct": True,
            "strong_peaks": 2,
            "pck_correct": 3,
            "pck_total": 4,
            "peak_error_box": 0.1,
            "box_over_keypoint_extent_wh": [1.0, 1.2],
        },
        {
            "viewpoint_error_deg": 170.0,
            "type_correct": False,
            "strong_peaks": 0,
            "pck_correct": 0,
            "pck_total": 6,
            "peak_error_box": None,
        },
    ]
    s = script.summary(records)
    assert s["n"] == 2
    assert s["viewpoint_within_22_5_pct"] == 50.0 and s["viewpoint_front_back_pct"] == 50.0
    assert s["type_top1_pct"] == 50.0 and s["vehicles_with_strong_peaks_pct"] == 50.0
    assert s["peak_error_box_median"] == pytest.approx(0.1)
    assert s["box_over_keypoint_extent_median_wh"] == [1.0, 1.2] and s["box_ratio_n"] == 1
    assert s["keypoint_pck_0_1_pct"] == pytest.approx(30.0)  # 3 of 10 visible keypoints
    assert s["visible_keypoints_per_vehicle_mean"] == pytest.approx(5.0)
    assert script.summary([]) == {"n": 0}


def test_keypoint_visibility_reads_the_surface_at_the_keypoints_pixel(script):
    """Hand-made depth: a 10 m wall with a 5 m occluder over columns 0-4."""
    import numpy as np

    depth = np.full((20, 20), 10.0)
    depth[:, :5] = 5.0
    points = np.array([[0, 0, 10.0], [0, 0, 10.0], [0, 0, 9.0], [0, 0, 10.0]])
    uv = np.array([[12.0, 10.0], [2.0, 10.0], [2.0, 10.0], [30.0, 10.0]])
    box = (0.0, 0.0, 19.5, 19.5)
    visible = script.keypoint_visibility(points, uv, depth, box)
    # on the wall: seen; behind the occluder: hidden; in front of the wall but behind the
    # occluder: hidden; outside the image and the box: not counted
    assert visible.tolist() == [True, False, False, False]


def test_end_seen_splits_the_circle_at_30_deg_from_each_end(script):
    assert script.end_seen(0.0) == "front" and script.end_seen(355.0) == "front"
    assert script.end_seen(29.9) == "front" and script.end_seen(30.0) == "side"
    assert script.end_seen(180.0) == "rear" and script.end_seen(151.0) == "rear"
    assert script.end_seen(150.0) == "side" and script.end_seen(209.9) == "rear"
    assert script.end_seen(90.0) == "side" and script.end_seen(-5.0) == "front"


def test_by_end_seen_counts_confusions_per_end_and_far(script):
    def record(viewpoint, error, distance):
        return {
            "true_viewpoint_deg": viewpoint,
            "viewpoint_error_deg": error,
            "distance_m": distance,
            "type_correct": True,
            "strong_peaks": 0,
            "pck_correct": 0,
            "pck_total": 1,
            "peak_error_box": None,
        }

    records = [record(178.0, 175.0, 33.0), record(182.0, 3.0, 10.0), record(5.0, 2.0, 30.0)]
    out = script.by_end_seen(records)
    assert out["rear"]["n"] == 2 and out["rear"]["viewpoint_front_back_pct"] == 50.0
    assert out["rear beyond 25 m"]["n"] == 1
    assert out["rear beyond 25 m"]["viewpoint_front_back_pct"] == 100.0
    assert out["front"]["n"] == 1 and out["front"]["viewpoint_front_back_pct"] == 0.0
    assert out["side"] == {"n": 0} and out["side beyond 25 m"] == {"n": 0}
