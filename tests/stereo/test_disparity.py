"""Matchers on exact synthetic shifts and on the real KITTI 2015 frame 000046 / Middlebury."""

from __future__ import annotations

import sys

import numpy as np
import pytest

from vehrecon_jax.config import StereoConfig
from vehrecon_jax.data.kitti import read_disparity_png, read_stereo_pair
from vehrecon_jax.errors import InputError
from vehrecon_jax.stereo.disparity import compute_disparity, elas_available
from vehrecon_jax.stereo.disparity_metrics import d1_error

MATCHERS = [
    "sgbm",
    pytest.param(
        "elas",
        marks=pytest.mark.skipif(not elas_available(), reason="pyelas not installed (make elas)"),
    ),
]


def textured_pair(shape=(120, 320), seed=0):
    """Left image of smoothed noise; right = left shifted by 12 px (background) and 28 px in a
    foreground square: exact integer disparities."""
    rng = np.random.default_rng(seed)
    big = rng.integers(0, 256, size=(shape[0], shape[1] + 64)).astype(np.float64)
    kernel = np.array([1.0, 2.0, 1.0]) / 4
    big = np.apply_along_axis(lambda r: np.convolve(r, kernel, "same"), 1, big)
    left = big[:, 40 : 40 + shape[1]].copy()
    right = big[:, 40 + 12 : 40 + 12 + shape[1]].copy()  # right(u) = left(u + 12)
    truth = np.full(shape, 12.0)
    truth[40:80, 150:210] = 28.0
    foreground = rng.integers(0, 256, size=(40, 60)).astype(np.float64)
    left[40:80, 150:210] = foreground
    right[40:80, 150 - 28 : 210 - 28] = foreground  # occludes the background it covers
    return left.astype(np.uint8), right.astype(np.uint8), truth


@pytest.mark.parametrize("matcher", MATCHERS)
def test_recovers_exact_shifts(matcher):
    left, right, truth = textured_pair()
    config = StereoConfig(num_disparities=48, matcher=matcher)
    disparity = compute_disparity(left, right, config)
    assert disparity.dtype == np.float32 and disparity.shape == truth.shape
    interior = np.zeros_like(truth, dtype=bool)
    interior[10:-10, 60:-10] = True
    valid = np.isfinite(disparity) & interior
    assert valid.sum() > 0.7 * interior.sum()
    error = np.abs(disparity - truth)[valid]
    assert np.median(error) < 0.25  # sub-pixel output, integer truth
    assert np.mean(error > 1.0) < 0.05
    fg = valid[45:75, 160:200]
    assert np.median(np.abs(disparity[45:75, 160:200][fg] - 28.0)) < 0.5


def test_invalid_pixels_are_nan_not_zero():
    left, right, _ = textured_pair()
    disparity = compute_disparity(left, right, StereoConfig(num_disparities=48))
    assert np.isnan(disparity[:, :40]).all()  # SGBM cannot match the left border
    assert not (disparity == 0).any()


def test_bad_input_gives_clear_errors(monkeypatch):
    left, right, _ = textured_pair()
    with pytest.raises(InputError, match="differs from the left"):
        compute_disparity(left, right[:, :-1])
    with pytest.raises(InputError, match="too narrow"):
        compute_disparity(left[:, :100], right[:, :100], StereoConfig(num_disparities=128))
    with pytest.raises(InputError, match="8-bit"):
        compute_disparity(left.astype(np.float32), right.astype(np.float32))
    monkeypatch.setitem(sys.modules, "elas", None)  # import elas -> ImportError
    with pytest.raises(InputError, match="pyelas"):
        compute_disparity(left, right, StereoConfig(num_disparities=48), matcher="elas")


@pytest.mark.shared
def test_kitti_000046_beats_raw_sgbm(kitti_data):
    """Bound: D1-all < 3.3 %, the devkit-interpolated score of raw OpenCV SGBM-3WAY (128
    disparities, block 5) on this frame quoted in issue 4; measured 2.74 % (docs/benchmarks.md).
    Density > 85 % guards against winning by invalidating pixels."""
    root = kitti_data / "stereo2015_000046"
    left, right = read_stereo_pair(root / "image_2/000046_10.png", root / "image_3/000046_10.png")
    score = d1_error(
        compute_disparity(left, right), read_disparity_png(root / "disp_occ_0/000046_10.png")
    )
    assert score.d1_all < 3.3
    assert score.density > 85.0


@pytest.mark.skipif(not elas_available(), reason="pyelas not installed (make elas)")
@pytest.mark.shared
def test_kitti_000046_elas(kitti_data):
    """Bound: ELAS below the 5.6 % of Engelmann et al.'s precomputed map; measured 5.10 %."""
    root = kitti_data / "stereo2015_000046"
    left, right = read_stereo_pair(root / "image_2/000046_10.png", root / "image_3/000046_10.png")
    truth = read_disparity_png(root / "disp_occ_0/000046_10.png")
    score = d1_error(compute_disparity(left, right, matcher="elas"), truth)
    assert score.d1_all < 5.6


def test_middlebury_motorcycle():
    """Bound: D1-all < 10 %, about the published average of SGBM-class methods on KITTI 2015 (a
    harder, outdoor set); measured 8.6 % with 64 disparities (the truth is below 60 px)."""
    skimage_data = pytest.importorskip("skimage.data")
    try:
        left, right, truth = skimage_data.stereo_motorcycle()
    except Exception as exc:  # the pair ships with scikit-image; a broken install is a skip
        pytest.skip(f"skimage.data.stereo_motorcycle unavailable: {exc}")
    truth = np.where(np.isfinite(truth), truth, 0.0)
    score = d1_error(compute_disparity(left, right, StereoConfig(num_disparities=64)), truth)
    assert score.d1_all < 10.0
    assert score.density > 80.0
