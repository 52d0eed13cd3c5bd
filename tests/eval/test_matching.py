"""One-to-one 2D IoU matching for the pose metrics."""

from __future__ import annotations

import numpy as np

from vehrecon_jax.eval.detection import box_overlap
from vehrecon_jax.eval.matching import match_by_iou


def test_each_prediction_to_its_own_reference():
    gt = [[0, 0, 10, 10], [20, 0, 30, 10]]
    pred = [[21, 0, 31, 10], [0, 0, 10, 10], [100, 0, 110, 10]]
    pairs = match_by_iou(pred, gt, 0.5)
    assert [(p, g) for p, g, _ in pairs] == [(1, 0), (0, 1)]
    assert pairs[0][2] == 1.0


def test_matching_maximises_total_iou_not_greedy():
    """Greedy by IoU would give prediction A to reference 0 (IoU 9/11) and leave prediction B
    only reference 1 (IoU 1/4 < 0.5); the optimum pairs A-1 (2/3) and B-0 (7/13).
    """
    gt = [[0, 0, 10, 10], [3, 0, 13, 10]]
    pred = [[1, 0, 11, 10], [-3, 0, 7, 10]]
    np.testing.assert_allclose(box_overlap(pred, gt), [[9 / 11, 8 / 12], [7 / 13, 4 / 16]])
    pairs = match_by_iou(pred, gt, 0.5)
    assert [(p, g) for p, g, _ in pairs] == [(1, 0), (0, 1)]
    np.testing.assert_allclose([iou for _, _, iou in pairs], [7 / 13, 8 / 12])


def test_pairs_below_the_threshold_are_dropped():
    gt = [[0, 0, 10, 10]]
    pred = [[5, 0, 15, 10]]  # IoU 1/3
    assert match_by_iou(pred, gt, 0.5) == []
    assert len(match_by_iou(pred, gt, 0.3)) == 1


def test_empty_inputs():
    assert match_by_iou(np.zeros((0, 4)), [[0, 0, 1, 1]]) == []
    assert match_by_iou([[0, 0, 1, 1]], np.zeros((0, 4))) == []
