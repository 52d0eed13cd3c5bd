"""The cluster verifier: the fit separates what is separable, the threshold gives the asked
precision (by hand), the file round-trips, and detections are rescored and filtered."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.detect.verifier import (
    ClusterVerifier,
    choose_threshold,
    fit_verifier,
    load_verifier,
    verify,
)
from vehrecon_jax.errors import InputError

NAMES = ("length_m", "height_p95_m")


def _data(seed=0):
    rng = np.random.default_rng(seed)
    cars = np.column_stack([rng.normal(4.2, 0.4, 60), rng.normal(1.5, 0.1, 60)])
    hedges = np.column_stack([rng.normal(2.0, 0.3, 60), rng.normal(1.0, 0.1, 60)])
    return np.concatenate([cars, hedges]), np.r_[np.ones(60, bool), np.zeros(60, bool)]


def test_fit_separates_separable_classes():
    features, vehicle = _data()
    verifier = fit_verifier(features, vehicle, NAMES, l2=0.1)
    p = verifier.probability(features)
    assert p.shape == (120,) and np.all((p >= 0) & (p <= 1))
    assert np.mean((p > 0.5) == vehicle) > 0.97
    assert verifier.provenance["converged"]


def test_threshold_by_hand():
    p = np.array([0.9, 0.8, 0.7, 0.6, 0.5])
    y = np.array([True, True, False, True, False])
    # precisions from the top: 1, 1, 2/3, 3/4, 3/5
    assert choose_threshold(p, y, 0.75) == 0.6
    assert choose_threshold(p, y, 1.0) == 0.8
    assert choose_threshold(p, np.zeros(5, bool), 0.5) == 0.9


def test_file_round_trip_and_verify(tmp_path):
    features, vehicle = _data(1)
    verifier = fit_verifier(features, vehicle, NAMES)._replace(threshold=0.5)
    path = tmp_path / "v.json"
    verifier.save(path)
    again = load_verifier(path)
    np.testing.assert_allclose(again.probability(features), verifier.probability(features))
    car = Detection((0, 0, 10, 10), score=0.1, source="stereo", features=(4.3, 1.5))
    hedge = Detection((20, 0, 30, 10), score=0.9, source="stereo", features=(1.9, 1.0))
    box = Detection((40, 0, 50, 10), score=0.2, source="file")  # no features: passes
    kept = verify([car, hedge, box], again, NAMES)
    assert [d.box[0] for d in kept] == [0.0, 40.0]
    assert kept[0].score == pytest.approx(float(again.probability(np.array([[4.3, 1.5]]))[0]))
    with pytest.raises(InputError, match="cluster features"):
        verify([Detection((0, 0, 1, 1), features=(1.0,))], again, NAMES)


def test_a_verifier_reads_its_own_features_by_name():
    """A verifier of fewer features than the detector records picks its columns by name, in its
    own order; one that reads a feature the detector does not record is refused."""
    features, vehicle = _data(3)
    verifier = fit_verifier(features[:, ::-1], vehicle, NAMES[::-1])._replace(threshold=0.0)
    recorded = ("box_width_m", *NAMES)  # the detector records one more, first
    detection = Detection((0, 0, 10, 10), source="stereo", features=(99.0, 4.3, 1.5))
    (kept,) = verify([detection], verifier, recorded)
    expected = verifier.probability(np.array([[1.5, 4.3]]))[0]
    assert kept.score == pytest.approx(float(expected))
    with pytest.raises(InputError, match="does not record"):
        verify([detection], verifier, ("box_width_m", "length_m", "width_m"))


def test_bad_files_are_named(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(InputError, match="not a detector verifier"):
        ClusterVerifier.load(bad)
    with pytest.raises(InputError, match="not found"):
        load_verifier(tmp_path / "missing.json")


def test_rules_the_verifier_was_learned_with_are_compared():
    from vehrecon_jax.config import DetectConfig
    from vehrecon_jax.detect.verifier import rules_differ

    features, vehicle = _data(2)
    verifier = fit_verifier(
        features, vehicle, NAMES, provenance={"detect_rules": {"max_depth_m": 50.0}}
    )
    assert rules_differ(verifier, DetectConfig(max_depth_m=50.0)) == []
    assert rules_differ(verifier, DetectConfig()) == ["max_depth_m: 50.0 -> 40.0"]
    assert rules_differ(verifier._replace(provenance={}), DetectConfig()) == []
    # a rule the file does not record (added later, off) counts as its default then
    assert rules_differ(verifier, DetectConfig(max_depth_m=50.0, split_width_m=3.4)) == [
        "split_width_m: inf -> 3.4"
    ]


def test_the_shipped_verifier_goes_with_the_verified_config():
    from pathlib import Path

    from vehrecon_jax.config import SHIPPED_VERIFIER, load_config
    from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
    from vehrecon_jax.detect.verifier import rules_differ

    config = load_config(
        Path(__file__).resolve().parents[2] / "experiments/configs/detector/verified.toml"
    )
    verifier = load_verifier(SHIPPED_VERIFIER)
    assert config.detect.verifier == "shipped"
    # box_width_m is left out: it grows with the car's heading to the camera, and the rendered
    # learning scenes hold few crossing cars (a crossing car's box is as wide as a wall's)
    assert verifier.feature_names == tuple(n for n in CLUSTER_FEATURES if n != "box_width_m")
    assert rules_differ(verifier, config.detect) == []
    assert 0.0 < verifier.threshold < 1.0


def test_the_shipped_appearance_verifier_goes_with_its_config():
    """experiments/configs/detector/appearance.toml turns the appearance verifier on (and the
    cluster verifier off) with the rules its candidates were made with; it reads the cluster's
    geometry (no box width) and the CNN's heatmap peaks, of the shipped CNN at the default
    heatmap size."""
    from pathlib import Path

    from vehrecon_jax.cnn.appearance import APPEARANCE_FEATURES
    from vehrecon_jax.config import (
        SHIPPED_APPEARANCE_VERIFIER,
        appearance_verifier_path,
        load_config,
    )
    from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
    from vehrecon_jax.detect.verifier import rules_differ

    config = load_config(
        Path(__file__).resolve().parents[2] / "experiments/configs/detector/appearance.toml"
    )
    assert appearance_verifier_path(config.detect) == SHIPPED_APPEARANCE_VERIFIER
    assert config.detect.verifier == ""
    verifier = load_verifier(SHIPPED_APPEARANCE_VERIFIER)
    assert (
        verifier.feature_names
        == tuple(n for n in CLUSTER_FEATURES if n != "box_width_m") + APPEARANCE_FEATURES
    )
    assert rules_differ(verifier, config.detect) == []
    assert verifier.provenance["cnn"] == {
        "weights": "shipped",
        "weights_name": Path(config.cnn.weights_path).name,
        "heatmap_size": config.energy.heatmap_size,
    }
    assert verifier.provenance["min_precision"] == 0.95 and 0.0 < verifier.threshold < 1.0
    # more of the parts the CNN sees, more likely a vehicle (the linear weights of both
    # keypoint peaks are positive)
    names = verifier.feature_names
    for name in ("keypoint_top8_peak", "keypoint_mean_peak"):
        assert verifier.weights[names.index(name)] > 0


def test_appearance_verifier_path():
    from vehrecon_jax.config import (
        SHIPPED_APPEARANCE_VERIFIER,
        DetectConfig,
        appearance_verifier_path,
    )

    assert appearance_verifier_path(DetectConfig()) is None
    assert appearance_verifier_path(DetectConfig(appearance_verifier="none")) is None
    assert (
        appearance_verifier_path(DetectConfig(appearance_verifier=" shipped "))
        == SHIPPED_APPEARANCE_VERIFIER
    )
    assert str(appearance_verifier_path(DetectConfig(appearance_verifier="a/v.json"))) == "a/v.json"
