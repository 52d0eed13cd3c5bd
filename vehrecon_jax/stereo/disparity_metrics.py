"""Disparity accuracy as the KITTI 2015 stereo benchmark measures it (Menze & Geiger 2015).

- D1: the share of ground-truth pixels whose disparity error exceeds **both** 3 px and 5 % of the
  true disparity.
- Density: the share of ground-truth pixels where the estimate is valid.
- The official devkit scores *every* ground-truth pixel: it first fills the estimate's invalid
  pixels row by row (``interpolateBackground`` in the devkit's ``io_disp.h``): a gap between two
  valid pixels takes the smaller (farther) of the two disparities, and the gap before the first
  / after the last valid pixel of a row takes that pixel's value. :func:`d1_error` reports D1 on
  the valid pixels only (``d1_valid``) and after that filling (``d1_all``, the benchmark's
  "D1-all"; ``d1_valid`` is the devkit's "est" figure), so both figures can be compared with
  published ones.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.errors import InputError


class DisparityScore(NamedTuple):
    d1_all: float  # percent of ground-truth pixels, after background interpolation
    d1_valid: float  # percent of the pixels valid in both estimate and ground truth
    density: float  # percent of ground-truth pixels where the estimate is valid
    mean_abs_error_px: float  # on pixels valid in both


def _valid(disparity: np.ndarray) -> np.ndarray:
    return np.isfinite(disparity) & (disparity > 0)


def interpolate_background(disparity: np.ndarray) -> np.ndarray:
    """The devkit's row-wise filling of invalid pixels (NaN or <= 0); rows without any valid
    pixel stay invalid (NaN)."""
    disparity = np.asarray(disparity, dtype=np.float64)
    valid = _valid(disparity)
    height, width = disparity.shape
    columns = np.arange(width)
    filled = np.full(disparity.shape, np.nan)
    for row in range(height):
        valid_columns = np.flatnonzero(valid[row])
        if valid_columns.size == 0:
            continue
        values = disparity[row, valid_columns]
        following = np.searchsorted(valid_columns, columns)  # first valid column >= u
        before = values[np.clip(following - 1, 0, valid_columns.size - 1)]
        after = values[np.clip(following, 0, valid_columns.size - 1)]
        filled[row] = np.minimum(before, after)  # both ends clip to the outermost valid value
        filled[row, valid_columns] = values
    return filled


def d1_error(estimate: np.ndarray, ground_truth: np.ndarray) -> DisparityScore:
    """D1 and density of ``estimate`` against ``ground_truth`` (both (H, W) pixels; invalid =
    NaN or <= 0).

    Raises:
      InputError: shapes differ or the ground truth has no valid pixel.
    """
    estimate = np.asarray(estimate, dtype=np.float64)
    ground_truth = np.asarray(ground_truth, dtype=np.float64)
    if estimate.shape != ground_truth.shape:
        raise InputError(
            "disparity", f"shape {estimate.shape} differs from ground truth {ground_truth.shape}"
        )
    truth = _valid(ground_truth)
    if not truth.any():
        raise InputError("ground truth", "has no valid pixel")
    valid = _valid(estimate) & truth

    def bad(values: np.ndarray) -> np.ndarray:
        error = np.abs(values - ground_truth)
        return (error > 3.0) & (error > 0.05 * ground_truth)

    filled = interpolate_background(estimate)
    filled_bad = bad(np.where(np.isfinite(filled), filled, 0.0))  # unfillable rows count as bad
    n_truth = truth.sum()
    mae = float(np.abs(estimate - ground_truth)[valid].mean()) if valid.any() else float("nan")
    return DisparityScore(
        d1_all=100.0 * float(filled_bad[truth].sum()) / n_truth,
        d1_valid=100.0 * float(bad(estimate)[valid].mean()) if valid.any() else float("nan"),
        density=100.0 * float(valid.sum()) / n_truth,
        mean_abs_error_px=mae,
    )
