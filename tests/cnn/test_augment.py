from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from tests.cnn.tiny import random_batch
from vehrecon_jax.cnn.augment import (
    SIDE_FLIP,
    appearance_mirror,
    augment_batch,
    flip_batch,
    gamma_batch,
    occlude_batch,
)
from vehrecon_jax.cnn.targets import keypoint_heatmaps
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth
from vehrecon_jax.shape import topology as topo
from vehrecon_jax.shape.templates import template_keypoints

MIRROR_A = appearance_mirror(topo.APPEARANCE, topo.MIRROR)


def _float(batch):
    out = {k: jnp.asarray(v) for k, v in batch.items() if k != "box_wh"}
    out["images"] = out["images"].astype(jnp.float32) / 255
    out["wireframe"] = out["wireframe"].astype(jnp.float32) / 255
    return out


def test_appearance_mirror_swaps_left_and_right_names():
    names = topo.APPEARANCE_NAMES
    assert np.array_equal(MIRROR_A[MIRROR_A], np.arange(len(names)))
    for c, m in enumerate(MIRROR_A):
        if names[c].endswith(".left"):
            assert names[m] == names[c][: -len("left")] + "right"
    assert list(SIDE_FLIP[SIDE_FLIP]) == [0, 1, 2, 3]


def test_appearance_mirror_rejects_asymmetric_sets():
    left_only = np.array([topo.keypoint_index("wheel.front.left")])
    with pytest.raises(ValueError, match="mirror"):
        appearance_mirror(left_only, topo.MIRROR)


@given(st.integers(0, 1000))
def test_flip_twice_is_identity(seed):
    batch = _float(random_batch(4, seed))
    do_flip = jnp.asarray(np.random.default_rng(seed).uniform(size=4) < 0.5)
    twice = flip_batch(flip_batch(batch, do_flip, MIRROR_A), do_flip, MIRROR_A)
    for key in batch:
        np.testing.assert_allclose(np.asarray(twice[key]), np.asarray(batch[key]), atol=1e-5)
    once = flip_batch(batch, jnp.ones(4, bool), MIRROR_A)
    assert not np.allclose(np.asarray(once["images"]), np.asarray(batch["images"]))


def test_flip_commutes_with_heatmap_targets():
    batch = _float(random_batch(3, 7))
    flipped = flip_batch(batch, jnp.ones(3, bool), MIRROR_A)
    maps = keypoint_heatmaps(batch["keypoints"], batch["keypoint_visible"], 32, 1.5)
    maps_of_flipped = keypoint_heatmaps(flipped["keypoints"], flipped["keypoint_visible"], 32, 1.5)
    np.testing.assert_allclose(maps_of_flipped, maps[:, :, ::-1][..., MIRROR_A], atol=1e-5)


def _project(points_c):
    return points_c[:, :2] / points_c[:, 2:3]  # normalised image coordinates (x right, y down)


def test_flip_labels_match_the_mirrored_vehicle():
    """A mirrored crop shows the mirror-image car: keypoints renamed left<->right, viewpoint -v."""
    points_v = template_keypoints(4.5, 1.8, 1.45, "sedan")
    frame = GroundFrame.level(1.65)
    t = np.array([12.0, 0.0])  # on the optical axis: the image mirror is x_C -> -x_C
    theta = 0.7
    uv = _project(np.asarray(vehicle_to_camera(frame, t, theta, points_v)))
    # The physical mirror image under y_G -> -y_G: heading -theta, points mirrored in V.
    mirrored_v = topo.mirror_points(points_v)
    uv_m = _project(np.asarray(vehicle_to_camera(frame, t, -theta, mirrored_v)))
    np.testing.assert_allclose(uv_m[:, 0], -uv[topo.MIRROR, 0], atol=1e-6)
    np.testing.assert_allclose(uv_m[:, 1], uv[topo.MIRROR, 1], atol=1e-6)

    # Box of the mirrored view is the mirrored box; normalise both to it.
    lo, hi = uv.min(0), uv.max(0)
    kp = (uv[topo.APPEARANCE] - lo) / (hi - lo)
    lo_m = np.array([-hi[0], lo[1]])
    hi_m = np.array([-lo[0], hi[1]])
    kp_m = (uv_m[topo.APPEARANCE] - lo_m) / (hi_m - lo_m)
    vartheta = float(viewpoint_azimuth(jnp.asarray(t), theta))
    batch = {
        "images": jnp.zeros((1, 16, 16, 3)),
        "wireframe": jnp.zeros((1, 16, 16, 4)),
        "keypoints": jnp.asarray(kp[None], jnp.float32),
        "keypoint_visible": jnp.ones((1, 36), bool),
        "viewpoint": jnp.asarray([vartheta], jnp.float32),
        "type": jnp.zeros(1, jnp.int32),
    }
    flipped = flip_batch(batch, jnp.ones(1, bool), MIRROR_A)
    np.testing.assert_allclose(np.asarray(flipped["keypoints"][0]), kp_m, atol=1e-5)
    expected = float(viewpoint_azimuth(jnp.asarray(t), -theta))
    np.testing.assert_allclose(float(flipped["viewpoint"][0]), expected, atol=1e-5)


def test_flip_swaps_left_and_right_wireframe_maps():
    batch = _float(random_batch(1, 3))
    flipped = flip_batch(batch, jnp.ones(1, bool), MIRROR_A)
    w, f = np.asarray(batch["wireframe"][0]), np.asarray(flipped["wireframe"][0])
    np.testing.assert_allclose(f[:, :, 2], w[:, ::-1, 3])
    np.testing.assert_allclose(f[:, :, 3], w[:, ::-1, 2])
    np.testing.assert_allclose(f[:, :, 0], w[:, ::-1, 0])


def test_occlusion_removes_targets_in_the_strip():
    batch = _float(random_batch(2, 5))
    fraction = jnp.asarray([0.2, 0.0])
    out = occlude_batch(batch, fraction, jnp.asarray([True, True]), jnp.asarray([[1.0, 0, 0]] * 2))
    cols = int(0.2 * 32)
    assert np.all(np.asarray(out["images"][0, :, :cols]) == np.array([1.0, 0, 0]))
    assert np.all(np.asarray(out["wireframe"][0, :, :cols]) == 0)
    np.testing.assert_array_equal(
        out["images"][0, :, cols + 1 :], batch["images"][0, :, cols + 1 :]
    )
    hidden = np.asarray(batch["keypoints"][0, :, 0]) < 0.2
    assert not np.any(np.asarray(out["keypoint_visible"][0])[hidden])
    np.testing.assert_array_equal(
        np.asarray(out["keypoint_visible"][0])[~hidden],
        np.asarray(batch["keypoint_visible"][0])[~hidden],
    )
    for key in ("images", "wireframe", "keypoint_visible"):  # fraction 0: unchanged
        np.testing.assert_array_equal(out[key][1], batch[key][1])


def test_gamma_and_full_augmentation_ranges():
    batch = _float(random_batch(4, 9))
    same = gamma_batch(batch, jnp.ones(4))
    np.testing.assert_allclose(same["images"], batch["images"], atol=1e-6)
    out = augment_batch(batch, jax.random.key(0), jnp.asarray(MIRROR_A))
    assert out["images"].shape == batch["images"].shape
    assert float(out["images"].min()) >= 0 and float(out["images"].max()) <= 1
    assert np.all((np.asarray(out["viewpoint"]) >= 0) & (np.asarray(out["viewpoint"]) < 2 * np.pi))
    np.testing.assert_array_equal(out["type"], batch["type"])  # types survive the flip
