"""experiments/learn_box_correction.py: its IoU report corrects the boxes as the pipeline does
(the fit itself needs rendered scenes and is run by hand; data_cards/detector_box_correction.md)."""

from __future__ import annotations

import numpy as np

from tests.experiments.scripts import load_script
from vehrecon_jax.detect.box_correction import BoxCorrection, correct_box


def _pairs(detection, label, shape):
    return {
        "detection": np.asarray([detection], np.float64),
        "label": np.asarray([label], np.float64),
        "depth": np.asarray([20.0]),
        "fx": np.asarray([700.0]),
        "label_depth": np.asarray([20.0]),
        "shape": np.asarray([shape]),
    }


def test_a_box_on_the_border_keeps_that_edge_in_the_report_as_in_the_pipeline():
    script = load_script("learn_box_correction")
    correction = BoxCorrection((10.0,), ((5.0, 0.0, -5.0, 0.0),))
    # a car cut off by the right border of a 100 x 200 image: the pipeline keeps x2 = 199
    detection, label = (139.0, 20.0, 199.0, 60.0), (144.0, 20.0, 199.0, 60.0)
    pairs = _pairs(detection, label, (100, 200))
    corrected = correct_box(detection, 20.0, correction, (100, 200))
    assert corrected == label
    report = script.iou_report(pairs, correction)
    assert report["median_iou"] == 1.0  # x2 was not moved off the border
    assert report["by_distance"][0]["median_offset_px"] == {
        "x1": 0.0,
        "y1": 0.0,
        "x2": 0.0,
        "y2": 0.0,
    }
    before = script.iou_report(pairs)
    assert before["median_iou"] == 55.0 / 60.0
