from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.detect.detection import Detection, box_iou, box_mask, mask_box
from vehrecon_jax.errors import InputError


def test_validation():
    with pytest.raises(InputError, match="empty"):
        Detection(box=(10, 10, 5, 20))
    with pytest.raises(InputError, match="finite"):
        Detection(box=(0, 0, np.nan, 1))
    with pytest.raises(InputError, match=r"\(H, W\)"):
        Detection(box=(0, 0, 1, 1), mask=np.zeros(3))
    det = Detection(box=(1, 2, 3, 4), mask=np.ones((5, 6), dtype=np.uint8))
    assert det.mask.dtype == bool and det.box == (1.0, 2.0, 3.0, 4.0)
    with pytest.raises(InputError, match="image is"):
        det.mask_or_box((5, 7))


def test_box_mask_and_mask_box_round_trip():
    mask = box_mask((2.0, 1.0, 5.0, 3.0), (6, 8))
    assert mask.sum() == 4 * 3
    assert mask_box(mask) == (2.0, 1.0, 5.0, 3.0)
    assert mask_box(np.zeros((3, 3), bool)) is None
    assert box_mask((-5, -5, 100, 100), (4, 4)).all()  # clipped to the image
    assert Detection(box=(0, 0, 1, 1)).mask_or_box((3, 3)).sum() == 4


@given(st.floats(0, 50), st.floats(0, 50), st.floats(1, 50), st.floats(1, 50), st.floats(-20, 20))
def test_iou_properties(x, y, w, h, shift):
    a = (x, y, x + w, y + h)
    b = (x + shift, y, x + shift + w, y + h)
    assert box_iou(a, a) == pytest.approx(1.0)
    assert box_iou(a, b) == pytest.approx(box_iou(b, a))
    expected = max(0.0, w - abs(shift)) / (w + min(abs(shift), w))
    assert box_iou(a, b) == pytest.approx(expected, abs=1e-9)
