"""What the CNN's heatmaps say about whether a detection is a vehicle (beyond the paper; issue 17).

The keypoint and wireframe heatmaps of the CNN (paper, Sec. "Network architecture": C_A
keypoint maps and four wireframe-side maps per crop, each in [0, 1]) peak where the network
sees a car's parts. On a car's crop a handful of keypoints peak high; on a wall, a hedge piece or
a tree trunk that passed the stereo detector's size rules, none does. Four numbers of the
**left** crop's maps (the detection's own box; the test-time crops of
:mod:`vehrecon_jax.cnn.test_time` change only the viewpoint and type distributions, so these do
not depend on them) describe it, with ``m_c = max_{x} H_c(x)`` the peak of map ``c``:

    keypoint_top8_peak  = mean of the 8 largest m_c over the C_A keypoint maps
    keypoint_mean_peak  = 1 / C_A sum_c m_c           (keypoint maps)
    wireframe_max_peak  = max_c m_c                   (the 4 wireframe maps)
    wireframe_mean_peak = 1 / 4 sum_c m_c             (the 4 wireframe maps)

Eight, because from any viewpoint about a quarter of the 36 appearance keypoints are visible.
On the learning scenes' stereo-detector candidates (docs/benchmarks.md, "The detector on its
own", third round) ``keypoint_top8_peak`` alone separates vehicles from the rest with an area
under the ROC curve of 0.98 (median 0.51 on vehicles, 0.21 on the rest). The detector's
verifier (:mod:`vehrecon_jax.detect.verifier`) reads them beside the cluster's geometry; the
frame applies it after the CNN stage (:func:`vehrecon_jax.pipeline.stages.verify_appearance`).
"""

from __future__ import annotations

import numpy as np

#: The names of :func:`appearance_features`' columns, in order.
APPEARANCE_FEATURES = (
    "keypoint_top8_peak",
    "keypoint_mean_peak",
    "wireframe_max_peak",
    "wireframe_mean_peak",
)

#: How many of the largest keypoint peaks ``keypoint_top8_peak`` averages.
TOP_KEYPOINTS = 8


def appearance_features(keypoint_heatmaps, wireframe_heatmaps) -> np.ndarray:
    """(4,) float64 :data:`APPEARANCE_FEATURES` of one detection.

    Args:
      keypoint_heatmaps: (C_A, h, w) or (2, C_A, h, w) keypoint maps; of a stereo pair (the
        layout of :class:`~vehrecon_jax.cnn.infer.CNNPrediction`) only the left crop's, ``[0]``,
        is read.
      wireframe_heatmaps: (4, h, w) or (2, 4, h, w) the wireframe sides' maps, likewise.

    Raises:
      ValueError: maps of another rank, no map, or a non-finite value.
    """
    keypoints = _left(np.asarray(keypoint_heatmaps, dtype=np.float64), "keypoint_heatmaps")
    wireframe = _left(np.asarray(wireframe_heatmaps, dtype=np.float64), "wireframe_heatmaps")
    keypoint_peaks = keypoints.reshape(len(keypoints), -1).max(axis=1)
    wireframe_peaks = wireframe.reshape(len(wireframe), -1).max(axis=1)
    top = np.sort(keypoint_peaks)[::-1][:TOP_KEYPOINTS]
    return np.array(
        [top.mean(), keypoint_peaks.mean(), wireframe_peaks.max(), wireframe_peaks.mean()]
    )


def prediction_appearance(prediction) -> np.ndarray:
    """:func:`appearance_features` of a :class:`~vehrecon_jax.cnn.infer.CNNPrediction`."""
    return appearance_features(prediction.keypoint_heatmaps, prediction.wireframe_heatmaps)


def _left(maps: np.ndarray, name: str) -> np.ndarray:
    if maps.ndim == 4:
        maps = maps[0]
    if maps.ndim != 3 or maps.shape[0] == 0 or maps[0].size == 0:
        raise ValueError(f"{name}: expected (C, h, w) or (2, C, h, w) maps, got {maps.shape}")
    if not np.isfinite(maps).all():
        raise ValueError(f"{name}: non-finite values")
    return maps
