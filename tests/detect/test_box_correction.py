"""The stereo detector's learned box correction: the fitted table, the interpolation, clipping,
the file, and the shipped table against the default detector's rules."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.config import SHIPPED_BOX_CORRECTION, DetectConfig, box_correction_path
from vehrecon_jax.detect.box_correction import (
    BoxCorrection,
    correct_box,
    correct_detections,
    fit_box_correction,
    read_box_correction,
    write_box_correction,
)
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
from vehrecon_jax.errors import InputError
from vehrecon_jax.pipeline.stages import correct_boxes

TABLE = BoxCorrection((10.0, 30.0), ((4.0, -1.0, -2.0, -10.0), (2.0, -1.0, -1.0, -2.0)))
DEPTH = CLUSTER_FEATURES.index("median_depth_m")


def test_offsets_interpolate_between_knots_and_hold_beyond_them():
    np.testing.assert_allclose(TABLE.offsets(10.0), [4, -1, -2, -10])
    np.testing.assert_allclose(TABLE.offsets(20.0), [3, -1, -1.5, -6])  # half way, by hand
    np.testing.assert_allclose(TABLE.offsets(3.0), [4, -1, -2, -10])
    np.testing.assert_allclose(TABLE.offsets(80.0), [2, -1, -1, -2])


def test_correct_box_moves_each_edge_and_clips_to_the_image():
    assert correct_box((100, 50, 200, 120), 10.0, TABLE, (375, 1242)) == (104, 49, 198, 110)
    # an edge on the image's border stays (a truncated vehicle), the others move
    assert correct_box((0, 0, 30, 40), 10.0, TABLE, (375, 1242)) == (0, 0, 28, 30)
    assert correct_box((900, 150, 1241, 374), 10.0, TABLE, (375, 1242)) == (904, 149, 1241, 374)
    # an edge within a pixel of the border counts as on it; one just beyond moves
    assert correct_box((100, 0.5, 150, 40), 10.0, TABLE, (375, 1242))[1] == 0.5
    assert correct_box((100, 2.0, 150, 40), 10.0, TABLE, (375, 1242))[1] == 1.0
    # a move past the border is clipped to it, on every side
    outward = BoxCorrection((10.0,), ((-5.0, -5.0, 5.0, 5.0),))
    assert correct_box((2, 2, 1238, 370), 10.0, outward, (375, 1242)) == (0, 0, 1241, 374)
    # a box the correction would empty is kept as it was
    tiny = (100.0, 50.0, 104.0, 60.0)
    assert correct_box(tiny, 10.0, TABLE, (375, 1242)) == tiny


@settings(max_examples=30, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(2, 6))
def test_the_fit_recovers_offsets_that_depend_on_depth_only_through_the_bins(seed, n_bins):
    """Offsets constant within each bin (and noise-free) are recovered exactly, the knots at
    the bins' median depths."""
    rng = np.random.default_rng(seed)
    n = 12 * n_bins
    depths = np.sort(rng.uniform(5.0, 45.0, n))
    bin_of = np.arange(n) // 12
    truth = rng.normal(0.0, 3.0, (n_bins, 4))
    boxes = rng.uniform(0, 400, (n, 2))
    detection = np.concatenate([boxes, boxes + rng.uniform(20, 100, (n, 2))], axis=1)
    label = detection + truth[bin_of]
    correction = fit_box_correction(detection, label, depths, n_bins=n_bins)
    np.testing.assert_allclose(correction.offsets_px, truth, atol=1e-9)
    expected_knots = [np.median(depths[bin_of == b]) for b in range(n_bins)]
    np.testing.assert_allclose(correction.depth_knots_m, expected_knots)


def test_the_fit_takes_medians_so_a_few_mismatched_pairs_do_not_move_it():
    rng = np.random.default_rng(0)
    detection = np.tile([100.0, 50.0, 180.0, 110.0], (60, 1))
    label = detection + [3.0, -1.0, -2.0, -5.0]
    label[:5] += rng.normal(0, 40.0, (5, 4))  # occluded or mismatched pairs
    correction = fit_box_correction(detection, label, rng.uniform(10, 30, 60), n_bins=1)
    np.testing.assert_allclose(correction.offsets_px, [[3.0, -1.0, -2.0, -5.0]])


def test_too_few_pairs_or_mismatched_arrays_are_refused():
    with pytest.raises(ValueError, match="at least 50"):
        fit_box_correction(np.zeros((49, 4)), np.zeros((49, 4)), np.ones(49))
    with pytest.raises(ValueError, match="differ in number"):
        fit_box_correction(np.zeros((60, 4)), np.zeros((59, 4)), np.ones(60))


def test_file_round_trip_and_bad_files_are_named(tmp_path):
    path = tmp_path / "box.json"
    write_box_correction(path, BoxCorrection(TABLE.depth_knots_m, TABLE.offsets_px, {"a": 1}))
    back = read_box_correction(path)
    assert back == BoxCorrection(TABLE.depth_knots_m, TABLE.offsets_px, {"a": 1})
    with pytest.raises(InputError, match="not found") as missing:
        read_box_correction(tmp_path / "nope.json")
    assert "nope.json" in str(missing.value)
    document = json.loads(path.read_text())
    document["depth_knots_m"] = [30.0, 10.0]
    path.write_text(json.dumps(document))
    with pytest.raises(InputError, match="increase"):
        read_box_correction(path)
    path.write_text(json.dumps({"format": "something else"}))
    with pytest.raises(InputError, match="not a vehrecon-box-correction"):
        read_box_correction(path)


def _stereo_detection(box, depth):
    features = [0.0] * len(CLUSTER_FEATURES)
    features[DEPTH] = depth
    return Detection(box=box, score=0.9, source="stereo", features=tuple(features))


def test_only_stereo_detections_are_corrected_each_at_its_own_depth():
    near = _stereo_detection((100, 50, 200, 120), 10.0)
    far = _stereo_detection((600, 170, 650, 200), 30.0)
    from_file = Detection(box=(300, 60, 400, 130), source="file.json")
    out = correct_detections([near, far, from_file], TABLE, (375, 1242), DEPTH)
    assert out[0].box == (104, 49, 198, 110)
    assert out[1].box == (602, 169, 649, 198)
    assert out[2] is from_file
    assert out[0].score == near.score and out[0].features == near.features


def test_the_stage_applies_the_configured_table_and_nothing_when_off(tmp_path):
    path = tmp_path / "box.json"
    write_box_correction(path, TABLE)
    detection = _stereo_detection((100, 50, 200, 120), 10.0)
    assert correct_boxes([detection], (375, 1242), DetectConfig()) == [detection]
    corrected = correct_boxes([detection], (375, 1242), DetectConfig(box_correction=str(path)))
    assert corrected[0].box == (104, 49, 198, 110)


def test_box_correction_path():
    assert box_correction_path(DetectConfig()) is None
    assert box_correction_path(DetectConfig(box_correction="none")) is None
    assert box_correction_path(DetectConfig(box_correction=" shipped ")) == SHIPPED_BOX_CORRECTION


def test_the_shipped_table_was_learned_on_learning_scenes_with_the_default_rules():
    import dataclasses

    correction = read_box_correction(SHIPPED_BOX_CORRECTION)
    provenance = correction.provenance
    rules = {k: v for k, v in provenance["detect"].items() if k != "box_correction"}
    default = dataclasses.asdict(DetectConfig())
    default.pop("box_correction")
    assert {k: (list(v) if isinstance(v, tuple) else v) for k, v in default.items()} == rules
    assert "learn" in provenance["root"] and "bench" not in provenance["root"]
    assert provenance["pairs"] >= 300
    # the measured bias: the left edge too far left, the bottom too low, most for near cars
    table = np.asarray(correction.offsets_px)
    assert np.all(table[:, 0] > 0) and np.all(table[:, 3] < 0)
    assert table[0, 3] < table[-1, 3]
