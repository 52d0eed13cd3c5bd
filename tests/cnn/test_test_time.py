from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.cnn.tiny import SIZE, tiny_predictor
from vehrecon_jax.cnn.crops import crop_and_resize
from vehrecon_jax.cnn.test_time import (
    TestTimeAugmentation,
    average_distributions,
    edge_offsets,
    jittered_boxes,
    mirror_viewpoint,
)
from vehrecon_jax.config import CNNConfig, Config
from vehrecon_jax.pipeline.cache import load_cnn


@pytest.fixture(scope="module")
def predictor(tmp_path_factory):
    return tiny_predictor(tmp_path_factory.mktemp("weights"), seed=3)


def test_mirror_maps_the_left_side_onto_the_right_side():
    # 64 bins of 5.625 deg: bin 16 holds 90-95.6 deg (the left side, geometry.viewpoint), its
    # mirror image -90..-95.6 deg = 264.4-270 deg is bin 47; bin 0 (0-5.6) -> bin 63 (354-360).
    probs = np.zeros(64)
    probs[16], probs[0] = 0.75, 0.25
    mirrored = mirror_viewpoint(probs)
    assert mirrored[47] == 0.75 and mirrored[63] == 0.25 and mirrored.sum() == 1.0
    centres = (np.arange(64) + 0.5) * 360 / 64
    np.testing.assert_allclose(centres[47], 360 - centres[16])


def test_average_by_hand():
    aug = TestTimeAugmentation(boxes=2, mirror=True)
    vp = np.array([[[1.0, 0, 0, 0], [0, 1.0, 0, 0], [1.0, 0, 0, 0], [0.5, 0.5, 0, 0]]])
    ty = np.array([[[1.0, 0], [0, 1.0], [1.0, 0], [1.0, 0]]])
    avg_vp, avg_ty = average_distributions(vp, ty, aug)
    # the mirror images are read reversed: [1,0,0,0] -> [0,0,0,1], [.5,.5,0,0] -> [0,0,.5,.5]
    np.testing.assert_allclose(avg_vp, [[0.25, 0.25, 0.125, 0.375]])
    np.testing.assert_allclose(avg_ty, [[0.75, 0.25]])
    with pytest.raises(ValueError, match="4 crops per detection"):
        average_distributions(vp[:, :3], ty[:, :3], aug)


def test_offsets_fixed_and_own_box_first():
    np.testing.assert_array_equal(edge_offsets(1), np.zeros((1, 4)))
    np.testing.assert_array_equal(edge_offsets(16), edge_offsets(16))
    np.testing.assert_array_equal(edge_offsets(8), edge_offsets(16)[:8])
    assert np.all(edge_offsets(16)[1:] != 0)
    box = np.array([10.0, 20.0, 50.0, 40.0])
    np.testing.assert_array_equal(jittered_boxes(box, 5, 0.0), np.tile(box, (5, 1)))


@settings(max_examples=50, deadline=None)
@given(
    x0=st.floats(-50, 500),
    y0=st.floats(-50, 300),
    w=st.floats(1, 400),
    h=st.floats(1, 200),
    n=st.integers(1, 24),
    jitter=st.floats(0, 2),
)
def test_jittered_boxes_stay_boxes(x0, y0, w, h, n, jitter):
    box = np.array([x0, y0, x0 + w, y0 + h])
    out = jittered_boxes(box, n, jitter)
    assert out.shape == (n, 4) and out.dtype == np.float64
    np.testing.assert_array_equal(out[0], box)
    assert np.all(out[:, 2] - out[:, 0] >= 0.25 * w * (1 - 1e-9))
    assert np.all(out[:, 3] - out[:, 1] >= 0.25 * h * (1 - 1e-9))
    if jitter < 0.25:  # no box of the fixed draws (|o2 - o0| < 2.7) shrinks: the edges move freely
        expected = box + edge_offsets(n) * jitter * np.array([w, h, w, h])
        np.testing.assert_allclose(out, expected, rtol=1e-9, atol=1e-9)


def test_invalid_augmentation():
    with pytest.raises(ValueError, match="integer >= 1"):
        TestTimeAugmentation(boxes=0)
    with pytest.raises(ValueError, match="jitter"):
        TestTimeAugmentation(jitter=float("nan"))
    with pytest.raises(ValueError, match="test_time_boxes"):
        CNNConfig(test_time_boxes=0)
    with pytest.raises(ValueError, match="test_time_jitter"):
        CNNConfig(test_time_jitter=-0.1)


def _frame():
    rng = np.random.default_rng(1)
    left = rng.integers(0, 256, (120, 300, 3), dtype=np.uint8)
    right = rng.integers(0, 256, (120, 300, 3), dtype=np.uint8)
    boxes_l = np.array([[10.5, 20.0, 90.0, 70.0], [150.0, 30.0, 290.0, 110.0]])
    return left, right, boxes_l, boxes_l - np.array([8.0, 0, 8.0, 0])


def test_predictor_averages_the_crops_it_names(predictor):
    left, right, boxes_l, boxes_r = _frame()
    plain = predictor.predict(left, right, boxes_l, boxes_r, heatmap_size=16)
    aug = TestTimeAugmentation(boxes=3, jitter=0.1, mirror=True)
    tta = predictor.with_test_time(aug).predict(left, right, boxes_l, boxes_r, heatmap_size=16)
    assert predictor.test_time == TestTimeAugmentation()  # the original is untouched
    for i, box in enumerate(boxes_l):
        # the oracle: every crop cut and mirrored here, each run on its own
        crops = [
            crop_and_resize(left.astype(np.float32), b, SIZE) / 255
            for b in jittered_boxes(box, 3, 0.1)
        ]
        vps, tys = [], []
        for crop, flip in [(c, False) for c in crops] + [(c[:, ::-1], True) for c in crops]:
            _, vp, ty = predictor.run_crops(crop[None])
            vps.append(vp[0][::-1] if flip else vp[0])
            tys.append(ty[0])
        np.testing.assert_allclose(tta[i].viewpoint_probs, np.mean(vps, 0), atol=2e-6)
        np.testing.assert_allclose(tta[i].type_probs, np.mean(tys, 0), atol=2e-6)
        assert tta[i].viewpoint_mode == pytest.approx(
            (np.argmax(np.mean(vps, 0)) + 0.5) * 2 * np.pi / len(vps[0])
        )
        # the heatmaps stay those of the own boxes
        np.testing.assert_allclose(tta[i].keypoint_heatmaps, plain[i].keypoint_heatmaps, atol=1e-6)
        np.testing.assert_allclose(
            tta[i].wireframe_heatmaps, plain[i].wireframe_heatmaps, atol=1e-6
        )


def test_one_box_without_mirror_is_the_plain_network(predictor):
    left, right, boxes_l, boxes_r = _frame()
    plain = predictor.predict(left, right, boxes_l, boxes_r)
    same = predictor.with_test_time(TestTimeAugmentation(1, 0.3, False))
    for a, b in zip(plain, same.predict(left, right, boxes_l, boxes_r), strict=True):
        np.testing.assert_array_equal(a.viewpoint_probs, b.viewpoint_probs)
        np.testing.assert_array_equal(a.type_probs, b.type_probs)


def test_type_order_and_test_time_compose(predictor):
    aug = TestTimeAugmentation(2, 0.1, True)
    both = predictor.with_type_order(tuple("gfe")).with_test_time(aug)
    other_way = predictor.with_test_time(aug).with_type_order(tuple("gfe"))
    for p in (both, other_way):
        assert p.type_names == tuple("gfe") and p.test_time == aug
    left, right, boxes_l, boxes_r = _frame()
    a = both.predict(left, right, boxes_l, boxes_r)
    b = other_way.predict(left, right, boxes_l, boxes_r)
    for x, y in zip(a, b, strict=True):
        assert x.type_probs.shape == (3,)
        np.testing.assert_allclose(x.type_probs, y.type_probs, atol=1e-6)
        np.testing.assert_allclose(x.viewpoint_probs, y.viewpoint_probs, atol=1e-6)


def test_config_reaches_the_predictor(tmp_path):
    tiny_predictor(tmp_path)
    config = Config(
        cnn=CNNConfig(
            weights=str(tmp_path), test_time_boxes=5, test_time_jitter=0.2, test_time_mirror=True
        )
    )
    assert load_cnn(config).test_time == TestTimeAugmentation(5, 0.2, True)
