"""The devkit's 2D AP / AOS / OS (R40) on toy detection sets whose values are computed by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.eval.detection import (
    FrameObjects,
    box_overlap,
    clean_data,
    evaluate_detection,
    get_thresholds,
)


def objects(boxes, types=None, alpha=None, scores=None, truncation=None, occlusion=None):
    n = len(boxes)
    return FrameObjects(
        types=tuple(types or ["Car"] * n),
        boxes=np.array(boxes, dtype=np.float64).reshape(-1, 4),
        alpha=np.zeros(n) if alpha is None else np.asarray(alpha, dtype=np.float64),
        truncation=np.zeros(n) if truncation is None else np.asarray(truncation, np.float64),
        occlusion=np.zeros(n, int) if occlusion is None else np.asarray(occlusion, int),
        scores=np.zeros(n) if scores is None else np.asarray(scores, dtype=np.float64),
    )


def car_box(i):
    """Disjoint 60 px high boxes, one per index (easy by height)."""
    return [20.0 * i, 100.0, 20.0 * i + 10.0, 160.0]


def fp_box(i):
    """Boxes that overlap no car box (below them)."""
    return [20.0 * i, 300.0, 20.0 * i + 10.0, 360.0]


def test_box_overlap_by_hand():
    a = [[0, 0, 10, 10]]
    b = [[5, 0, 15, 10], [10, 0, 20, 10], [0, 0, 10, 5]]
    iou = box_overlap(a, b)
    np.testing.assert_allclose(iou, [[50 / 150, 0.0, 0.5]])
    np.testing.assert_allclose(box_overlap(a, b, criterion=0), [[0.5, 0.0, 0.5]])
    np.testing.assert_allclose(box_overlap(a, b, criterion=1), [[0.5, 0.0, 1.0]])


def test_two_cars_three_detections_devkit_value():
    """2 cars, detections 0.9 (hit), 0.8 (false), 0.7 (hit).

    TP scores [0.9, 0.7]: with n_gt = 2, getThresholds keeps both (each TP advances one recall
    step of 1/40). Precision at 0.9 = 1/1, at 0.7 = 2/3; the 41-entry curve is
    [1, 2/3, 0, ..., 0], so AP_R40 = 100 * (2/3) / 40 = 1.667 -- the devkit's value for so few
    objects (it assumes >= 40 objects per class).
    """
    gt = objects([car_box(0), car_box(1)])
    det = objects([car_box(0), fp_box(0), car_box(1)], scores=[0.9, 0.8, 0.7])
    result = evaluate_detection([gt], [det], "easy")
    np.testing.assert_allclose(result.thresholds, [0.9, 0.7])
    np.testing.assert_allclose(result.precision[:3], [1.0, 2.0 / 3.0, 0.0])
    assert result.ap == pytest.approx(100 * (2 / 3) / 40)
    assert result.aos == pytest.approx(result.ap)
    assert result.os == pytest.approx(100.0)


def many_cars(
    n_gt, n_found, n_top_false=0, alpha_offset=0.0, false_types=None, false_in_dontcare=False
):
    """One car per frame; the first ``n_found`` detected with descending scores in (0.5, 1];
    ``n_top_false`` further detections that score above every hit and match no car.
    """
    gts, dets = [], []
    for i in range(n_gt):
        gt_boxes, gt_types = [car_box(0)], ["Car"]
        det_boxes, det_scores, det_alpha = [], [], []
        if i < n_found:
            det_boxes.append(car_box(0))
            det_scores.append(1.0 - 0.5 * i / n_gt)
            det_alpha.append(alpha_offset)
        if i < n_top_false:
            det_boxes.append(fp_box(0))
            det_scores.append(2.0 + i)
            det_alpha.append(0.0)
            if false_types is not None:
                gt_boxes.append(fp_box(0))
                gt_types.append(false_types)
            if false_in_dontcare:
                gt_boxes.append(
                    [fp_box(0)[0] - 5, fp_box(0)[1] - 5, fp_box(0)[2] + 5, fp_box(0)[3] + 5]
                )
                gt_types.append("DontCare")
        gts.append(objects(gt_boxes, types=gt_types))
        dets.append(objects(det_boxes, alpha=det_alpha, scores=det_scores))
    return gts, dets


def test_perfect_detector_many_cars():
    gts, dets = many_cars(100, 100)
    result = evaluate_detection(gts, dets, "easy")
    assert result.n_gt == 100
    assert len(result.thresholds) == 41
    assert result.ap == pytest.approx(100.0)
    assert result.aos == pytest.approx(100.0)


def test_exactly_forty_cars_leaves_the_last_recall_position_unreached():
    """The devkit's sampling quirk: 40 TPs give 40 thresholds, precision[40] stays 0."""
    gts, dets = many_cars(40, 40)
    result = evaluate_detection(gts, dets, "easy")
    assert len(result.thresholds) == 40
    assert result.ap == pytest.approx(97.5)


def test_half_of_the_cars_found():
    """100 cars, the 50 best found, no false positives: precision 1 up to recall 0.5
    (21 thresholds: recall 0, 1/40, ..., 20/40), 0 beyond, so AP = 100 * 20/40 = 50.
    """
    gts, dets = many_cars(100, 50)
    result = evaluate_detection(gts, dets, "easy")
    assert len(result.thresholds) == 21
    assert result.ap == pytest.approx(50.0)
    assert result.recall[-1] == pytest.approx(0.5)


def test_false_positives_above_every_hit():
    """25 false detections outscore 100 hits: at the k-th hit precision is k / (k + 25), which
    grows with k, so after the max-filter every recall position holds the last value
    100 / 125 and AP = 80.
    """
    gts, dets = many_cars(100, 100, n_top_false=25)
    result = evaluate_detection(gts, dets, "easy")
    assert result.ap == pytest.approx(80.0)
    assert result.aos == pytest.approx(80.0)
    assert result.os == pytest.approx(100.0)


@pytest.mark.parametrize(
    ("alpha_offset", "aos", "os"),
    [
        (0.0, 80.0, 100.0),
        (math.pi, 0.0, 0.0),
        (-math.pi, 0.0, 0.0),
        (math.pi / 2, 40.0, 50.0),
        (2 * math.pi, 80.0, 100.0),
    ],
)
def test_aos_for_perfect_flipped_and_perpendicular_orientations(alpha_offset, aos, os):
    """Similarity (1 + cos delta) / 2: 1 when right, 0 when flipped, 1/2 at 90 degrees; false
    positives count 0, so AOS = AP * similarity and OS = 100 * similarity.
    """
    gts, dets = many_cars(100, 100, n_top_false=25, alpha_offset=alpha_offset)
    result = evaluate_detection(gts, dets, "easy")
    assert result.ap == pytest.approx(80.0)
    assert result.aos == pytest.approx(aos, abs=1e-9)
    assert result.os == pytest.approx(os, abs=1e-9)


def test_detections_on_vans_are_ignored_not_false():
    gts, dets = many_cars(100, 100, n_top_false=25, false_types="Van")
    assert evaluate_detection(gts, dets, "easy").ap == pytest.approx(100.0)


def test_detections_on_trucks_are_false():
    gts, dets = many_cars(100, 100, n_top_false=25, false_types="Truck")
    assert evaluate_detection(gts, dets, "easy").ap == pytest.approx(80.0)


def test_detections_in_dontcare_areas_are_not_false():
    gts, dets = many_cars(100, 100, n_top_false=25, false_in_dontcare=True)
    assert evaluate_detection(gts, dets, "easy").ap == pytest.approx(100.0)


def test_van_ground_truth_does_not_count_as_a_miss():
    gts, dets = many_cars(100, 100)
    gts = [g._replace(types=("Car",)) for g in gts]
    gts.append(objects([car_box(0)], types=["Van"]))
    dets.append(objects([]))
    result = evaluate_detection(gts, dets, "easy")
    assert result.n_gt == 100
    assert result.ap == pytest.approx(100.0)


def test_occluded_car_is_ignored_when_easy_and_counted_when_moderate():
    """Ten occlusion-1 cars, missed: no misses at easy (ignored), misses at moderate."""
    gts, dets = many_cars(100, 100)
    for _ in range(10):
        gts.append(objects([car_box(0)], occlusion=[1]))
        dets.append(objects([]))
    easy = evaluate_detection(gts, dets, "easy")
    moderate = evaluate_detection(gts, dets, "moderate")
    assert easy.n_gt == 100 and moderate.n_gt == 110
    assert easy.ap == pytest.approx(100.0)
    assert moderate.ap < 100.0


def test_detection_on_an_ignored_car_is_not_a_false_positive():
    gts, dets = many_cars(100, 100)
    gts.append(objects([car_box(0)], truncation=[0.4]))
    dets.append(objects([car_box(0)], scores=[5.0]))
    assert evaluate_detection(gts, dets, "easy").ap == pytest.approx(100.0)
    # hard admits truncation 0.4: the same detection is then the first hit
    assert evaluate_detection(gts, dets, "hard").n_gt == 101


def test_small_detections_are_ignored_by_their_truncated_height():
    """Devkit: a detection's height is truncated to an integer before ``< 25``."""
    gt = objects([[0, 0, 10, 60]])
    low = objects([[0, 0, 10, 60], [100, 0, 110, 24.99]], scores=[1.0, 2.0])
    clean = clean_data(gt, low, "moderate")
    assert list(clean.ignored_det) == [0, 1]
    tall = objects([[0, 0, 10, 60], [100, 0, 110, 25.0]], scores=[1.0, 2.0])
    assert list(clean_data(gt, tall, "moderate").ignored_det) == [0, 0]


def test_invalid_alpha_disables_aos():
    gts, dets = many_cars(100, 100)
    dets[0] = dets[0]._replace(alpha=np.array([-10.0]))
    result = evaluate_detection(gts, dets, "easy")
    assert result.aos is None and result.os is None and result.ap == pytest.approx(100.0)


def test_iou_threshold_is_strict():
    """IoU exactly 0.7 is not a hit (the devkit tests overlap > 0.7)."""
    gt = objects([[0, 0, 100, 60]])
    # inter = 70 * 60, union = 100 * 60: IoU = 0.7
    det = objects([[0, 0, 70, 60]], scores=[1.0])
    assert len(evaluate_detection([gt], [det], "easy").thresholds) == 0  # no TP
    det = objects([[0, 0, 71, 60]], scores=[1.0])
    assert len(evaluate_detection([gt], [det], "easy").thresholds) == 1


def test_get_thresholds_by_hand():
    # four objects, four TP scores: every TP advances one step
    assert get_thresholds([0.1, 0.4, 0.3, 0.2], 4) == [0.4, 0.3, 0.2, 0.1]
    assert get_thresholds([], 10) == []


@given(
    st.lists(
        st.tuples(st.booleans(), st.floats(0.0, 1.0), st.floats(-3.0, 3.0)), min_size=1, max_size=60
    )
)
def test_ap_and_aos_are_bounded(rows):
    """Any detector: 0 <= AOS <= AP <= 100 (similarity <= 1)."""
    gts, dets = [], []
    for hit, score, alpha in rows:
        gts.append(objects([car_box(0)]))
        dets.append(objects([car_box(0) if hit else fp_box(0)], alpha=[alpha], scores=[score]))
    result = evaluate_detection(gts, dets, "moderate")
    assert 0.0 <= result.ap <= 100.0 + 1e-9
    assert 0.0 <= result.aos <= result.ap + 1e-9
