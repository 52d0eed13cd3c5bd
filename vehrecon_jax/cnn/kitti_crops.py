"""CNN training crops from real KITTI labels (``label_2``): viewpoint and type, no keypoints.

The paper trains its viewpoint branch on real KITTI crops. A KITTI-layout root with ``label_2``
gives, per labelled vehicle (types ``Car``, ``Van``, ``Truck``; not ``DontCare`` or others):

- the crop of ``image_2`` at the label box (``(x1, y1, x2, y2)`` pixel extremes, the continuous
  box ``(x1 - 1/2, y1 - 1/2, x2 + 1/2, y2 + 1/2)``, as :mod:`vehrecon_jax.cnn.scene_crops`);
- the viewpoint from the observation angle: ``vartheta = alpha - pi/2`` mod 2 pi
  (:func:`vehrecon_jax.geometry.label_pose.viewpoint_from_alpha`);
- the type as a *set* of the shape model's types: ``Van`` -> {van}, ``Truck`` -> {truck},
  ``Car`` -> every type whose KITTI class is Car (compact, sedan, SUV, estate, sports, ...).
  The type loss is then ``-log sum_{t in set} p(t)`` (:func:`vehrecon_jax.cnn.train.losses`),
  which for a one-type set is the usual cross-entropy: a Car label teaches "not a van, not a
  truck" without inventing a fine type;
- no keypoint or wireframe targets (``heatmap_weight`` 0: the heatmap loss skips the crop).

Vehicles more occluded than ``max_occlusion`` (KITTI level), more truncated than
``max_truncation`` or with a box lower than ``min_box_height_px`` give no crop.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from tqdm import tqdm

from vehrecon_jax.cnn.crops import crop_and_resize
from vehrecon_jax.errors import InputError
from vehrecon_jax.shape import topology as topo

#: KITTI label classes used, and the fine types outside "Car".
KITTI_VEHICLE_CLASSES = ("Car", "Van", "Truck")
_NON_CAR = {"van": "Van", "truck": "Truck"}


def type_set_mask(kitti_class: str, type_names) -> np.ndarray:
    """(T,) bool: the shape model's types a KITTI class stands for."""
    names = list(type_names)
    if kitti_class == "Car":
        mask = np.array([n.lower() not in _NON_CAR for n in names])
    else:
        mask = np.array([_NON_CAR.get(n.lower()) == kitti_class for n in names])
    if not mask.any():
        raise InputError("type names", f"none of {names} is a KITTI {kitti_class!r}")
    return mask


def kitti_crops(
    root,
    type_names,
    size: int,
    max_occlusion: int = 2,
    max_truncation: float = 0.6,
    min_box_height_px: float = 12.0,
    frame_ids=None,
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """Every usable labelled vehicle of a KITTI-layout root as training arrays.

    Returns the batch layout of :mod:`vehrecon_jax.cnn.augment` plus ``type_mask`` (N, T) and
    ``heatmap_weight`` (N,) = 0, with zero keypoint and wireframe targets; ``box_wh`` (N, 2) the
    box sizes; ``frame`` (N,) the frame ids' indices. Raises InputError when the root has no
    ``label_2`` or no usable vehicle.
    """
    from vehrecon_jax.data.kitti import KittiDataset
    from vehrecon_jax.geometry.label_pose import viewpoint_from_alpha

    dataset = KittiDataset(root)
    ids = dataset.frame_ids() if frame_ids is None else list(frame_ids)
    images, viewpoints, masks, frames, sizes = [], [], [], [], []
    labelled = 0
    for number, frame in enumerate(
        tqdm(dataset.frames(ids), total=len(ids), desc="KITTI crops", disable=not progress)
    ):
        if not frame.has_labels:
            continue
        labelled += 1
        labels = [lab for lab in frame.load_labels() if lab.type in KITTI_VEHICLE_CLASSES]
        if not labels:
            continue
        image = frame.load_left()
        for label in labels:
            x1, y1, x2, y2 = label.bbox
            if label.occluded > max_occlusion or label.truncated > max_truncation:
                continue
            if y2 - y1 + 1 < min_box_height_px or x2 <= x1:
                continue
            box = np.array([x1 - 0.5, y1 - 0.5, x2 + 0.5, y2 + 0.5])
            images.append(crop_and_resize(image, box, size))
            viewpoints.append(viewpoint_from_alpha(label.alpha))
            masks.append(type_set_mask(label.type, type_names))
            frames.append(number)
            sizes.append((box[2] - box[0], box[3] - box[1]))
    if labelled == 0:
        raise InputError(dataset.root, "no label_2 file: --kitti needs a labelled KITTI root")
    if not images:
        raise InputError(dataset.root, "no usable Car / Van / Truck label")
    n, n_kp = len(images), len(topo.APPEARANCE)
    return {
        "images": np.stack(images).astype(np.uint8),
        "wireframe": np.zeros((n, size, size, 4), np.uint8),
        "keypoints": np.zeros((n, n_kp, 2), np.float32),
        "keypoint_visible": np.zeros((n, n_kp), bool),
        "viewpoint": np.asarray(viewpoints, np.float32),
        "type": np.argmax(np.stack(masks), axis=1).astype(np.int32),  # a member of the set
        "type_mask": np.stack(masks),
        "heatmap_weight": np.zeros(n, np.float32),
        "box_wh": np.asarray(sizes, np.float32),
        "frame": np.asarray(frames, np.int32),
    }


def with_full_targets(data: dict[str, np.ndarray], n_types: int) -> dict[str, np.ndarray]:
    """Rendered crops in the layout of :func:`kitti_crops`: one-type sets (all types for an
    unknown type, :func:`~vehrecon_jax.cnn.scene_crops.type_masks`), heatmap weight 1."""
    from vehrecon_jax.cnn.scene_crops import type_masks

    out = dict(data)
    out["type_mask"] = type_masks(data["type"], n_types)
    out["heatmap_weight"] = np.ones(len(data["images"]), np.float32)
    return out


def concatenate(parts: list[dict[str, np.ndarray]], keys) -> dict[str, np.ndarray]:
    """The ``keys`` of several data sets, one after the other."""
    return {k: np.concatenate([p[k] for p in parts]) for k in keys}


def describe(root) -> str:
    return f"KITTI labels of {Path(root)}"
