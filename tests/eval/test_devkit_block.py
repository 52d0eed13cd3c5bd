"""The devkit's detection block: bbox / bev / 3d AP at R11 and R40, its printout, its warnings."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.eval.detection import FrameObjects, average_r11, evaluate_detection
from vehrecon_jax.eval.devkit_block import devkit_evaluation, devkit_text, few_objects_warnings

BOX_2D = [100.0, 100.0, 200.0, 180.0]  # 80 px high, easy by height


def frame(box3d, score=0.0):
    return FrameObjects(
        types=("Car",),
        boxes=np.array([BOX_2D]),
        alpha=np.zeros(1),
        truncation=np.zeros(1),
        occlusion=np.zeros(1, int),
        scores=np.array([score]),
        boxes_3d=np.array([box3d], dtype=np.float64),
    )


CAR = [0.0, 1.6, 15.0, 1.5, 1.8, 4.2, 0.0]  # x, y, z, h, w, l, ry: length along x


def sets(n=80, n_shifted=40, shift=(0.0, 0.0, 1.0)):
    """n cars, one per frame, each detected with its exact 2D box; the last n_shifted
    detections (the lowest scores) moved by ``shift`` in 3D."""
    gts, dets = [], []
    for i in range(n):
        box = list(CAR)
        if i >= n - n_shifted:
            box[0] += shift[0]
            box[1] += shift[1]
            box[2] += shift[2]
        gts.append(frame(CAR))
        dets.append(frame(box, score=1.0 - i / n))
    return gts, dets


def test_shift_along_z_halves_bev_and_3d_but_not_bbox():
    """A 1 m shift across the car (w 1.8): footprint IoU 4.2*0.8 / (2*4.2*1.8 - 4.2*0.8) =
    0.29 < 0.5, so the 40 shifted detections are false positives in bev and 3d and true ones in
    bbox. The 40 exact ones have the top scores: precision 1 up to recall 0.5, i.e. recall
    positions 0..20 of 0..40: R40 = 100 * 20/40 = 50, R11 = 100 * 6/11 (positions 0, 4, .., 20);
    bbox: precision 1 everywhere, R40 = 100, R11 = 100."""
    gts, dets = sets()
    for metric in ("bev", "3d"):
        result = evaluate_detection(gts, dets, "easy", min_overlap=0.5, metric=metric)
        assert result.ap == pytest.approx(50.0)
        assert result.ap_r11 == pytest.approx(600 / 11)
    bbox = evaluate_detection(gts, dets, "easy", metric="bbox")
    assert bbox.ap == pytest.approx(100.0) and bbox.ap_r11 == pytest.approx(100.0)


def test_height_shift_keeps_bev_and_drops_3d():
    """1.2 m down (y): footprints identical (bev 100), heights share 0.3 of 1.5 m: 3D IoU
    0.3 / 2.7 = 0.11 < 0.5 for the shifted half."""
    gts, dets = sets(shift=(0.0, 1.2, 0.0))
    assert evaluate_detection(gts, dets, "easy", min_overlap=0.7, metric="bev").ap == pytest.approx(
        100.0
    )
    assert evaluate_detection(gts, dets, "easy", min_overlap=0.5, metric="3d").ap == pytest.approx(
        50.0
    )


def test_r11_takes_every_fourth_position_including_zero():
    curve = np.zeros(41)
    curve[0] = 1.0
    assert average_r11(curve) == pytest.approx(100 / 11)
    curve[1:4] = 1.0  # positions 1..3 are not sampled by R11
    assert average_r11(curve) == pytest.approx(100 / 11)


def test_block_and_printout_follow_the_devkit_layout():
    gts, dets = sets()
    evaluation = devkit_evaluation(gts, dets)
    text = devkit_text(evaluation).splitlines()
    assert text[0] == "Car AP@0.70, 0.70, 0.70:"
    assert text[1].startswith("bbox AP:100.0000, ")
    assert text[2].startswith("bev  AP:") and text[3].startswith("3d   AP:")
    assert text[4].startswith("aos  AP:100.00, ")
    assert text[5] == "Car AP_R40@0.70, 0.70, 0.70:"
    assert "Car AP@0.70, 0.50, 0.50:" in text and "Car AP_R40@0.70, 0.50, 0.50:" in text
    assert len(text) == 20
    loose = evaluation["blocks"][1]
    assert loose["min_overlap"] == {"bbox": 0.7, "bev": 0.5, "3d": 0.5}
    assert loose["R40"]["bev"]["easy"] == pytest.approx(50.0)
    # the bev figure of line 3 of the loose R40 block is that number, to four decimals
    index = text.index("Car AP_R40@0.70, 0.50, 0.50:")
    assert text[index + 2] == "bev  AP:50.0000, 50.0000, 50.0000"


def test_few_objects_warn():
    gts, dets = sets(n=10, n_shifted=0)
    evaluation = devkit_evaluation(gts, dets)
    warnings = few_objects_warnings(evaluation)
    assert len(warnings) == 3 and "10 reference Car" in warnings[0]
    assert not few_objects_warnings(devkit_evaluation(*sets()))
    one = devkit_evaluation(*sets(n=1, n_shifted=0))
    assert "AP is 0 by construction" in few_objects_warnings(one)[0]
