"""experiments/cnn_box_convention.py: the keypoint-extent boxes it crops the CNN at."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.experiments.scripts import load_script


@pytest.fixture(scope="module")
def script():
    return load_script("cnn_box_convention")


def _root(tmp_path, vehicles):
    training = tmp_path / "training"
    (training / "calib").mkdir(parents=True)
    (training / "vehicles").mkdir()
    p2 = "100 0 50 0 0 100 40 0 0 0 1 0"
    p3 = "100 0 50 -50 0 100 40 0 0 0 1 0"  # baseline 0.5 m: u shifts by 50 / Z
    (training / "calib" / "000000.txt").write_text(f"P2: {p2}\nP3: {p3}\n")
    (training / "vehicles" / "000000.json").write_text(json.dumps({"vehicles": vehicles}))
    return tmp_path


def test_boxes_of_the_projected_keypoints_in_both_images(script, tmp_path):
    keypoints = [[-1.0, -0.5, 10.0], [1.0, 0.5, 10.0], [0.0, 0.0, 10.0]]
    vehicles = [
        {"bbox_visible": [30.0, 30.0, 70.0, 50.0], "label_row": 0, "keypoints_cam0": keypoints},
        {"bbox_visible": None, "label_row": None, "keypoints_cam0": keypoints},  # not labelled
    ]
    label_boxes, boxes = script.keypoint_boxes(_root(tmp_path, vehicles))
    np.testing.assert_allclose(label_boxes, [[30.0, 30.0, 70.0, 50.0]])
    left, right = boxes[0]
    np.testing.assert_allclose(left, [40.0, 35.0, 60.0, 45.0])  # u = 100 x / z + 50
    np.testing.assert_allclose(right, [35.0, 35.0, 55.0, 45.0])  # minus f b / z = 5 px


def test_a_root_without_labelled_vehicles_is_refused(script, tmp_path):
    with pytest.raises(SystemExit, match="no labelled vehicles"):
        script.keypoint_boxes(_root(tmp_path, []))
