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
