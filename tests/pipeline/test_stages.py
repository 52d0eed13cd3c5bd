"""The stage functions: the stereo detector's clusters carry their features, and the verifier of
``[detect] verifier`` rescores and filters them (nothing else changes)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.stereo.synthetic_scene import CAMERA_HEIGHT, RIG, Box, car, render
from vehrecon_jax.config import DetectConfig
from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
from vehrecon_jax.detect.verifier import ClusterVerifier
from vehrecon_jax.pipeline import stages
from vehrecon_jax.stereo.scene_layout import scene_layout_from_disparity

CARS = [car(2.5, 11.0), Box((-5.1, -0.9), (CAMERA_HEIGHT - 1.45, CAMERA_HEIGHT), (19.1, 20.9))]


@pytest.fixture(scope="module")
def layout():
    return scene_layout_from_disparity(render(CARS).disparity, RIG)


def _verifier(path, threshold, bias=0.0):
    n = len(CLUSTER_FEATURES)
    verifier = ClusterVerifier(
        CLUSTER_FEATURES, np.zeros(n), np.ones(n), np.zeros(2 * n), bias, threshold, {}
    )
    verifier.save(path)
    return path


def test_stereo_detections_carry_their_cluster_features(layout):
    detections = stages.detect(layout, RIG, DetectConfig())
    assert len(detections) == 2
    for d in detections:
        assert len(d.features) == len(CLUSTER_FEATURES) and np.all(np.isfinite(d.features))
        features = dict(zip(CLUSTER_FEATURES, d.features, strict=True))
        assert 1.5 <= features["length_m"] <= 7.0 and 0.9 <= features["height_p95_m"] <= 2.2


def test_the_verifier_rescores_and_filters(layout, tmp_path):
    plain = stages.detect(layout, RIG, DetectConfig())
    # a constant verifier: p = sigmoid(bias) for every cluster
    keep_all = DetectConfig(verifier=str(_verifier(tmp_path / "a.json", 0.5, bias=2.0)))
    kept = stages.detect(layout, RIG, keep_all)
    assert [d.box for d in kept] == [d.box for d in plain]
    assert all(d.score == pytest.approx(1 / (1 + np.exp(-2.0))) for d in kept)
    drop_all = DetectConfig(verifier=str(_verifier(tmp_path / "b.json", 0.5, bias=-2.0)))
    assert stages.detect(layout, RIG, drop_all) == []


def test_appearance_verifier_reads_geometry_and_heatmap_peaks_by_name():
    """verify_appearance joins the cluster features and the CNN's heatmap peaks and lets the
    verifier pick its columns by name; a detection without cluster features (labels, a file) or
    without a prediction is not judged (None)."""
    from types import SimpleNamespace

    from vehrecon_jax.detect.detection import Detection

    # p = sigmoid(2 length_m - 3 keypoint_top8_peak)
    verifier = ClusterVerifier(
        ("keypoint_top8_peak", "length_m"),
        np.zeros(2),
        np.ones(2),
        np.array([-3.0, 2.0, 0.0, 0.0]),
        0.0,
        0.5,
        {},
    )
    features = np.zeros(len(CLUSTER_FEATURES))
    features[CLUSTER_FEATURES.index("length_m")] = 0.25
    box = (10.0, 10.0, 50.0, 40.0)
    stereo = Detection(box=box, features=tuple(features))
    labelled = Detection(box=box)
    keypoints = np.zeros((2, 36, 4, 4))
    keypoints[0, :, 0, 0] = 0.5  # the left crop's peaks; the right crop's are not read
    keypoints[1, :, 0, 0] = 1.0
    prediction = SimpleNamespace(
        keypoint_heatmaps=keypoints, wireframe_heatmaps=np.ones((2, 4, 4, 4))
    )
    p = stages.verify_appearance(
        [stereo, labelled, stereo], [prediction, prediction, None], verifier
    )
    assert p[0] == pytest.approx(1 / (1 + np.exp(-(2 * 0.25 - 3 * 0.5))))
    assert p[1] is None and p[2] is None
    with pytest.raises(ValueError, match="one CNN prediction per detection"):
        stages.verify_appearance([stereo], [], verifier)
