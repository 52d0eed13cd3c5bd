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
