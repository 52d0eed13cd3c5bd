from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.cnn.crops import (
    crop_affine,
    crop_and_resize,
    crop_to_image,
    image_to_crop,
    pixel_range_box,
)


def test_crop_samples_the_box_at_pixel_centres():
    rows, cols = np.mgrid[0:60, 0:80].astype(np.float32)
    image = np.stack([cols, rows, np.zeros_like(cols)], axis=-1)  # value = coordinate
    box = pixel_range_box(10, 20, 42, 36)  # 32 x 16 pixels
    crop = crop_and_resize(image, box, 16)
    # u of crop column c: u0 + (c + 1/2) * 32 / 16, with u0 = 9.5
    np.testing.assert_allclose(crop[0, :, 0], 9.5 + (np.arange(16) + 0.5) * 2, atol=1e-3)
    np.testing.assert_allclose(crop[:, 0, 1], 19.5 + (np.arange(16) + 0.5) * 1, atol=1e-3)
    # Same size as the box: the crop is the pixels themselves.
    same = crop_and_resize(image, pixel_range_box(10, 20, 26, 36), 16)
    np.testing.assert_allclose(same, image[20:36, 10:26], atol=1e-4)


@given(
    st.floats(-50, 500),
    st.floats(-50, 300),
    st.floats(5, 400),
    st.floats(5, 200),
    st.floats(-1, 60),
    st.floats(-1, 60),
)
def test_crop_and_image_coordinates_are_inverse(u0, v0, w, h, x, y):
    box = (u0, v0, u0 + w, v0 + h)
    uv = crop_to_image(np.array([x, y]), box, 56)
    np.testing.assert_allclose(image_to_crop(uv, box, 56), [x, y], atol=1e-6 * (1 + w + h))
    affine = crop_affine(box, 56)
    np.testing.assert_allclose(affine @ np.array([x, y, 1.0]), uv, atol=1e-6 * (1 + w + h))
