"""Dense disparity of a rectified pair, left image as reference (paper, "Overview").

One interface, two matchers:

- ``"sgbm"`` (default): OpenCV's semi-global block matching (Hirschmueller 2008), mode
  ``MODE_SGBM_3WAY``. It returns fixed-point disparities with 4 fractional bits (1/16 px
  sub-pixel, from a parabola through the matching costs). Left-right consistency is OpenCV's
  ``disp12MaxDiff`` check: the disparity of each right pixel is taken as the minimum-cost match
  along its column of the cost volume and a left pixel whose right partner disagrees by more
  than ``left_right_max_diff`` is invalid. Speckles (connected regions smaller than
  ``speckle_window_size`` whose disparities vary by at most ``speckle_range``) are removed.
- ``"elas"``: Geiger et al.'s ELAS, the matcher the paper uses, through the optional ``pyelas``
  package (GPLv3, ``pip install .[elas]``, which needs numpy's headers on ``CPATH``: the
  Makefile's ``elas`` target sets it). It runs libelas' robotics preset (its defaults): its own
  left-right check (``lr_threshold`` 2 px), sub-pixel disparities from its planar support
  interpolation, small-gap filling; ``left_right_max_diff`` is not used.

The result is ``float32`` in pixels with **NaN where invalid** (no match, failed consistency,
or the ``num_disparities`` columns at the left border that SGBM cannot match). Writing it in the
KITTI format (:func:`vehrecon_jax.data.kitti.write_disparity_png`) maps NaN to 0.
"""

from __future__ import annotations

import cv2
import numpy as np

from vehrecon_jax.config import StereoConfig
from vehrecon_jax.errors import InputError

DEFAULT_STEREO = StereoConfig()  # frozen, so a shared default is safe

_SGBM_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "sgbm_3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


def elas_available() -> bool:
    """Whether the optional ``pyelas`` extra is installed."""
    try:
        import elas  # noqa: F401
    except ImportError:
        return False
    return True


def _to_gray(image: np.ndarray, name: str) -> np.ndarray:
    image = np.asarray(image)
    if image.ndim == 3 and image.shape[2] == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    elif image.ndim == 3 and image.shape[2] == 1:
        image = image[..., 0]
    if image.ndim != 2:
        raise InputError(name, f"expected an (H, W) or (H, W, 3) image, got shape {image.shape}")
    if image.dtype != np.uint8:
        raise InputError(name, f"expected an 8-bit image, got {image.dtype}")
    return np.ascontiguousarray(image)


def compute_disparity(
    left: np.ndarray,
    right: np.ndarray,
    config: StereoConfig = DEFAULT_STEREO,
    matcher: str | None = None,
) -> np.ndarray:
    """Disparity of the left image: ``u_right = u_left - d``.

    Args:
      left, right: rectified (H, W, 3) RGB or (H, W) grey uint8 images of one size.
      config: matcher parameters (:class:`~vehrecon_jax.config.StereoConfig`).
      matcher: overrides ``config.matcher`` (``"sgbm"`` or ``"elas"``).
    Returns:
      (H, W) float32 disparity in pixels, NaN where invalid.
    Raises:
      InputError: images of different sizes, wrong type, too narrow for the disparity range, or
        ``"elas"`` without ``pyelas`` installed.
    """
    gray_left, gray_right = _to_gray(left, "left image"), _to_gray(right, "right image")
    if gray_left.shape != gray_right.shape:
        raise InputError(
            "right image",
            f"size {gray_right.shape[::-1]} differs from the left {gray_left.shape[::-1]}",
        )
    matcher = config.matcher if matcher is None else matcher
    if gray_left.shape[1] <= config.num_disparities + config.block_size:
        raise InputError(
            "left image",
            f"{gray_left.shape[1]} px wide, too narrow for "
            f"num_disparities={config.num_disparities}",
        )
    if matcher == "sgbm":
        return _sgbm(gray_left, gray_right, config)
    if matcher == "elas":
        return _elas(gray_left, gray_right, config)
    raise InputError("matcher", f"unknown matcher {matcher!r} (sgbm | elas)")


def _sgbm(gray_left: np.ndarray, gray_right: np.ndarray, config: StereoConfig) -> np.ndarray:
    area = config.block_size**2  # one channel: P = factor * channels * block_size^2
    max_diff = int(round(config.left_right_max_diff)) if config.left_right_max_diff >= 0 else -1
    sgbm = cv2.StereoSGBM.create(
        minDisparity=config.min_disparity,
        numDisparities=config.num_disparities,
        blockSize=config.block_size,
        P1=config.p1_factor * area,
        P2=config.p2_factor * area,
        disp12MaxDiff=max_diff,
        preFilterCap=config.pre_filter_cap,
        uniquenessRatio=config.uniqueness_ratio,
        speckleWindowSize=config.speckle_window_size,
        speckleRange=config.speckle_range,
        mode=_SGBM_MODES[config.mode],
    )
    fixed = sgbm.compute(gray_left, gray_right)  # int16, disparity * 16; invalid = (min_d - 1) * 16
    disparity = fixed.astype(np.float32) / float(cv2.StereoMatcher_DISP_SCALE)
    invalid = (fixed < config.min_disparity * 16) | (disparity <= 0)
    disparity[invalid] = np.nan
    return disparity


def _elas(gray_left: np.ndarray, gray_right: np.ndarray, config: StereoConfig) -> np.ndarray:
    try:
        import elas
    except ImportError:
        raise InputError(
            "matcher",
            "ELAS needs the optional pyelas package: run `make elas` "
            "(CPATH=<numpy include> pip install '.[elas]')",
        ) from None
    matcher = elas.Elas()
    matcher.set_preset(elas.PRESET_ROBOTICS)  # libelas' default: no full-image gap filling
    matcher.disp_min = max(0, config.min_disparity)
    matcher.disp_max = config.min_disparity + config.num_disparities - 1
    disparity, _ = matcher.process(gray_left, gray_right)
    disparity = np.array(disparity, dtype=np.float32)
    disparity[~(disparity > 0)] = np.nan  # ELAS marks invalid with -10
    return disparity
