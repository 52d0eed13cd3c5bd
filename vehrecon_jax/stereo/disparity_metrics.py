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


class VehicleDisparityErrors(NamedTuple):
    """Signed disparity errors (estimate - truth, pixels) on the pixels of vehicles.

    Attributes:
      errors: (N,) every vehicle pixel valid in both maps, all vehicles pooled.
      vehicle_bias: (V,) the median error of each vehicle with at least ``min_pixels`` pixels.
      vehicle_disparity: (V,) the median true disparity of each of those vehicles.
    """

    errors: np.ndarray
    vehicle_bias: np.ndarray
    vehicle_disparity: np.ndarray


def vehicle_disparity_errors(
    estimate: np.ndarray, ground_truth: np.ndarray, instances: np.ndarray, min_pixels: int = 50
) -> VehicleDisparityErrors:
    """Errors of ``estimate`` on the vehicle pixels of ``instances`` ((H, W) ids, 0 = none).

    What the 3D likelihood's ``sigma_disp`` stands for (paper, "3D likelihood": the disparity
    uncertainty of a point), measured where the term uses points: on vehicles.

    Raises:
      InputError: the three maps differ in shape.
    """
    estimate = np.asarray(estimate, dtype=np.float64)
    ground_truth = np.asarray(ground_truth, dtype=np.float64)
    instances = np.asarray(instances)
    for name, array in (("ground truth", ground_truth), ("instances", instances)):
        if array.shape != estimate.shape:
            raise InputError(
                name, f"shape {array.shape} differs from the estimate's {estimate.shape}"
            )
    both = _valid(estimate) & _valid(ground_truth)
    errors, bias, disparity = [], [], []
    for vehicle in np.unique(instances[instances > 0]):
        pixels = both & (instances == vehicle)
        error = estimate[pixels] - ground_truth[pixels]
        errors.append(error)
        if error.size >= min_pixels:
            bias.append(float(np.median(error)))
            disparity.append(float(np.median(ground_truth[pixels])))
    pooled = np.concatenate(errors) if errors else np.zeros(0)
    return VehicleDisparityErrors(pooled, np.array(bias), np.array(disparity))


def disparity_sigma_px(errors: np.ndarray) -> float:
    """``sigma_disp`` from pooled signed errors: the 68.27th percentile of ``|error|`` (what one
    standard deviation covers under a Gaussian, without letting the matcher's gross outliers set
    the scale as an RMS would).

    Raises:
      InputError: no error given.
    """
    errors = np.asarray(errors, dtype=np.float64)
    if errors.size == 0:
        raise InputError("disparity errors", "no vehicle pixel valid in both maps")
    return float(np.percentile(np.abs(errors), 68.27))
