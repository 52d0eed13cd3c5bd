from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.cnn.training_data import (
    RenderSettings,
    face_parts,
    render_dataset,
    render_sample,
    template_vehicles,
)
from vehrecon_jax.render.scene import PART_LIGHT, PART_WINDOW
from vehrecon_jax.shape import topology as topo

SETTINGS = RenderSettings(crop_size=48)


@pytest.fixture(scope="module")
def vehicles():
    return template_vehicles(0)


def test_face_parts_have_glass_and_lights():
    parts = face_parts()
    assert np.sum(parts == PART_WINDOW) >= 8 and np.sum(parts == PART_LIGHT) >= 4


def _sample_at(vehicles, viewpoint_deg):
    points, types, _ = vehicles
    for seed in range(20):
        sample = render_sample(
            points[0],
            int(types[0]),
            np.random.default_rng(seed),
            SETTINGS,
            viewpoint=np.deg2rad(viewpoint_deg),
        )
        if sample is not None:
            return sample
    raise AssertionError("no sample rendered")


def test_front_view_sees_headlights_not_tail_lights(vehicles):
    sample = _sample_at(vehicles, 0.0)
    names = topo.APPEARANCE_NAMES
    visible = dict(zip(names, sample.keypoint_visible, strict=True))
    assert visible["front_bumper.belt.left"] and visible["front_bumper.belt.right"]
    assert not visible["rear_face.belt.left"] and not visible["rear_face.belt.right"]
    # The front wireframe map carries most of the mass (of the back only the roof's rear edge,
    # seen over the roof, can show).
    mass = sample.wireframe.reshape(-1, 4).astype(float).sum(axis=0)
    assert sample.wireframe[..., 0].max() > 200 and mass[0] > 3 * mass[1]
    assert abs(sample.viewpoint) < 1e-9


def test_left_view_sees_left_wheels(vehicles):
    sample = _sample_at(vehicles, 90.0)
    visible = dict(zip(topo.APPEARANCE_NAMES, sample.keypoint_visible, strict=True))
    assert visible["wheel.front.left"] and visible["wheel.back.left"]
    assert not visible["wheel.front.right"] and not visible["wheel.back.right"]
    mass = sample.wireframe.reshape(-1, 4).astype(float).sum(axis=0)
    assert sample.wireframe[..., 2].max() > 200 and mass[2] > 3 * mass[3]
    # The car fills its box: visible keypoints lie inside the crop.
    kp = sample.keypoints[sample.keypoint_visible]
    assert np.all((kp >= -0.01) & (kp <= 1.01))


def test_render_dataset_layout(vehicles):
    points, types, names = vehicles
    data = render_dataset(points, types, 2, seed=3, settings=SETTINGS, progress=False)
    assert data["images"].shape == (2, 48, 48, 3) and data["images"].dtype == np.uint8
    assert data["wireframe"].shape == (2, 48, 48, 4)
    assert data["keypoints"].shape == (2, 36, 2) and data["keypoint_visible"].dtype == bool
    assert np.all((data["viewpoint"] >= 0) & (data["viewpoint"] < 2 * np.pi))
    assert set(data["type"]) <= set(range(len(names)))
