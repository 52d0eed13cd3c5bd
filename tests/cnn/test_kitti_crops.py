"""KITTI label crops: viewpoint from alpha, type sets, and the partial-label losses."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from tests.cnn.tiny import TINY, random_batch
from vehrecon_jax.cnn.kitti_crops import kitti_crops, type_set_mask, with_full_targets
from vehrecon_jax.cnn.model import MultiBranchCNN, init_variables
from vehrecon_jax.cnn.train import losses
from vehrecon_jax.config import CNNConfig
from vehrecon_jax.data.kitti import Label, write_image, write_labels
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.geometry.label_pose import state_to_label_pose, viewpoint_from_alpha
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth_numpy

TYPES = ("compact", "sedan", "SUV", "estate", "sports", "truck", "van")


@settings(max_examples=60, deadline=None)
@given(st.floats(3, 60), st.floats(-30, 30), st.floats(-np.pi, np.pi, exclude_max=True))
def test_viewpoint_from_alpha_is_the_states_viewpoint(x, y, theta):
    """Oracle: the exact state -> label conversion of a level camera at camera 0's place (KITTI
    measures alpha from camera 0; here the rig offset is zero so the identity is exact)."""
    frame = GroundFrame.level(1.65)
    rig = StereoRig(721.5, 721.5, 609.6, 172.9, 0.54, offset=np.zeros(3))
    _, _, alpha = state_to_label_pose(frame, rig, np.array([x, y]), theta)
    expected = float(viewpoint_azimuth_numpy(np.array([x, y]), theta))
    got = float(viewpoint_from_alpha(alpha))
    assert abs((got - expected + np.pi) % (2 * np.pi) - np.pi) < 1e-9


def test_viewpoint_from_alpha_hand_cases():
    # a car ahead seen from behind (alpha = -pi/2): vartheta = pi; head-on (alpha = pi/2): 0
    assert viewpoint_from_alpha(-np.pi / 2) == pytest.approx(np.pi)
    assert viewpoint_from_alpha(np.pi / 2) == pytest.approx(0.0)
    assert viewpoint_from_alpha(0.0) == pytest.approx(1.5 * np.pi)  # its right side


def test_type_sets_of_the_kitti_classes():
    np.testing.assert_array_equal(type_set_mask("Car", TYPES), [1, 1, 1, 1, 1, 0, 0])
    np.testing.assert_array_equal(type_set_mask("Van", TYPES), [0, 0, 0, 0, 0, 0, 1])
    np.testing.assert_array_equal(type_set_mask("Truck", TYPES), [0, 0, 0, 0, 0, 1, 0])
    with pytest.raises(InputError, match="Truck"):
        type_set_mask("Truck", ("compact", "sedan"))


def _label(kind, bbox, alpha=0.3, occluded=0, truncated=0.0):
    return Label(kind, truncated, occluded, alpha, bbox, (1.5, 1.7, 4.2), (1.0, 1.6, 15.0), 0.1)


def test_kitti_crops_of_a_labelled_root(tmp_path):
    training = tmp_path / "training"
    for name in ("image_2", "label_2"):
        (training / name).mkdir(parents=True)
    image = np.zeros((100, 200, 3), np.uint8)
    image[20:60, 40:120] = 200
    write_image(training / "image_2" / "000000.png", image)
    write_image(training / "image_2" / "000001.png", image)  # no label file: skipped
    write_labels(
        training / "label_2" / "000000.txt",
        [
            _label("Car", (40.0, 20.0, 119.0, 59.0), alpha=-np.pi / 2),
            _label("Van", (10.0, 10.0, 50.0, 60.0)),
            _label("Pedestrian", (0.0, 0.0, 20.0, 50.0)),
            _label("Car", (0.0, 0.0, 30.0, 5.0)),  # 6 px high: too small
            _label("Truck", (60.0, 10.0, 150.0, 90.0), occluded=3),  # unknown occlusion
        ],
    )
    data = kitti_crops(tmp_path, TYPES, 16, progress=False)
    assert len(data["images"]) == 2
    # the first crop is exactly the bright rectangle: its box is the label's pixel extent
    assert data["images"][0].min() == 200 and data["images"].dtype == np.uint8
    np.testing.assert_allclose(data["viewpoint"][0], np.pi, atol=1e-2)  # alpha has 2 decimals
    np.testing.assert_array_equal(data["type_mask"][1], [0, 0, 0, 0, 0, 0, 1])
    assert data["type"][1] == 6 and np.all(data["heatmap_weight"] == 0)
    assert not data["keypoint_visible"].any()


def test_kitti_crops_need_labels(tmp_path):
    (tmp_path / "image_2").mkdir()
    write_image(tmp_path / "image_2" / "000000.png", np.zeros((50, 50, 3), np.uint8))
    with pytest.raises(InputError, match="label_2"):
        kitti_crops(tmp_path, TYPES, 16, progress=False)


@pytest.fixture(scope="module")
def outputs():
    variables = init_variables(TINY, jax.random.key(0), 32)
    batch = random_batch(6, seed=4)
    model = MultiBranchCNN(TINY)
    images = jnp.asarray(batch["images"], jnp.float32) / 255
    out = model.apply(variables, images, train=False)
    float_batch = {k: jnp.asarray(v) for k, v in batch.items() if k != "box_wh"}
    float_batch["wireframe"] = float_batch["wireframe"].astype(jnp.float32) / 255
    return out, float_batch


def test_one_type_sets_and_unit_weights_give_the_plain_losses(outputs):
    out, batch = outputs
    cfg = CNNConfig()
    plain = losses(out, batch, TINY, cfg)
    full = with_full_targets({k: np.asarray(v) for k, v in batch.items()}, TINY.n_types)
    full = {k: jnp.asarray(v) for k, v in full.items()}
    masked = losses(out, full, TINY, cfg)
    for key in ("loss", "heatmap", "viewpoint", "type"):
        np.testing.assert_allclose(float(masked[key]), float(plain[key]), rtol=2e-6)


def test_type_set_loss_is_minus_log_of_the_sets_probability(outputs):
    """Hand-computed from the type probabilities; a zero heatmap weight drops the crop."""
    out, batch = outputs
    cfg = CNNConfig()
    mask = np.zeros((6, TINY.n_types), bool)
    mask[:, :5] = True  # "Car"
    mask[2] = False
    mask[2, 6] = True  # "Van"
    weight = np.array([1, 0, 1, 0, 0, 1], np.float32)
    partial = dict(batch, type_mask=jnp.asarray(mask), heatmap_weight=jnp.asarray(weight))
    got = losses(out, partial, TINY, cfg)
    logits = np.asarray(out.type_logits, np.float64)
    probs = np.exp(logits - logits.max(1, keepdims=True))
    probs /= probs.sum(1, keepdims=True)
    expected_type = np.mean(-np.log(np.sum(probs * mask, axis=1)))
    np.testing.assert_allclose(float(got["type"]), expected_type, rtol=1e-5)
    kept = {k: v[weight > 0] for k, v in batch.items()}
    kept_out = jax.tree_util.tree_map(lambda x: x[weight > 0], out)
    np.testing.assert_allclose(
        float(got["heatmap"]), float(losses(kept_out, kept, TINY, cfg)["heatmap"]), rtol=1e-5
    )
