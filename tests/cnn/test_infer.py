from __future__ import annotations

import numpy as np
import pytest

from tests.cnn.tiny import SIZE, tiny_predictor
from vehrecon_jax.cnn.crops import crop_to_image
from vehrecon_jax.cnn.infer import CNNPredictor
from vehrecon_jax.energy.observation import make_observation
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.geometry.ground import GroundFrame


@pytest.fixture(scope="module")
def predictor(tmp_path_factory):
    return tiny_predictor(tmp_path_factory.mktemp("weights"))


def test_predictions_for_a_frame(predictor):
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (120, 300, 3), dtype=np.uint8)
    right = rng.integers(0, 256, (120, 300, 3), dtype=np.uint8)
    boxes_l = np.array([[10.5, 20.0, 90.0, 70.0], [150.0, 30.0, 290.0, 110.0], [0, 0, 40, 40]])
    boxes_r = boxes_l - np.array([8.0, 0, 8.0, 0])
    preds = predictor.predict(left, right, boxes_l, boxes_r, heatmap_size=16)
    assert len(preds) == 3 and predictor.type_names == tuple("abcdefg")
    for i, p in enumerate(preds):
        assert p.keypoint_heatmaps.shape == (2, 36, 16, 16)
        assert p.wireframe_heatmaps.shape == (2, 4, 16, 16)
        assert p.keypoint_heatmaps.min() >= 0 and p.keypoint_heatmaps.max() <= 1
        np.testing.assert_allclose(p.viewpoint_probs.sum(), 1.0, atol=1e-5)
        np.testing.assert_allclose(p.type_probs.sum(), 1.0, atol=1e-5)
        assert 0 <= p.viewpoint_mode < 2 * np.pi
        np.testing.assert_array_equal(p.heatmap_boxes, np.stack([boxes_l[i], boxes_r[i]]))
        # Heatmap pixel (0, 0) and (15, 15) map to the first/last sample centres of the box.
        corner = p.crop_to_image[0] @ np.array([15.0, 15.0, 1.0])
        np.testing.assert_allclose(corner, crop_to_image([15, 15], boxes_l[i], 16))
    # Batching does not change a detection's result.
    alone = predictor.predict(left, right, boxes_l[1:2], boxes_r[1:2], heatmap_size=16)[0]
    np.testing.assert_allclose(alone.keypoint_heatmaps, preds[1].keypoint_heatmaps, atol=1e-5)
    np.testing.assert_allclose(alone.type_probs, preds[1].type_probs, atol=1e-5)
    # A heatmap size that does not divide the crop size (area interpolation).
    odd = predictor.predict(left, right, boxes_l[:1], boxes_r[:1], heatmap_size=12)[0]
    assert odd.keypoint_heatmaps.shape == (2, 36, 12, 12)
    assert 0 <= odd.keypoint_heatmaps.min() and odd.keypoint_heatmaps.max() <= 1
    # The outputs are the CNN part of an Observation.
    p = preds[0]
    rig = StereoRig(721.5, 721.5, 150.0, 60.0, 0.54, np.zeros(3))
    obs = make_observation(
        points=np.zeros((0, 3)),
        point_sigma=np.zeros(0),
        ground=GroundFrame.level(1.65),
        camera_height=1.65,
        rig=rig,
        box_left=boxes_l[0],
        box_right=boxes_r[0],
        keypoint_heatmaps=p.keypoint_heatmaps,
        wireframe_heatmaps=p.wireframe_heatmaps,
        heatmap_boxes=p.heatmap_boxes,
        viewpoint_probs=p.viewpoint_probs,
        viewpoint_mode=p.viewpoint_mode,
        type_probs=p.type_probs,
    )
    assert obs.keypoint_heatmaps.shape == (2, 36, 16, 16)


def test_resample_matrix_block_means_and_rows():
    from vehrecon_jax.cnn.infer import resample_matrix

    np.testing.assert_allclose(resample_matrix(8, 4), np.kron(np.eye(4), [[0.5, 0.5]]))
    for source, target in ((96, 56), (56, 96), (10, 3)):
        m = resample_matrix(source, target)
        np.testing.assert_allclose(m.sum(axis=1), 1.0)
        # A linear ramp of pixel centres maps to the target pixel centres.
        ramp = (np.arange(source) + 0.5) / source
        expected = (np.arange(target) + 0.5) / target
        inner = slice(1, -1) if target > source else slice(None)
        # (area averages of a sampled ramp are exact to within a fraction of a source pixel)
        np.testing.assert_allclose((m @ ramp)[inner], expected[inner], atol=0.25 / source)


def test_bad_inputs_raise_input_error(predictor):
    image = np.zeros((50, 50, 3), np.uint8)
    assert predictor.predict(image, image, np.zeros((0, 4)), np.zeros((0, 4))) == []
    with pytest.raises(InputError, match="empty"):
        predictor.predict(image, image, [[10, 10, 5, 20]], [[10, 10, 5, 20]])
    with pytest.raises(InputError, match="one right box"):
        predictor.predict(image, image, [[0, 0, 10, 10]], np.zeros((0, 4)))
    with pytest.raises(InputError, match="does not exist"):
        CNNPredictor.from_weights("/nonexistent/weights")


def test_shipped_narrow_weights_load_and_see_a_rendered_car():
    from pathlib import Path

    from vehrecon_jax.cnn.training_data import RenderSettings, render_sample, template_vehicles
    from vehrecon_jax.shape import load_shape_model

    folder = Path(__file__).resolve().parents[2] / "vehrecon_jax" / "assets" / "cnn_narrow"
    predictor = CNNPredictor.from_weights(folder)
    assert predictor.type_names == load_shape_model().type_names
    points, types, _ = template_vehicles(1)  # held-out template set
    sample = render_sample(
        points[3],
        int(types[3]),
        np.random.default_rng(1),
        RenderSettings(crop_size=predictor.input_size),
        viewpoint=np.pi / 2,
    )
    heat, vp, ty = predictor.run_crops(sample.image[None].astype(np.float32) / 255)
    assert heat.shape == (1, predictor.input_size, predictor.input_size, 40)
    np.testing.assert_allclose(vp.sum(), 1.0, atol=1e-5)
    np.testing.assert_allclose(ty.sum(), 1.0, atol=1e-5)
    # A left-side view of a held-out vehicle: most of the viewpoint mass within 45 deg of 90 deg
    # (0.97 when measured; a front view of the same car was mistaken for a back view).
    centres = (np.arange(vp.shape[-1]) + 0.5) * 2 * np.pi / vp.shape[-1]
    near = np.abs((centres - np.pi / 2 + np.pi) % (2 * np.pi) - np.pi) <= np.pi / 4
    assert vp[0][near].sum() > 0.5


def test_type_order_matches_the_shape_models_types_by_name(predictor):
    """The network's distribution over a, b, ..., g re-expressed over other names: hand-computed
    from the raw probabilities (known names keep their share, unknown ones get 0)."""
    rng = np.random.default_rng(3)
    crops = rng.uniform(size=(3, SIZE, SIZE, 3)).astype(np.float32)
    _, _, raw = predictor.run_crops(crops)
    mapped = predictor.with_type_order(("g", "x", "a", "c"))
    assert mapped.type_names == ("g", "x", "a", "c")
    assert predictor.type_names == tuple("abcdefg")  # the original is unchanged
    _, _, types = mapped.run_crops(crops)
    known = raw[:, [6, 0, 2]]
    expected = np.stack([known[:, 0], np.zeros(3), known[:, 1], known[:, 2]], axis=1) / known.sum(
        axis=1, keepdims=True
    )
    np.testing.assert_allclose(types, expected, rtol=1e-5, atol=1e-7)
    np.testing.assert_allclose(types.sum(axis=1), 1.0, atol=1e-6)
    assert predictor.with_type_order(tuple("abcdefg")) is predictor


def test_type_order_without_a_shared_name_is_an_error(predictor):
    with pytest.raises(InputError, match="share none"):
        predictor.with_type_order(("compact", "sedan"))


def test_many_crops_run_in_chunks_with_the_same_results(predictor):
    from vehrecon_jax.cnn.infer import CROP_BATCH

    crops = np.random.default_rng(5).uniform(0, 1, (CROP_BATCH + 6, SIZE, SIZE, 3))
    heat, vp, ty = predictor.run_crops(crops.astype(np.float32))
    assert heat.shape[0] == vp.shape[0] == ty.shape[0] == CROP_BATCH + 6
    for i in (0, CROP_BATCH - 1, CROP_BATCH, CROP_BATCH + 5):
        h1, v1, t1 = predictor.run_crops(crops[i : i + 1].astype(np.float32))
        np.testing.assert_allclose(vp[i], v1[0], atol=1e-5)
        np.testing.assert_allclose(ty[i], t1[0], atol=1e-5)
        np.testing.assert_allclose(heat[i], h1[0], atol=1e-5)


def test_shipped_weights_read_the_partly_hidden_cars_from_behind_with_test_time_crops(kitti_data):
    """Issue 16's real frame: two parked cars of ``stereo_rcnn_demo`` seen from behind, partly
    hidden, on the stereo detector's boxes (the pipeline's left and right boxes, as printed by
    it): the teal car at 33 m and the dark car in front of it (a 23 px wide sliver). On the box
    alone the network puts most of its viewpoint mass elsewhere (the teal car's answer flips
    with a third of a pixel of its bottom edge: 212 -> 212.29 px); the default test-time crops
    put it in the back half (vartheta within 90 deg of pi) with the mode near pi."""
    from vehrecon_jax.cnn.test_time import TestTimeAugmentation
    from vehrecon_jax.config import CNNConfig
    from vehrecon_jax.data.kitti import KittiDataset

    frame = KittiDataset(kitti_data / "stereo_rcnn_demo").frame("000000")
    left, right = frame.load_stereo()
    boxes_l = np.array([[646.0, 177.0, 689.0, 212.28824], [667.0, 190.0, 690.0, 227.93076]])
    boxes_r = np.array([[634.8125, 177.0, 677.75, 212.28824], [652.25, 190.0, 672.375, 227.93076]])
    shipped = CNNPredictor.from_weights(CNNConfig().weights_path)
    tta = shipped.with_test_time(TestTimeAugmentation.of_config(CNNConfig()))
    bins = shipped.arch.viewpoint_levels[-1]
    centres = (np.arange(bins) + 0.5) * 2 * np.pi / bins
    back = np.abs(centres - np.pi) < np.pi / 2
    for own, averaged in zip(
        shipped.predict(left, right, boxes_l, boxes_r),
        tta.predict(left, right, boxes_l, boxes_r),
        strict=True,
    ):
        assert abs(own.viewpoint_mode - np.pi) > np.radians(45)  # the premise: the box alone
        assert averaged.viewpoint_probs[back].sum() > 0.55
        assert abs(averaged.viewpoint_mode - np.pi) < np.radians(20)
