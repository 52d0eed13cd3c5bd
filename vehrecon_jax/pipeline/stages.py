"""The frame stages before the energy, each a plain function of the config's sections: the
scene layout, the detector, the vehicles' points, the free-space grid the position prior reads.
:class:`~vehrecon_jax.pipeline.frame.Reconstructor` calls them in this order."""

from __future__ import annotations

import functools
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vehrecon_jax.config import (
    Config,
    DetectConfig,
    SceneConfig,
    box_correction_path,
    verifier_path,
)
from vehrecon_jax.data.kitti import Label
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.detect.under_vehicle import ground_under_vehicles
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.stereo.freespace import grid_without
from vehrecon_jax.stereo.scene_layout import SceneLayout, scene_layout, scene_layout_from_disparity
from vehrecon_jax.stereo.vehicle_points import (
    NoVehiclePoints,
    VehicleObservation,
    extract_vehicle_points,
)


def frame_layout(left, right, rig: StereoRig, config: Config, disparity=None) -> SceneLayout:
    """Disparity (or the given ``disparity`` map), points, ground plane and free-space grid."""
    if disparity is not None:
        return scene_layout_from_disparity(disparity, rig, config.stereo, config.scene)
    return scene_layout(left, right, rig, config.stereo, config.scene)


def detect(
    layout: SceneLayout,
    rig: StereoRig,
    config: DetectConfig,
    labels: Sequence[Label] | None = None,
    detections_path: str | Path | None = None,
    image_shape: tuple[int, int] | None = None,
    labels_source: str | Path | None = None,
) -> list[Detection]:
    """The detections of ``config.source``: "stereo" (clusters of the layout's points),
    "labels" (the frame's label_2 boxes), else a detections file (``detections_path`` or the
    source itself)."""
    source = config.source
    if source == "stereo":
        from vehrecon_jax.detect.stereo_detector import detect_vehicles

        detections = detect_vehicles(layout, rig, config)
        path = verifier_path(config)
        if path is None:
            return detections
        from vehrecon_jax.detect.verifier import verifier_for, verify

        return verify(detections, verifier_for(path, config))
    if source == "labels":
        if labels is None:
            raise InputError(None, "detector 'labels' needs the frame's label_2 file")
        from vehrecon_jax.detect.from_labels import detections_from_labels

        return detections_from_labels(
            labels, layout.cloud, rig, config, source=str(labels_source or "labels")
        )
    from vehrecon_jax.detect.detections_file import read_detections

    return read_detections(detections_path or source, image_shape)


def correct_boxes(
    detections: Sequence[Detection], image_shape, config: DetectConfig
) -> list[Detection]:
    """The stereo detections with ``[detect] box_correction`` applied to their boxes; the
    others, and all when it is off, unchanged. The detector's stage ends with it, after both
    verifiers, which were learned on (and read crops of) uncorrected boxes."""
    path = box_correction_path(config)
    if path is None:
        return list(detections)
    from vehrecon_jax.detect.box_correction import correct_detections
    from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES

    return correct_detections(
        detections,
        _box_correction(str(path)),
        image_shape,
        CLUSTER_FEATURES.index("median_depth_m"),
    )


@functools.cache
def _box_correction(path: str):
    from vehrecon_jax.detect.box_correction import read_box_correction

    return read_box_correction(path)


def vehicle_points(
    layout: SceneLayout, detections: Sequence[Detection], image_shape, config: SceneConfig
) -> tuple[list[int], list[VehicleObservation], list[tuple[int, str]]]:
    """Each detection's stereo points. Returns (indices of the detections kept, their points,
    (index, reason) of those skipped for want of points)."""
    kept, observations, skipped = [], [], []
    for index, detection in enumerate(detections):
        try:
            observation = extract_vehicle_points(
                layout.cloud,
                layout.ground,
                layout.frame,
                detection.mask_or_box(image_shape),
                detection.box,
                config,
                source=f"detection {index}",
            )
        except NoVehiclePoints as exc:
            skipped.append((index, str(exc)))
            continue
        kept.append(index)
        observations.append(observation)
    return kept, observations, skipped


def free_space_for_prior(
    layout: SceneLayout, detections: Sequence[Detection], image_shape, config: Config
) -> SceneLayout:
    """The layout with the ground points seen under the detected vehicles left out of the
    free-space grid (:mod:`vehrecon_jax.detect.under_vehicle`; ``[scene]
    clear_under_vehicles``): the grid the position prior reads, and the one the frame's result
    keeps."""
    removed = ground_under_vehicles(
        layout.cloud,
        layout.ground.labels,
        detections,
        image_shape,
        tolerance_px=config.stereo.sigma_disparity_px,
        tolerance_m=config.scene.cell_size_m,
    )
    if removed.size == 0:
        return layout
    grid = grid_without(
        layout.free_space,
        layout.cloud.points,
        layout.ground.labels,
        layout.frame,
        removed,
        config.scene,
    )
    return layout._replace(free_space=grid)


def verify_appearance(
    detections: Sequence[Detection], predictions: Sequence, verifier
) -> list[float | None]:
    """p(vehicle) of each detection from its cluster's geometry and the CNN's heatmap peaks on
    its crop (``[detect] appearance_verifier``; :mod:`vehrecon_jax.cnn.appearance`).

    The verifier (a :class:`~vehrecon_jax.detect.verifier.ClusterVerifier`) reads its features by
    name from the stereo detector's :data:`~vehrecon_jax.detect.stereo_detector.CLUSTER_FEATURES`
    followed by :data:`~vehrecon_jax.cnn.appearance.APPEARANCE_FEATURES`. A detection without
    cluster features (labels, a detections file) or without a prediction gets None: it is not
    judged. The caller drops those below ``verifier.threshold``."""
    from vehrecon_jax.cnn.appearance import APPEARANCE_FEATURES, prediction_appearance
    from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
    from vehrecon_jax.detect.verifier import cluster_features, feature_columns

    if len(detections) != len(predictions):
        raise ValueError("need one CNN prediction per detection")
    names = CLUSTER_FEATURES + APPEARANCE_FEATURES
    columns = feature_columns(verifier, names)
    out: list[float | None] = []
    for detection, prediction in zip(detections, predictions, strict=True):
        if not detection.features or prediction is None:
            out.append(None)
            continue
        row = np.concatenate(
            [cluster_features(detection, CLUSTER_FEATURES), prediction_appearance(prediction)]
        )
        out.append(float(verifier.probability(row[columns][None])[0]))
    return out
