"""Detections from KITTI labels (or KITTI-format result files such as ``ref_detection``).

The box is the label's 2D box. The mask is what a perfect instance segmentation would give on
the stereo points: the box's pixels whose 3D point lies inside the label's 3D box enlarged by
``label_box_margin_m`` on every side (stereo points scatter about the surface by sigma_Z, and the
label's box may be a little small). Pixels without a valid disparity are not in the mask.

The inside test works in the label's object frame: with the bottom centre ``t`` (camera-0 frame)
and heading ``ry`` about y, ``p = R_y(ry)^T (X_cam0 - t)`` has the length along x, the height
along -y (y points down) and the width along z; ``X_cam0 = X_C - offset`` (:class:`StereoRig`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from vehrecon_jax.config import DetectConfig
from vehrecon_jax.data.kitti import Label
from vehrecon_jax.detect.detection import Detection, box_mask
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig

DEFAULT_DETECT = DetectConfig()  # frozen, so a shared default is safe


def points_in_label_box(
    label: Label, points_c: np.ndarray, rig: StereoRig, margin_m: float
) -> np.ndarray:
    """(N,) bool: which points (C frame) lie inside the label's 3D box grown by ``margin_m``."""
    height, width, length = label.dimensions
    relative = (
        np.asarray(points_c, dtype=np.float64) - np.asarray(rig.offset) - np.asarray(label.location)
    )
    c, s = np.cos(label.rotation_y), np.sin(label.rotation_y)
    # R_y(ry) = [[c, 0, s], [0, 1, 0], [-s, 0, c]]; p = R_y^T relative
    x = c * relative[:, 0] - s * relative[:, 2]
    z = s * relative[:, 0] + c * relative[:, 2]
    y = relative[:, 1]
    return (
        (np.abs(x) <= length / 2 + margin_m)
        & (np.abs(z) <= width / 2 + margin_m)
        & (y <= margin_m)
        & (y >= -height - margin_m)
    )


def detections_from_labels(
    labels: Sequence[Label],
    cloud,
    rig: StereoRig,
    config: DetectConfig = DEFAULT_DETECT,
    source: str = "labels",
) -> list[Detection]:
    """One detection per label whose type is in ``config.label_types`` (case-insensitive).

    Args:
      cloud: the frame's :class:`~vehrecon_jax.stereo.pointcloud.PointCloud`.
    ``source`` names the labels in messages (the label file; rows are numbered from 1 in the
    order given).

    Raises:
      InputError: a label of a wanted type with a dimension <= 0, naming ``source:row``.
    Returns:
      Detections in label order; a mask may be empty (no stereo point inside the 3D box), which
      :func:`~vehrecon_jax.stereo.vehicle_points.extract_vehicle_points` reports as such.
    """
    wanted = {name.lower() for name in config.label_types}
    image_shape = cloud.image_shape
    detections = []
    for number, label in enumerate(labels, start=1):
        if label.type.lower() not in wanted:
            continue
        if not all(d > 0 for d in label.dimensions):
            # a 3D box with no volume holds no point: the car would vanish without a word
            raise InputError(
                f"{source}:{number}",
                f"{label.type} label row has dimensions (h, w, l) = {tuple(label.dimensions)}; "
                "the labels detector needs positive ones",
            )
        box = box_mask(label.bbox, image_shape)
        indices = cloud.indices_in_mask(box)
        inside = points_in_label_box(label, cloud.points[indices], rig, config.label_box_margin_m)
        mask = np.zeros(image_shape, dtype=bool)
        pixels = cloud.pixels[indices[inside]]
        mask[pixels[:, 1], pixels[:, 0]] = True
        detections.append(
            Detection(
                box=label.bbox,
                mask=mask,
                score=1.0 if label.score is None else float(np.clip(label.score, 0.0, 1.0)),
                label=label.type,
                source=f"{source}:{number}",
            )
        )
    return detections
