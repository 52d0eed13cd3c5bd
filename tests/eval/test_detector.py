"""The detector's own figures, by hand: recall by difficulty, precision over all detections,
duplicates, and the devkit's AP on a perfect and on an empty detector."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehrecon_jax.data.kitti import Label
from vehrecon_jax.eval.detector import DetectorFrame, detector_report, detector_table, frame_counts


def _label(box, kind="Car", occluded=0, truncated=0.0):
    return Label(
        type=kind,
        truncated=truncated,
        occluded=occluded,
        alpha=0.0,
        bbox=tuple(map(float, box)),
        dimensions=(1.5, 1.8, 4.0),
        location=(0.0, 1.6, 20.0),
        rotation_y=0.0,
    )


EASY = _label((100, 100, 200, 160))  # 60 px high, visible: easy
HARD = _label((400, 100, 440, 130), occluded=2)  # 30 px, largely occluded: hard only
VAN = _label((600, 100, 700, 170), kind="Van")
LABELS = [EASY, HARD, VAN]


def test_counts_by_hand():
    boxes = np.array(
        [
            [100, 100, 200, 160],  # on EASY
            [102, 101, 198, 161],  # a second box on EASY: a duplicate
            [600, 100, 700, 170],  # on the van: a true detection, not counted for car recall
            [900, 100, 950, 150],  # on nothing
        ],
        dtype=float,
    )
    counts = frame_counts(DetectorFrame(boxes, np.ones(4), LABELS), 0.5)
    assert counts["detections"] == 4 and counts["true_detections"] == 2
    assert counts["duplicates"] == 1 and counts["vehicles"] == 3
    # cars within the level, and of those found: easy 1/1, moderate 1/1, hard 2 (HARD missed)
    assert counts["recall"] == {"easy": (1, 1), "moderate": (1, 1), "hard": (2, 1)}


def test_report_percentages_and_table():
    boxes = np.array([[100, 100, 200, 160], [102, 101, 198, 161], [900, 100, 950, 150]], float)
    report = detector_report([DetectorFrame(boxes, np.array([0.9, 0.5, 0.8]), LABELS)])
    entry = report["by_overlap"]["0.5"]
    assert entry["recall_percent"] == {"easy": 100.0, "moderate": 100.0, "hard": 50.0}
    assert entry["precision_percent"] == pytest.approx(100 / 3)
    assert entry["duplicates"] == 1 and entry["duplicates_percent"] == pytest.approx(100 / 3)
    assert "| 0.5 | 100.0 | 100.0 | 50.0 | 33.3 | 1 (33.3) |" in detector_table(report)


def test_perfect_and_empty_detectors():
    # R40 needs 40 objects before each true positive fills a recall position
    perfect = DetectorFrame(np.array([EASY.bbox]), np.array([1.0]), [EASY])
    report = detector_report([perfect] * 40)
    assert detector_report([perfect])["by_overlap"]["0.7"]["ap_r40"]["easy"] == 0.0
    assert report["by_overlap"]["0.7"]["ap_r40"]["easy"] >= 97.5  # the devkit port, 40 objects
    assert report["by_overlap"]["0.7"]["precision_percent"] == 100.0
    empty = detector_report([DetectorFrame(np.zeros((0, 4)), np.zeros(0), [EASY])])
    assert empty["by_overlap"]["0.5"]["recall_percent"]["easy"] == 0.0
    assert empty["by_overlap"]["0.5"]["precision_percent"] is None
    assert empty["by_overlap"]["0.5"]["ap_r40"]["easy"] == 0.0


def _run_json(folder, frame_id, vehicle_boxes, skipped_boxes, with_skipped_boxes=True):
    document = {
        "vehicles": [{"detection_box": list(b), "detection_score": 0.9} for b in vehicle_boxes],
        "skipped_detections": [
            {
                "index": k,
                "reason": "no points",
                **({"box": list(b), "score": 0.2} if with_skipped_boxes else {}),
            }
            for k, b in enumerate(skipped_boxes)
        ],
    }
    (folder / "json").mkdir(parents=True, exist_ok=True)
    (folder / "json" / f"{frame_id}.json").write_text(json.dumps(document))


def test_a_runs_detector_boxes_are_read_back(tmp_path):
    from vehrecon_jax.data.kitti import write_labels
    from vehrecon_jax.eval.detector import run_detector_frames

    gt = tmp_path / "gt"
    (gt / "label_2").mkdir(parents=True)
    write_labels(gt / "label_2" / "000000.txt", [EASY, HARD])
    write_labels(gt / "label_2" / "000001.txt", [EASY])
    pred = tmp_path / "pred"
    assert run_detector_frames(pred, gt) is None  # no json/ folder
    _run_json(pred, "000000", [EASY.bbox], [HARD.bbox])  # 000001 has no json: all missed
    frames = run_detector_frames(pred, gt)
    assert [len(f.boxes) for f in frames] == [2, 0]
    np.testing.assert_allclose(frames[0].scores, [0.9, 0.2])
    report = detector_report(frames)
    assert report["by_overlap"]["0.5"]["recall_percent"]["hard"] == pytest.approx(200 / 3)
    _run_json(pred, "000000", [EASY.bbox], [HARD.bbox], with_skipped_boxes=False)
    assert run_detector_frames(pred, gt) is None  # an older run: skipped boxes unknown


def test_detections_the_appearance_verifier_rejected_are_not_detector_output(tmp_path):
    from vehrecon_jax.data.kitti import write_labels
    from vehrecon_jax.eval.detector import run_detector_frames

    gt = tmp_path / "gt"
    (gt / "label_2").mkdir(parents=True)
    write_labels(gt / "label_2" / "000000.txt", [EASY, HARD])
    pred = tmp_path / "pred"
    _run_json(pred, "000000", [EASY.bbox], [HARD.bbox, (0.0, 0.0, 30.0, 30.0)])
    path = pred / "json" / "000000.json"
    document = json.loads(path.read_text())
    document["skipped_detections"][1]["rejected"] = True  # a wall the verifier dropped
    path.write_text(json.dumps(document))
    (frame,) = run_detector_frames(pred, gt)
    np.testing.assert_allclose(frame.boxes, [EASY.bbox, HARD.bbox])


def test_a_broken_frame_json_is_named(tmp_path):
    from vehrecon_jax.data.kitti import write_labels
    from vehrecon_jax.errors import InputError
    from vehrecon_jax.eval.detector import run_detector_frames

    gt = tmp_path / "gt"
    (gt / "label_2").mkdir(parents=True)
    write_labels(gt / "label_2" / "000000.txt", [EASY])
    pred = tmp_path / "pred"
    _run_json(pred, "000000", [EASY.bbox], [])
    path = pred / "json" / "000000.json"
    path.write_text("{not json")
    with pytest.raises(InputError, match=r"000000\.json.*not a frame JSON"):
        run_detector_frames(pred, gt)
    path.write_text(json.dumps({"vehicles": [{"detection_score": 0.9}], "skipped_detections": []}))
    with pytest.raises(InputError, match=r"000000\.json.*layout.*detection_box"):
        run_detector_frames(pred, gt)
