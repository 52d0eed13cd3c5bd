"""The :class:`Detection` type: one vehicle hypothesis in the left image."""

from __future__ import annotations

import dataclasses

import numpy as np

from vehrecon_jax.errors import InputError


@dataclasses.dataclass(frozen=True, eq=False)
class Detection:
    """A detected vehicle in the left (reference) image.

    Attributes:
      box: (x1, y1, x2, y2) left-image pixels, x2 > x1 and y2 > y1 (KITTI label convention:
        inclusive pixel coordinates of the outermost pixels, as floats).
      mask: (H, W) bool instance mask, or None when only a box is known (then the box pixels
        serve as the mask, see :meth:`mask_or_box`).
      score: confidence in [0, 1] (higher is more certain).
      label: class name ("Car", "Van", ...).
      source: where it came from ("stereo", "labels", or a file path), for messages.
      features: the stereo detector's description of its cluster
        (:data:`~vehrecon_jax.detect.stereo_detector.CLUSTER_FEATURES`, in that order), read by
        the learned verifier (:mod:`~vehrecon_jax.detect.verifier`); empty for other sources.
    """

    box: tuple[float, float, float, float]
    mask: np.ndarray | None = None
    score: float = 1.0
    label: str = "Car"
    source: str = ""
    features: tuple[float, ...] = ()

    def __post_init__(self):
        box = tuple(float(v) for v in self.box)
        if len(box) != 4 or not all(np.isfinite(box)):
            raise InputError(
                self.source or "detection", f"box must be 4 finite numbers, got {self.box}"
            )
        if not (box[2] > box[0] and box[3] > box[1]):
            raise InputError(
                self.source or "detection", f"box {box} is empty (need x2 > x1, y2 > y1)"
            )
        object.__setattr__(self, "box", box)
        if self.mask is not None:
            mask = np.asarray(self.mask)
            if mask.ndim != 2:
                raise InputError(
                    self.source or "detection", f"mask must be (H, W), got {mask.shape}"
                )
            object.__setattr__(self, "mask", mask.astype(bool, copy=False))

    @property
    def height_px(self) -> float:
        return self.box[3] - self.box[1]

    def mask_or_box(self, image_shape: tuple[int, int]) -> np.ndarray:
        """The mask, or the box's pixels when there is no mask."""
        if self.mask is not None:
            if self.mask.shape != tuple(image_shape):
                raise InputError(
                    self.source or "detection",
                    f"mask is {self.mask.shape[1]}x{self.mask.shape[0]} but the image is "
                    f"{image_shape[1]}x{image_shape[0]}",
                )
            return self.mask
        return box_mask(self.box, image_shape)


def box_mask(box, image_shape: tuple[int, int]) -> np.ndarray:
    """(H, W) bool, True on the pixels whose centres lie in the box (clipped to the image)."""
    height, width = image_shape
    x1, y1, x2, y2 = box
    mask = np.zeros((height, width), dtype=bool)
    c1, c2 = max(int(np.ceil(x1)), 0), min(int(np.floor(x2)), width - 1)
    r1, r2 = max(int(np.ceil(y1)), 0), min(int(np.floor(y2)), height - 1)
    if c2 >= c1 and r2 >= r1:
        mask[r1 : r2 + 1, c1 : c2 + 1] = True
    return mask


def mask_box(mask: np.ndarray) -> tuple[float, float, float, float] | None:
    """Tight box (x1, y1, x2, y2) of a mask's pixels, or None for an empty mask."""
    rows = np.flatnonzero(np.asarray(mask).any(axis=1))
    cols = np.flatnonzero(np.asarray(mask).any(axis=0))
    if rows.size == 0:
        return None
    return float(cols[0]), float(rows[0]), float(cols[-1]), float(rows[-1])


def box_iou(a, b) -> float:
    """Intersection over union of two (x1, y1, x2, y2) boxes (continuous areas)."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0
