"""The detector on its own (before any fitting): recall, precision, duplicates and 2D AP of its
boxes against the labelled vehicles, by KITTI difficulty.

Per frame the detections are matched one-to-one to the labelled vehicles (``Car``, ``Van``,
``Truck``) by maximum IoU (:func:`~vehrecon_jax.eval.matching.match_by_iou`, the pairing of the
pose tables) at each overlap threshold; then

- **recall** at a difficulty: the fraction of the labelled vehicles of ``recall_types`` (default
  cars, as the pose tables count) within the level (cumulative, :mod:`~vehrecon_jax.eval.
  difficulty`) that have a partner;
- **precision**: the fraction of *all* output detections that have a partner among the labelled
  vehicles of any type and any difficulty (a box on an unlabelled or DontCare object counts as
  false: the pipeline fits a vehicle to it);
- **duplicates**: detections without a partner whose IoU with an already matched labelled
  vehicle reaches the threshold (a second box on one car), as a count and as a percentage of the
  labelled vehicles;
- **AP (R40)**: the devkit's 2D "bbox" AP of class Car (:func:`~vehrecon_jax.eval.detection.
  evaluate_detection`; vans are its neighbouring class, ignored), the detections ranked by their
  scores.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path
from typing import NamedTuple

import numpy as np

from vehrecon_jax.data.kitti import Label
from vehrecon_jax.errors import InputError
from vehrecon_jax.eval.detection import FrameObjects, box_overlap, evaluate_detection
from vehrecon_jax.eval.difficulty import DIFFICULTIES, within_level
from vehrecon_jax.eval.matching import match_by_iou

#: The labelled types a detection may be a true positive on.
VEHICLE_TYPES = ("car", "van", "truck")
#: The overlap thresholds reported (issue 17: 2D IoU 0.5 and 0.7).
DETECTOR_OVERLAPS = (0.5, 0.7)


class DetectorFrame(NamedTuple):
    """One frame's detections and labels.

    Attributes:
      boxes: (D, 4) detection boxes ``x1, y1, x2, y2`` in the left image.
      scores: (D,) detection scores (higher ranks first).
      labels: the frame's ``label_2`` rows.
    """

    boxes: np.ndarray
    scores: np.ndarray
    labels: Sequence[Label]


def frame_counts(frame: DetectorFrame, min_iou: float, recall_types=("car",)) -> dict:
    """Counts of one frame at one threshold: ``detections``, ``true_detections``,
    ``duplicates``, ``vehicles`` (labelled vehicles of any type) and per difficulty
    ``{d: (labelled of recall_types within d, of those matched)}`` under ``"recall"``."""
    boxes = np.asarray(frame.boxes, dtype=np.float64).reshape(-1, 4)
    vehicles = [lab for lab in frame.labels if lab.type.lower() in VEHICLE_TYPES]
    gt = np.array([lab.bbox for lab in vehicles], dtype=np.float64).reshape(-1, 4)
    pairs = match_by_iou(boxes, gt, min_iou)
    partner_of_gt = {g: d for d, g, _ in pairs}
    matched_dets = {d for d, _, _ in pairs}
    duplicates = 0
    if len(boxes) and len(gt):
        iou = box_overlap(boxes, gt, criterion=-1)
        for d in range(len(boxes)):
            if d in matched_dets:
                continue
            if any(iou[d, g] >= min_iou for g in partner_of_gt):
                duplicates += 1
    wanted = {t.lower() for t in recall_types}
    recall = {}
    for level in DIFFICULTIES:
        rows = [
            g
            for g, lab in enumerate(vehicles)
            if lab.type.lower() in wanted
            and within_level(lab.truncated, lab.occluded, lab.bbox, level)
        ]
        recall[level] = (len(rows), sum(1 for g in rows if g in partner_of_gt))
    return {
        "detections": len(boxes),
        "true_detections": len(matched_dets),
        "duplicates": duplicates,
        "vehicles": len(vehicles),
        "recall": recall,
    }


def _percent(part: int, whole: int) -> float | None:
    return 100.0 * part / whole if whole else None


def detector_report(
    frames: Sequence[DetectorFrame],
    overlaps: Sequence[float] = DETECTOR_OVERLAPS,
    recall_types: Sequence[str] = ("car",),
) -> dict:
    """The detector's figures over ``frames``, per overlap threshold (JSON-ready).

    Returns ``{"frames", "detections", "vehicles", "by_overlap": {"0.5": {"recall_percent":
    {d: %}, "recall_n": {d: n}, "precision_percent", "duplicates", "duplicates_percent",
    "ap_r40": {d: %}}, ...}}``.
    """
    ground_truth = [FrameObjects.from_labels(f.labels) for f in frames]
    detections = [FrameObjects.from_boxes(f.boxes, f.scores) for f in frames]
    report = {
        "frames": len(frames),
        "detections": int(sum(d.count for d in detections)),
        "recall_types": [t.lower() for t in recall_types],
        "by_overlap": {},
    }
    for min_iou in overlaps:
        counts = [frame_counts(f, min_iou, recall_types) for f in frames]
        total = {k: sum(c[k] for c in counts) for k in ("detections", "true_detections")}
        total.update(duplicates=sum(c["duplicates"] for c in counts))
        vehicles = sum(c["vehicles"] for c in counts)
        report["vehicles"] = vehicles
        recall_n = {d: sum(c["recall"][d][0] for c in counts) for d in DIFFICULTIES}
        recall_hit = {d: sum(c["recall"][d][1] for c in counts) for d in DIFFICULTIES}
        report["by_overlap"][f"{min_iou:g}"] = {
            "recall_percent": {d: _percent(recall_hit[d], recall_n[d]) for d in DIFFICULTIES},
            "recall_n": recall_n,
            "precision_percent": _percent(total["true_detections"], total["detections"]),
            "duplicates": total["duplicates"],
            "duplicates_percent": _percent(total["duplicates"], vehicles),
            "ap_r40": {
                d: evaluate_detection(ground_truth, detections, d, "Car", min_iou, "bbox").ap
                for d in DIFFICULTIES
            },
        }
    return report


def detector_table(report: dict) -> str:
    """The report as a Markdown table: one row per overlap threshold."""
    from vehrecon_jax.markdown import table

    def fmt(value):
        return "-" if value is None else f"{value:.1f}"

    header = [
        "2D IoU",
        *(f"recall {d} %" for d in DIFFICULTIES),
        "precision %",
        "duplicates (% of vehicles)",
        *(f"AP R40 {d} %" for d in DIFFICULTIES),
    ]
    rows = []
    for overlap, entry in report["by_overlap"].items():
        rows.append(
            [
                overlap,
                *(fmt(entry["recall_percent"][d]) for d in DIFFICULTIES),
                fmt(entry["precision_percent"]),
                f"{entry['duplicates']} ({fmt(entry['duplicates_percent'])})",
                *(fmt(entry["ap_r40"][d]) for d in DIFFICULTIES),
            ]
        )
    return table(header, rows)


def run_detector_frames(
    pred_dir: str | Path, gt_root: str | Path, frames: Sequence[str] | None = None
) -> list[DetectorFrame] | None:
    """The detector's boxes of a ``vehrecon reconstruct`` run, from ``OUT/json/<id>.json``
    (every fitted vehicle's ``detection_box`` and score, and the boxes of the detections that
    were skipped for want of points; not those ``[detect] appearance_verifier`` rejected),
    paired with the labels of ``gt_root``; None when the run has no such files or they predate
    the skipped boxes (runs before 2026-12-21)."""
    from vehrecon_jax.data.kitti import read_labels
    from vehrecon_jax.eval.kitti_results import resolve_label_root

    json_dir = Path(pred_dir) / "json"
    if not json_dir.is_dir():
        return None
    label_dir = resolve_label_root(gt_root) / "label_2"
    ids = sorted(p.stem for p in label_dir.glob("*.txt")) if frames is None else list(frames)
    out = []
    for frame_id in ids:
        path = json_dir / f"{frame_id}.json"
        labels = read_labels(label_dir / f"{frame_id}.txt")
        if not path.is_file():
            out.append(DetectorFrame(np.zeros((0, 4)), np.zeros(0), labels))
            continue
        try:
            document = json.loads(path.read_text(encoding="utf-8"))
            boxes = [v["detection_box"] for v in document.get("vehicles", [])]
            scores = [v["detection_score"] for v in document.get("vehicles", [])]
            for skipped in document.get("skipped_detections", []):
                if "box" not in skipped:
                    return None
                if skipped.get("rejected", False):  # the appearance verifier's: not output
                    continue
                boxes.append(skipped["box"])
                scores.append(skipped["score"])
        except (UnicodeDecodeError, ValueError) as exc:
            raise InputError(path, f"not a frame JSON of `vehrecon reconstruct`: {exc}") from None
        except (KeyError, TypeError, AttributeError) as exc:
            problem = f"not the frame JSON layout of this version ({type(exc).__name__}: {exc})"
            raise InputError(path, problem) from None
        out.append(
            DetectorFrame(
                np.array(boxes, dtype=np.float64).reshape(-1, 4),
                np.array(scores, dtype=np.float64),
                labels,
            )
        )
    return out
