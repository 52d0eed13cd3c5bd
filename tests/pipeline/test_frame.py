"""The whole method on rendered frames: estimates near the ground truth, outputs consistent."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from tests.test_demo import demo_root  # noqa: F401  (session fixture)
from vehrecon_jax.config import Config, load_config
from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.errors import InputError
from vehrecon_jax.pipeline import Reconstructor, energy_config_for, vehicle_dimensions
from vehrecon_jax.shape import load_shape_model
from vehrecon_jax.state import VehicleState

#: A small sampler: the tests check plumbing and determinism, the paper's settings run in demo.
SMALL_SMC = {"n_particles": 60, "n_iterations": 4, "n_seeds": 6}


@pytest.fixture(scope="module")
def reconstructor():
    config = load_config(overrides={"energy": {"variant": "base_s_p_o"}, "smc": SMALL_SMC})
    return Reconstructor(config, model=load_shape_model())


@pytest.fixture(scope="module")
def frame_result(reconstructor, demo_root):  # noqa: F811
    frame = KittiDataset(demo_root.parent).frame("000000")
    left, right = frame.load_stereo()
    result = reconstructor.reconstruct_frame(
        left, right, frame.load_calib(), key=jax.random.PRNGKey(0)
    )
    return frame, result


def test_cnn_terms_dropped_without_cnn(reconstructor):
    assert reconstructor.energy_config.terms == ("3d", "shape", "position")
    full = load_config(overrides={"energy": {"variant": "full"}}).energy
    assert energy_config_for(full, has_cnn=True) is full


def test_every_labelled_car_near_an_estimate(frame_result):
    frame, result = frame_result
    labels = [lab for lab in frame.load_labels() if lab.occluded == 0 and lab.location[2] < 25]
    assert result.estimates, result.skipped
    located = np.array([e.label.location for e in result.estimates])
    for label in labels:
        gap = np.linalg.norm(located[:, [0, 2]] - np.array(label.location)[[0, 2]], axis=1)
        # the small sampler and no CNN: within a metre (the paper's ±1.5 m initial window)
        assert gap.min() < 1.0, (label, located)


def test_estimate_label_consistent_with_state(frame_result, reconstructor):
    _, result = frame_result
    for estimate in result.estimates:
        h, w, length = estimate.label.dimensions
        assert (h, w, length) == pytest.approx(vehicle_dimensions(estimate.keypoints_v))
        assert 3.0 < length < 6.5 and 1.5 < w < 2.3
        # the label location is the bottom centre: on the fitted ground plane
        centre_c = np.asarray(estimate.label.location) + result.rig.offset
        height = result.layout.ground.plane.signed_distance(centre_c)
        assert abs(height) < 1e-4
        x0, y0, x1, y1 = estimate.label.bbox
        assert 0 <= x0 < x1 <= 1241 and 0 <= y0 < y1 <= 374
        assert np.isfinite(estimate.energy) and set(estimate.terms) == {"3d", "shape", "position"}


def test_same_key_same_result(frame_result, reconstructor):
    frame, first = frame_result
    left, right = frame.load_stereo()
    again = reconstructor.reconstruct_frame(
        left, right, frame.load_calib(), key=jax.random.PRNGKey(0)
    )
    for a, b in zip(first.estimates, again.estimates, strict=True):
        for x, y in zip(a.state, b.state, strict=True):
            np.testing.assert_array_equal(np.asarray(x), np.asarray(y))


def test_images_of_different_size_rejected(reconstructor, frame_result):
    frame, _ = frame_result
    left, right = frame.load_stereo()
    with pytest.raises(ValueError, match="differ in size"):
        reconstructor.reconstruct_frame(left, right[:, :-1], frame.load_calib())


def test_estimate_not_beaten_by_itself_turned_front_to_back(frame_result, reconstructor):
    """The front/back check: no estimate has a higher energy than its 180-degree twin."""
    _, result = frame_result
    states = VehicleState(
        *(
            np.stack([np.asarray(getattr(e.state, f)) for e in result.estimates])
            for f in VehicleState._fields
        )
    )
    turned = states._replace(
        heading=((states.heading.astype(np.float64) + 2 * np.pi) % (2 * np.pi) - np.pi).astype(
            np.float32
        )
    )
    turned_terms = reconstructor.vehicle_terms(turned, result.observations)
    for estimate, terms in zip(result.estimates, turned_terms, strict=True):
        assert estimate.energy == pytest.approx(
            reconstructor.total_energy(estimate.terms), abs=1e-5
        )
        assert reconstructor.total_energy(terms) >= estimate.energy - 1e-5
        assert estimate.to_json()["turned_front_back"] == estimate.turned


def test_position_prior_grid_only_loses_ground_seen_under_vehicles(frame_result, reconstructor):
    frame, result = frame_result
    left, right = frame.load_stereo()
    plain = reconstructor.layout(left, right, frame.load_calib().rig).free_space
    grid = result.layout.free_space
    np.testing.assert_array_equal(grid.n_object, plain.n_object)
    assert np.all(grid.n_ground <= plain.n_ground) and grid.n_ground.sum() < plain.n_ground.sum()


def test_cnn_for_other_types_is_mapped_to_the_shape_models_types_by_name():
    """type_probs are read by index: a CNN for other types is re-expressed over the shape
    model's types (by name); one that cannot be re-expressed is rejected."""

    class OtherTypesCNN:
        type_names = ("compact", "sedan", "SUV", "estate", "truck", "van")  # the CAD ASM's

        def with_type_order(self, names):
            mapped = OtherTypesCNN()
            mapped.type_names = tuple(names)
            return mapped

    reconstructor = Reconstructor(Config(), cnn=OtherTypesCNN())
    assert reconstructor.cnn.type_names == tuple(reconstructor.model.type_names)

    class UnmappableCNN:
        type_names = ("compact", "sedan")

    with pytest.raises(InputError, match="CNN types"):
        Reconstructor(Config(), cnn=UnmappableCNN())


def test_the_pipeline_runs_the_variants_sampler(monkeypatch, demo_root):  # noqa: F811
    """The sampler is given ``Config.sampler``: the default variant (full_refine) refines even
    with ``[smc] refine`` false, another variant does not (the sampler itself is not run)."""
    from vehrecon_jax.pipeline import frame as frame_module

    class Stop(Exception):
        pass

    seen = []

    def capture(key, initials, observations, energy_fn, config, **kwargs):
        seen.append(config)
        raise Stop

    monkeypatch.setattr(frame_module, "infer_vehicles", capture)
    frame = KittiDataset(demo_root.parent).frame("000000")
    left, right = frame.load_stereo()
    model = load_shape_model()
    for overrides, refines in (({}, True), ({"energy": {"variant": "base_s_p_o"}}, False)):
        config = load_config(overrides={**overrides, "smc": SMALL_SMC})
        assert config.smc.refine is False
        with pytest.raises(Stop):
            Reconstructor(config, model=model).reconstruct_frame(left, right, frame.load_calib())
        assert seen[-1].refine is refines and seen[-1] == config.sampler


class PeakCNN:
    """A stand-in CNN whose keypoint maps on detection ``i``'s crop peak at ``peaks[i]``
    (uniform viewpoint and type distributions): what the appearance verifier reads."""

    def __init__(self, peaks):
        self.peaks = peaks

    def predict(self, left, right, boxes_left, boxes_right, heatmap_size=None, **kwargs):
        from vehrecon_jax.cnn.infer import CNNPrediction

        size = heatmap_size or 8
        out = []
        for i, (box_l, box_r) in enumerate(zip(boxes_left, boxes_right, strict=True)):
            keypoints = np.zeros((2, 36, size, size), np.float32)
            keypoints[:, :, 1, 1] = self.peaks[i % len(self.peaks)]
            out.append(
                CNNPrediction(
                    keypoint_heatmaps=keypoints,
                    wireframe_heatmaps=np.zeros((2, 4, size, size), np.float32),
                    heatmap_boxes=np.stack([box_l, box_r]),
                    crop_to_image=np.zeros((2, 2, 3)),
                    viewpoint_probs=np.full(64, 1 / 64, np.float32),
                    viewpoint_mode=0.0,
                    type_probs=np.full(6, 1 / 6, np.float32),
                )
            )
        return out


def _peak_verifier(path):
    """p(vehicle) = sigmoid(20 (keypoint_top8_peak - 0.5)): 0.9 -> ~1, 0.1 -> ~0; threshold 0.5."""
    from vehrecon_jax.detect.verifier import ClusterVerifier

    ClusterVerifier(
        ("keypoint_top8_peak",), np.zeros(1), np.ones(1), np.array([20.0, 0.0]), -10.0, 0.5, {}
    ).save(path)
    return str(path)


def test_appearance_verifier_drops_what_the_cnn_does_not_see_as_a_vehicle(
    monkeypatch,
    tmp_path,
    demo_root,  # noqa: F811
):
    """The frame runs the verifier after the CNN: the detection whose crop the CNN sees no parts
    on goes to ``skipped`` with the reason, the others reach the sampler rescored by p(vehicle)
    (so the devkit's AP ranks by it); with the verifier off all reach the sampler."""
    from vehrecon_jax.pipeline import frame as frame_module

    class Stop(Exception):
        pass

    seen = []

    def capture(key, initials, observations, energy_fn, config, **kwargs):
        seen.append(len(observations))
        raise Stop

    monkeypatch.setattr(frame_module, "infer_vehicles", capture)
    frame = KittiDataset(demo_root.parent).frame("000000")
    left, right = frame.load_stereo()
    rig = frame.load_calib().rig
    model = load_shape_model()
    plain = load_config(overrides={"smc": SMALL_SMC})
    verified = load_config(
        overrides={
            "smc": SMALL_SMC,
            "detect": {"appearance_verifier": _peak_verifier(tmp_path / "v.json")},
        }
    )
    reconstructor = Reconstructor(verified, model=model, cnn=PeakCNN([0.9, 0.1]))
    layout = reconstructor.layout(left, right, rig)
    detections = reconstructor.detect(layout, rig)
    kept, points, skipped = reconstructor.vehicle_points(layout, detections, left.shape[:2])
    assert len(kept) >= 2  # the demo frame has several cars
    predictions = reconstructor.predict_cnn(left, right, rig, layout, points)
    rescored, kept_after, points_after, predictions_after = reconstructor.verify_appearance(
        detections, kept, points, predictions, skipped
    )
    assert kept_after == kept[0::2]
    assert len(points_after) == len(predictions_after) == len(kept_after)
    for index in kept_after:
        assert rescored[index].score == pytest.approx(1 / (1 + np.exp(-8.0)))
        assert rescored[index].box == detections[index].box
    reasons = dict(skipped)
    for index in kept[1::2]:
        assert reasons[index].startswith("appearance verifier: p(vehicle) 0.000 < 0.500")

    # the detector stage's output, as detector_eval and the benchmark read it
    output = reconstructor.detector_output(left, right, rig, layout, detections)
    rejected = set(kept[1::2])
    assert [d.box for d in output] == [d.box for i, d in enumerate(detections) if i not in rejected]
    plain_output = Reconstructor(plain, model=model, cnn=PeakCNN([0.9, 0.1])).detector_output(
        left, right, rig, layout, detections
    )
    assert plain_output == list(detections)

    for config, expected in ((verified, len(kept[0::2])), (plain, len(kept))):
        with pytest.raises(Stop):
            Reconstructor(config, model=model, cnn=PeakCNN([0.9, 0.1])).reconstruct_frame(
                left, right, rig
            )
        assert seen[-1] == expected


def test_appearance_verifier_needs_the_cnn(tmp_path):
    config = load_config(
        overrides={"detect": {"appearance_verifier": _peak_verifier(tmp_path / "v.json")}}
    )
    with pytest.raises(InputError, match="appearance_verifier.*CNN is off"):
        Reconstructor(config, model=load_shape_model(), cnn=None)


def test_the_verifier_screens_with_one_crop_and_its_heatmaps_are_the_full_predictions(
    tmp_path,
    demo_root,  # noqa: F811
):
    """With test-time crops and the appearance verifier, the frame first runs the network on the
    own boxes only: the heatmaps (all the verifier reads) equal those of the full prediction,
    which the kept detections get afterwards; the distributions are the own box's."""
    from tests.cnn.tiny import tiny_predictor
    from vehrecon_jax.cnn.test_time import TestTimeAugmentation

    frame = KittiDataset(demo_root.parent).frame("000000")
    left, right = frame.load_stereo()
    rig = frame.load_calib().rig
    model = load_shape_model()
    names = (tuple(model.type_names) + tuple("abcdefg"))[:7]
    cnn = tiny_predictor(tmp_path / "cnn", type_names=names)
    cnn = cnn.with_test_time(TestTimeAugmentation(4, 0.05, True))
    config = load_config(
        overrides={
            "smc": SMALL_SMC,
            "detect": {"appearance_verifier": _peak_verifier(tmp_path / "v.json")},
        }
    )
    reconstructor = Reconstructor(config, model=model, cnn=cnn)
    layout = reconstructor.layout(left, right, rig)
    detections = reconstructor.detect(layout, rig)
    _, points, _ = reconstructor.vehicle_points(layout, detections, left.shape[:2])
    screened = reconstructor.predict_cnn(left, right, rig, layout, points, screening=True)
    full = reconstructor.predict_cnn(left, right, rig, layout, points)
    own = reconstructor.cnn.with_test_time(TestTimeAugmentation()).predict(
        left,
        right,
        np.stack([o.left_box for o in points]),
        np.stack([o.right_box for o in points]),
        heatmap_size=config.energy.heatmap_size,
        disparity=layout.disparity,
        focal_baseline=rig.fx * rig.baseline,
    )
    for s, f, o in zip(screened, full, own, strict=True):
        np.testing.assert_allclose(s.keypoint_heatmaps, f.keypoint_heatmaps, atol=1e-5)
        np.testing.assert_allclose(s.wireframe_heatmaps, f.wireframe_heatmaps, atol=1e-5)
        np.testing.assert_allclose(s.viewpoint_probs, o.viewpoint_probs, atol=1e-6)
    assert not np.allclose(screened[0].viewpoint_probs, full[0].viewpoint_probs, atol=1e-6)
    # without the verifier there is no screening pass
    assert Reconstructor(load_config(), model=model, cnn=cnn)._screening_cnn is None


def test_appearance_verifier_of_another_cnn_is_named_in_a_warning(tmp_path, caplog):
    """A verifier learned on another network's heatmaps (or another heatmap size) still runs,
    with a warning naming what differs: its probabilities were calibrated on other peaks."""
    import logging

    from vehrecon_jax.detect.verifier import ClusterVerifier

    path = tmp_path / "v.json"
    provenance = {"cnn": {"weights_name": "another_cnn", "heatmap_size": 56}}
    ClusterVerifier(
        ("keypoint_top8_peak",), np.zeros(1), np.ones(1), np.zeros(2), 0.0, 0.5, provenance
    ).save(path)
    config = load_config(overrides={"detect": {"appearance_verifier": str(path)}})
    with caplog.at_level(logging.WARNING, logger="vehrecon_jax.pipeline.frame"):
        Reconstructor(config, model=load_shape_model(), cnn=PeakCNN([0.9]))
    (record,) = [r for r in caplog.records if "another CNN setting" in r.getMessage()]
    assert "weights_name: another_cnn -> cnn_narrow_scene_templates" in record.getMessage()
    assert "heatmap_size" not in record.getMessage()  # the same size is not named


def test_the_box_correction_moves_the_fitted_boxes_after_the_detector_stage(
    monkeypatch,
    tmp_path,
    demo_root,  # noqa: F811
):
    """With ``[detect] box_correction`` the sampler's observations carry the corrected left box
    and a right box shifted by the same disparity (the boxes the heatmap terms read)."""
    from vehrecon_jax.detect.box_correction import BoxCorrection, write_box_correction
    from vehrecon_jax.pipeline import frame as frame_module

    class Stop(Exception):
        pass

    seen = {}

    def capture(key, initials, observations, energy_fn, config, **kwargs):
        seen["observations"] = observations
        raise Stop

    monkeypatch.setattr(frame_module, "infer_vehicles", capture)
    path = tmp_path / "box.json"
    write_box_correction(path, BoxCorrection((20.0,), ((3.0, -1.0, -2.0, -4.0),)))
    frame = KittiDataset(demo_root.parent).frame("000000")
    left, right = frame.load_stereo()
    rig = frame.load_calib().rig
    model = load_shape_model()
    boxes = {}
    for name, detect in (("plain", {}), ("corrected", {"box_correction": str(path)})):
        config = load_config(overrides={"smc": SMALL_SMC, "cnn": {"weights": ""}, "detect": detect})
        with pytest.raises(Stop):
            Reconstructor(config, model=model).reconstruct_frame(left, right, rig)
        boxes[name] = [np.asarray(o.heatmap_boxes) for o in seen["observations"]]
    assert len(boxes["plain"]) == len(boxes["corrected"]) >= 2
    height, width = left.shape[:2]
    for (left0, right0), (left1, right1) in zip(boxes["plain"], boxes["corrected"], strict=True):
        assert not np.allclose(left0, left1)
        on_border = [left0[0] <= 1, left0[1] <= 1, left0[2] >= width - 2, left0[3] >= height - 2]
        expected = np.where(on_border, left0, left0 + np.array([3.0, -1.0, -2.0, -4.0]))
        np.testing.assert_allclose(left1, expected, atol=1e-4)
        # the right box keeps the left box's disparity at either end
        np.testing.assert_allclose(
            left1[[0, 2]] - right1[[0, 2]], left0[[0, 2]] - right0[[0, 2]], atol=1e-3
        )
        np.testing.assert_allclose(right1[[1, 3]], left1[[1, 3]])


def test_the_box_correction_also_moves_detections_skipped_for_want_of_points(tmp_path):
    """Detections without stereo points are the detector's output too (the frame's JSON and
    ``vehrecon evaluate``'s detector table count them): their boxes are corrected as in
    ``detector_output``; those the appearance verifier rejected stay as they were read."""
    import types

    from vehrecon_jax.detect.box_correction import BoxCorrection, write_box_correction
    from vehrecon_jax.detect.detection import Detection
    from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
    from vehrecon_jax.pipeline.frame import REJECTED_BY_VERIFIER

    path = tmp_path / "box.json"
    write_box_correction(path, BoxCorrection((20.0,), ((3.0, -1.0, -2.0, -4.0),)))
    overrides = {"cnn": {"weights": ""}, "detect": {"box_correction": str(path)}}
    config = load_config(overrides=overrides)
    features = [20.0] * len(CLUSTER_FEATURES)
    box = (100.0, 50.0, 200.0, 120.0)
    detections = [
        Detection(box=box, score=0.9, source="stereo", features=tuple(features)) for _ in range(2)
    ]
    layout = types.SimpleNamespace(cloud=types.SimpleNamespace(image_shape=(375, 1242)))
    skipped = [(0, "no stereo points"), (1, REJECTED_BY_VERIFIER + "p(vehicle) 0.1 < 0.3")]
    reconstructor = Reconstructor(config, model=load_shape_model())
    out, observations, moved = reconstructor.correct_boxes(layout, detections, [], [], skipped)
    assert out[0].box == (103.0, 49.0, 198.0, 116.0)  # by hand: box + (3, -1, -2, -4)
    assert out[1].box == box
    assert observations == [] and moved is False
