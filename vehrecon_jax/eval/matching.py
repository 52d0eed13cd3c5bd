"""One-to-one assignment of predictions to ground truth by 2D IoU, for the pose and shape metrics.

The paper's pose and shape criteria compare each reconstructed vehicle with its reference; they
say nothing about how a detection is associated with a reference. We assign, per frame, the
predictions to the ground-truth boxes so that the summed IoU of the assigned pairs is maximal
among all one-to-one assignments whose pairs all have ``IoU >= min_iou`` (a maximum-weight
bipartite matching, solved exactly by :func:`scipy.optimize.linear_sum_assignment`). Unlike a
greedy assignment it does not depend on the order of the rows. Scores play no part: the pose
metrics are computed on the matched pairs, and how many references found a partner is reported
separately as recall, so pose accuracy is not confounded with detection.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

from vehrecon_jax.eval.detection import box_overlap

#: Default IoU a prediction needs with a reference to be its partner (the PASCAL criterion).
DEFAULT_MATCH_IOU = 0.5


def match_by_iou(
    pred_boxes: np.ndarray, gt_boxes: np.ndarray, min_iou: float = DEFAULT_MATCH_IOU
) -> list[tuple[int, int, float]]:
    """Maximum-IoU one-to-one matching of predictions (P, 4) to references (G, 4).

    Returns:
      ``(pred_index, gt_index, iou)`` for every matched pair, sorted by ``gt_index``.
    """
    pred_boxes = np.asarray(pred_boxes, dtype=np.float64).reshape(-1, 4)
    gt_boxes = np.asarray(gt_boxes, dtype=np.float64).reshape(-1, 4)
    if len(pred_boxes) == 0 or len(gt_boxes) == 0:
        return []
    iou = box_overlap(pred_boxes, gt_boxes, criterion=-1)
    eligible = iou >= min_iou
    # pairs below the threshold weigh 0 and are dropped after the assignment, so the optimum
    # is the maximum-weight matching among eligible pairs
    rows, cols = linear_sum_assignment(np.where(eligible, iou, 0.0), maximize=True)
    pairs = [
        (int(r), int(c), float(iou[r, c]))
        for r, c in zip(rows, cols, strict=True)
        if eligible[r, c]
    ]
    return sorted(pairs, key=lambda pair: pair[1])
