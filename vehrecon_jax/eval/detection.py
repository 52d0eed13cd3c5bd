"""The official KITTI detection metrics: AP (2D box, bird's-eye view, 3D) and AOS with 40 and 11
recall positions, and OS = AOS / AP.

A re-implementation, step by step, of the image-plane ("IMAGE" metric) branch of the devkit's
``evaluate_object_3d_offline.cpp`` (Geiger et al.; 40 recall positions since 2019), so that the
numbers are comparable with the leaderboard and with the paper's Tab. "Comparison":

1. ``clean_data`` per frame and difficulty: ground truth of the evaluated class that is within
   the level counts (``ignored_gt = 0``, it adds to the recall denominator ``n_gt``); a
   neighbouring class (*Van* for *Car*, *Person_sitting* for *Pedestrian*) or an evaluated-class
   object outside the level is ignored (``1``: a detection on it is neither TP nor FP); other
   classes are skipped (``-1``). *DontCare* boxes are collected as "stuff" areas. A detection
   lower than the level's minimum height is ignored (``1``, whatever its class); else a detection
   of the class counts (``0``) and others are skipped (``-1``).
2. ``compute_statistics`` walks the ground truth in file order and assigns to each the unassigned
   detection with IoU > ``min_overlap`` (strictly): in the first pass (no FP) the one with the
   highest score; in the thresholded passes the one with the largest overlap, preferring counted
   over ignored detections. A counted GT with no detection is an FN; an assignment involving an
   ignored GT or detection is absorbed; otherwise it is a TP (orientation difference
   ``alpha_gt - alpha_det`` recorded). Unassigned counted detections above the threshold are FP,
   minus those covering a DontCare box by more than ``min_overlap`` of their own area.
3. ``get_thresholds`` picks from the TP scores (sorted, descending) one score per recall step of
   1/40, starting at the first detection; ``precision[i] = TP/(TP+FP)`` and
   ``aos[i] = sum_TP (1 + cos delta)/2 / (TP+FP)`` at the i-th threshold (41 entries, unreached
   ones 0), each replaced by its maximum over ``i..40``.
4. ``AP_R40 = 100 * sum_{i=1}^{40} precision[i] / 40`` (and likewise AOS): recall position 0 is
   left out, as in the devkit's R40 output and in ``get_mAP_R40`` of the python port.

``AP_R11 = 100 * sum_{i=0,4,...,40} precision[i] / 11`` is the older 11-point figure as the
devkit's python port (OpenPCDet, mmdetection3d ``get_mAP``) computes it: every fourth of the 41
recall positions of the same curve, position 0 included.

``metric`` selects the overlap of the assignment: "bbox" the 2D box IoU above, "bev" and "3d" the
rotated footprint and box IoU of :mod:`vehrecon_jax.eval.box3d_overlap` (devkit
``groundBoxOverlap`` / ``box3DOverlap``). Everything else is shared: difficulty levels and
detection heights are judged on the 2D boxes, for every metric, as in the devkit. For "bev" and
"3d" DontCare areas suppress no false positive: the devkit measures them with the same 3D
overlap, and DontCare rows carry no 3D box (dimensions -1 at -1000 m), so none ever qualifies;
the python port skips the step for these metrics.

Two consequences of the devkit's sampling are kept on purpose: the i-th threshold stands for
recall ``i/40`` only when there are at least about 40 counted objects (with fewer, every TP
advances one step of 1/40), and a perfect detector of exactly 40 objects leaves ``precision[40]``
unreached (AP 97.5); a single object can never raise AP above 0, since its one threshold is
recall position 0. The devkit evaluates a class only when it was detected at least once; here a
class without detections gets AP 0. It skips AOS when any detection has ``alpha == -10``; here
:func:`evaluate_detection` returns ``aos = None`` then. Where the devkit would divide 0 by 0
(no TP nor FP at a threshold) the precision is taken as 0.

Boxes are ``(x1, y1, x2, y2)`` in pixels; the overlap uses ``x2 - x1`` (no +1), as the devkit.

Checked against the devkit itself: its IMAGE branch (prclibo/kitti_eval, boost-only parts cut,
compiled outside this repository, which does not ship it) and this module gave the same
easy/moderate/hard AP and AOS, to the 1e-10 of its printout, on 110 random KITTI-format label
sets of 1-150 frames with cars, vans, pedestrians, trucks, DontCare areas, heights, occlusions
and truncations at and around every level boundary, jittered and false detections.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

import numpy as np

from vehrecon_jax.eval.box3d_overlap import bev_overlap, box3d_overlap
from vehrecon_jax.eval.difficulty import detection_height_px, exceeds_level, limits

#: Recall positions of the precision curve (0, 1/40, ..., 1), the devkit's N_SAMPLE_PTS.
N_SAMPLE_POINTS = 41

#: Neighbouring classes that are ignored, not counted as misses (devkit ``cleanData``).
NEIGHBOUR_CLASS = {"car": "van", "pedestrian": "person_sitting"}

#: Overlap measures of :func:`evaluate_detection` (the devkit's IMAGE, GROUND, BOX3D).
METRICS = ("bbox", "bev", "3d")

#: The devkit's marker for "no orientation estimate".
INVALID_ALPHA = -10.0

_NO_DETECTION = -10000000.0


class FrameObjects(NamedTuple):
    """The objects of one frame, as arrays (ground truth or detections).

    Attributes:
      types: object type per row, e.g. 'Car', 'Van', 'DontCare'.
      boxes: (N, 4) float64 ``x1, y1, x2, y2``.
      alpha: (N,) observation angle (radians).
      truncation, occlusion: (N,) ground-truth only (zeros for detections).
      scores: (N,) detection score (zeros for ground truth).
      boxes_3d: (N, 7) ``x, y, z, h, w, l, rotation_y`` (the label's location, dimensions and
        heading; :mod:`vehrecon_jax.eval.box3d_overlap`), needed by the "bev" and "3d" metrics.
    """

    types: tuple[str, ...]
    boxes: np.ndarray
    alpha: np.ndarray
    truncation: np.ndarray
    occlusion: np.ndarray
    scores: np.ndarray
    boxes_3d: np.ndarray | None = None

    @classmethod
    def from_labels(cls, labels) -> FrameObjects:
        """From :class:`vehrecon_jax.data.kitti.Label` rows (scores of None become 0)."""
        labels = list(labels)
        return cls(
            types=tuple(label.type for label in labels),
            boxes=np.array([label.bbox for label in labels], dtype=np.float64).reshape(-1, 4),
            alpha=np.array([label.alpha for label in labels], dtype=np.float64),
            truncation=np.array([label.truncated for label in labels], dtype=np.float64),
            occlusion=np.array([label.occluded for label in labels], dtype=np.int64),
            scores=np.array(
                [0.0 if label.score is None else label.score for label in labels],
                dtype=np.float64,
            ),
            boxes_3d=np.array(
                [(*label.location, *label.dimensions, label.rotation_y) for label in labels],
                dtype=np.float64,
            ).reshape(-1, 7),
        )

    @classmethod
    def from_boxes(cls, boxes, scores, kind: str = "Car") -> FrameObjects:
        """Detections known by box and score only (no orientation: alpha -10, so no AOS)."""
        scores = np.asarray(scores, dtype=np.float64).reshape(-1)
        n = len(scores)
        return cls(
            types=(kind,) * n,
            boxes=np.asarray(boxes, dtype=np.float64).reshape(-1, 4),
            alpha=np.full(n, -10.0),
            truncation=np.zeros(n),
            occlusion=np.zeros(n, np.int64),
            scores=scores,
        )

    @property
    def count(self) -> int:
        return len(self.types)


class DetectionResult(NamedTuple):
    """AP / AOS / OS of one class at one difficulty, for one overlap metric.

    Attributes:
      ap, aos: percent, 40 recall positions; ``aos`` is None when some detection carries no
        orientation (alpha -10) or the metric is not "bbox".
      os: ``100 * aos / ap`` (None when AP is 0 or AOS is None).
      precision, orientation_similarity: (41,) the filtered curves (fractions).
      recall: (n_thresholds,) recall at each sampled score threshold.
      thresholds: the sampled score thresholds.
      n_gt: counted ground-truth objects (recall denominator).
      ap_r11, aos_r11: the same curves at 11 recall positions (module docstring).
    """

    ap: float
    aos: float | None
    os: float | None
    precision: np.ndarray
    orientation_similarity: np.ndarray | None
    recall: np.ndarray
    thresholds: np.ndarray
    n_gt: int
    ap_r11: float
    aos_r11: float | None


def box_overlap(a: np.ndarray, b: np.ndarray, criterion: int = -1) -> np.ndarray:
    """Overlap of every box of ``a`` (N, 4) with every box of ``b`` (M, 4), (N, M).

    ``criterion`` -1: intersection over union; 0: over the area of the ``a`` box; 1: over the
    area of the ``b`` box (devkit ``imageBoxOverlap``). Disjoint or touching boxes give 0.
    """
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    w = np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0])
    h = np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1])
    valid = (w > 0) & (h > 0)
    inter = np.where(valid, w * h, 0.0)
    area_a = ((a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1]))[:, None]
    area_b = ((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]))[None, :]
    if criterion == -1:
        denominator = area_a + area_b - inter
    elif criterion == 0:
        denominator = np.broadcast_to(area_a, inter.shape)
    elif criterion == 1:
        denominator = np.broadcast_to(area_b, inter.shape)
    else:
        raise ValueError(f"criterion must be -1, 0 or 1, got {criterion}")
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(valid, inter / np.where(valid, denominator, 1.0), 0.0)


class _CleanFrame(NamedTuple):
    ignored_gt: np.ndarray  # (G,) int: 0 counted, 1 ignored, -1 other class
    ignored_det: np.ndarray  # (D,) int: 0 counted, 1 ignored (too small), -1 other class
    dontcare: np.ndarray  # (C, 4) DontCare boxes
    n_gt: int


def clean_data(
    gt: FrameObjects, det: FrameObjects, difficulty: str, class_name: str = "car"
) -> _CleanFrame:
    """The devkit's ``cleanData`` for one frame (see the module docstring, step 1)."""
    cls = class_name.lower()
    neighbour = NEIGHBOUR_CLASS.get(cls)
    ignored_gt = np.empty(gt.count, dtype=np.int64)
    n_gt = 0
    for i, kind in enumerate(gt.types):
        kind = kind.lower()
        if kind == cls:
            valid_class = 1
        elif neighbour is not None and kind == neighbour:
            valid_class = 0
        else:
            valid_class = -1
        ignore = exceeds_level(gt.truncation[i], gt.occlusion[i], gt.boxes[i], difficulty)
        if valid_class == 1 and not ignore:
            ignored_gt[i] = 0
            n_gt += 1
        elif valid_class == 0 or (ignore and valid_class == 1):
            ignored_gt[i] = 1
        else:
            ignored_gt[i] = -1
    dontcare = np.array(
        [gt.boxes[i] for i, kind in enumerate(gt.types) if kind.lower() == "dontcare"],
        dtype=np.float64,
    ).reshape(-1, 4)
    min_height = limits(difficulty).min_height_px
    ignored_det = np.empty(det.count, dtype=np.int64)
    for j, kind in enumerate(det.types):
        if detection_height_px(det.boxes[j]) < min_height:
            ignored_det[j] = 1
        elif kind.lower() == cls:
            ignored_det[j] = 0
        else:
            ignored_det[j] = -1
    return _CleanFrame(ignored_gt, ignored_det, dontcare, n_gt)


class _FrameStatistics(NamedTuple):
    tp: int
    fp: int
    fn: int
    similarity: float  # sum over TP of (1 + cos delta) / 2; -1 when no TP and no FP
    tp_scores: list[float]


def compute_statistics(
    gt: FrameObjects,
    det: FrameObjects,
    clean: _CleanFrame,
    overlap: np.ndarray,
    compute_fp: bool,
    compute_aos: bool = False,
    threshold: float = 0.0,
    min_overlap: float = 0.7,
) -> _FrameStatistics:
    """The devkit's ``computeStatistics`` for one frame (module docstring, step 2).

    ``overlap`` is the (D, G) IoU of detections with ground truth.
    """
    # plain Python lists: this double loop runs frames x thresholds x difficulties times, and
    # scalar access to lists is several times faster than to NumPy arrays
    n_det = det.count
    ignored_gt = clean.ignored_gt.tolist()
    ignored_det = clean.ignored_det.tolist()
    scores = det.scores.tolist()
    overlaps = overlap.tolist()
    assigned = [False] * n_det
    below = [s < threshold for s in scores] if compute_fp else [False] * n_det
    tp = fp = fn = 0
    tp_scores: list[float] = []
    delta: list[float] = []
    for i in range(gt.count):
        if ignored_gt[i] == -1:
            continue
        det_index = -1
        valid_detection = _NO_DETECTION
        max_overlap = 0.0
        assigned_ignored_det = False
        for j in range(n_det):
            if ignored_det[j] == -1 or assigned[j] or below[j]:
                continue
            o = overlaps[j][i]
            if not compute_fp and o > min_overlap and scores[j] > valid_detection:
                det_index, valid_detection = j, scores[j]
            elif (
                compute_fp
                and o > min_overlap
                and (o > max_overlap or assigned_ignored_det)
                and ignored_det[j] == 0
            ):
                max_overlap, det_index, valid_detection = o, j, 1.0
                assigned_ignored_det = False
            elif (
                compute_fp
                and o > min_overlap
                and valid_detection == _NO_DETECTION
                and ignored_det[j] == 1
            ):
                det_index, valid_detection = j, 1.0
                assigned_ignored_det = True
        if valid_detection == _NO_DETECTION and ignored_gt[i] == 0:
            fn += 1
        elif valid_detection != _NO_DETECTION and (
            ignored_gt[i] == 1 or ignored_det[det_index] == 1
        ):
            assigned[det_index] = True
        elif valid_detection != _NO_DETECTION:
            tp += 1
            tp_scores.append(scores[det_index])
            if compute_aos:
                delta.append(float(gt.alpha[i] - det.alpha[det_index]))
            assigned[det_index] = True
    similarity = 0.0
    if compute_fp:
        fp = sum(
            1 for j in range(n_det) if not assigned[j] and ignored_det[j] == 0 and not below[j]
        )
        n_stuff = 0
        if len(clean.dontcare):
            stuff_overlap = box_overlap(det.boxes, clean.dontcare, criterion=0).tolist()
            for c in range(len(clean.dontcare)):
                for j in range(n_det):
                    if assigned[j] or ignored_det[j] != 0 or below[j]:
                        continue
                    if stuff_overlap[j][c] > min_overlap:
                        assigned[j] = True
                        n_stuff += 1
        fp -= n_stuff
        if compute_aos:
            if tp > 0 or fp > 0:
                similarity = float(np.sum((1.0 + np.cos(np.asarray(delta))) / 2.0))
            else:
                similarity = -1.0
    return _FrameStatistics(tp, fp, fn, similarity, tp_scores)


def get_thresholds(scores: Sequence[float], n_gt: int) -> list[float]:
    """The devkit's ``getThresholds``: one TP score per recall step of 1/40 (step 3).

    The recall accumulator is summed in double precision in the devkit's order, so near-ties
    between the left and right recall resolve as they do there.
    """
    v = sorted((float(s) for s in scores), reverse=True)
    thresholds: list[float] = []
    current_recall = 0.0
    for i, score in enumerate(v):
        l_recall = (i + 1) / n_gt
        r_recall = (i + 2) / n_gt if i < len(v) - 1 else l_recall
        if (r_recall - current_recall) < (current_recall - l_recall) and i < len(v) - 1:
            continue
        thresholds.append(score)
        current_recall += 1.0 / (N_SAMPLE_POINTS - 1.0)
    return thresholds


def average_r40(curve: np.ndarray) -> float:
    """``100 * sum_{i=1}^{40} curve[i] / 40`` (recall position 0 left out)."""
    return float(np.sum(curve[1:N_SAMPLE_POINTS]) / (N_SAMPLE_POINTS - 1) * 100.0)


def average_r11(curve: np.ndarray) -> float:
    """``100 * sum_{i=0,4,...,40} curve[i] / 11`` (the python port's ``get_mAP``)."""
    return float(np.sum(curve[0:N_SAMPLE_POINTS:4]) / 11.0 * 100.0)


def metric_overlap(det: FrameObjects, gt: FrameObjects, metric: str) -> np.ndarray:
    """(D, G) overlap of a frame's detections with its ground truth under ``metric``."""
    if metric == "bbox":
        return box_overlap(det.boxes, gt.boxes, criterion=-1)
    if metric not in METRICS:
        raise ValueError(f"metric must be one of {METRICS}, got {metric!r}")
    if det.boxes_3d is None or gt.boxes_3d is None:
        raise ValueError(f"the {metric!r} metric needs boxes_3d on detections and ground truth")
    measure = bev_overlap if metric == "bev" else box3d_overlap
    return measure(det.boxes_3d, gt.boxes_3d, criterion=-1)


def evaluate_detection(
    ground_truth: Sequence[FrameObjects],
    detections: Sequence[FrameObjects],
    difficulty: str,
    class_name: str = "car",
    min_overlap: float = 0.7,
    metric: str = "bbox",
) -> DetectionResult:
    """AP / AOS / OS (percent) of ``class_name`` at ``difficulty`` over paired frames.

    ``ground_truth[k]`` and ``detections[k]`` are the objects of the same frame (all classes;
    detections need scores). The devkit's ``eval_class`` (module docstring) with the overlap
    ``metric`` ("bbox", "bev" or "3d"); AOS only for "bbox".
    """
    if len(ground_truth) != len(detections):
        raise ValueError(
            f"{len(ground_truth)} ground-truth frames but {len(detections)} detection frames"
        )
    compute_aos = metric == "bbox" and not any(np.any(d.alpha == INVALID_ALPHA) for d in detections)
    cleaned, overlaps = [], []
    n_gt = 0
    tp_scores: list[float] = []
    for gt, det in zip(ground_truth, detections, strict=True):
        clean = clean_data(gt, det, difficulty, class_name)
        if metric != "bbox":
            clean = clean._replace(dontcare=np.zeros((0, 4)))
        overlap = metric_overlap(det, gt, metric)
        cleaned.append(clean)
        overlaps.append(overlap)
        n_gt += clean.n_gt
        stats = compute_statistics(
            gt, det, clean, overlap, compute_fp=False, min_overlap=min_overlap
        )
        tp_scores.extend(stats.tp_scores)
    thresholds = get_thresholds(tp_scores, n_gt) if n_gt > 0 else []
    tp = np.zeros(len(thresholds), dtype=np.int64)
    fp = np.zeros(len(thresholds), dtype=np.int64)
    fn = np.zeros(len(thresholds), dtype=np.int64)
    similarity = np.zeros(len(thresholds), dtype=np.float64)
    for gt, det, clean, overlap in zip(ground_truth, detections, cleaned, overlaps, strict=True):
        for t, threshold in enumerate(thresholds):
            stats = compute_statistics(
                gt,
                det,
                clean,
                overlap,
                compute_fp=True,
                compute_aos=compute_aos,
                threshold=threshold,
                min_overlap=min_overlap,
            )
            tp[t] += stats.tp
            fp[t] += stats.fp
            fn[t] += stats.fn
            if stats.similarity != -1:
                similarity[t] += stats.similarity
    precision = np.zeros(N_SAMPLE_POINTS)
    orientation = np.zeros(N_SAMPLE_POINTS)
    with np.errstate(divide="ignore", invalid="ignore"):
        recall = tp / (tp + fn)
        positives = tp + fp
        precision[: len(thresholds)] = np.where(positives > 0, tp / np.maximum(positives, 1), 0.0)
        orientation[: len(thresholds)] = np.where(
            positives > 0, similarity / np.maximum(positives, 1), 0.0
        )
    # filter with max_{i..end}, over the thresholds only (the devkit's loop bound)
    for i in range(len(thresholds)):
        precision[i] = np.max(precision[i:])
        orientation[i] = np.max(orientation[i:])
    ap = average_r40(precision)
    aos = average_r40(orientation) if compute_aos else None
    os_score = None if aos is None or ap <= 0 else 100.0 * aos / ap
    return DetectionResult(
        ap=ap,
        aos=aos,
        os=os_score,
        precision=precision,
        orientation_similarity=orientation if compute_aos else None,
        recall=recall,
        thresholds=np.asarray(thresholds, dtype=np.float64),
        n_gt=n_gt,
        ap_r11=average_r11(precision),
        aos_r11=average_r11(orientation) if compute_aos else None,
    )
