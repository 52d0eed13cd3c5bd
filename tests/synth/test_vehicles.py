"""Vehicle meshes for rendering: part labels, CAD library through the shape package."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.errors import InputError
from vehrecon_jax.render.scene import PART_BODY, PART_WHEEL, PART_WINDOW
from vehrecon_jax.synth.vehicles import box_vehicle, label_parts, load_vehicle_library


def test_part_labels_follow_the_geometry():
    model = box_vehicle(4.3, 1.75, 1.45)
    centroid = model.vertices[model.faces].mean(axis=1)
    part = label_parts(model.vertices, model.faces)
    assert set(np.unique(part)) <= {PART_BODY, PART_WINDOW, PART_WHEEL, 4}
    assert np.all(part[centroid[:, 2] < 0.05] == PART_WHEEL)  # underbody
    assert np.all(centroid[part == PART_WINDOW, 2] > 0.6 * 1.45)
    assert (part == PART_WINDOW).any() and (part == PART_BODY).any()


def test_box_vehicle_is_in_v():
    model = box_vehicle(4.0, 1.8, 1.5)
    lo, hi = model.vertices.min(axis=0), model.vertices.max(axis=0)
    np.testing.assert_allclose(lo, [-2.0, -0.9, 0.0], atol=1e-9)
    np.testing.assert_allclose(hi, [2.0, 0.9, 1.5], atol=1e-9)
    assert model.dimensions == pytest.approx((4.0, 1.8, 1.5))
    assert model.kitti_type == "Car"


def test_missing_cad_folder_is_an_input_error(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_vehicle_library([tmp_path / "nope"])
    with pytest.raises(InputError, match="no CAD models"):
        load_vehicle_library([tmp_path])


@pytest.mark.shared
def test_gazebo_library_types(shared_data):
    library = load_vehicle_library([shared_data / "cad" / "gazebo"])
    kinds = {m.name.split("/")[-1]: m.kitti_type for m in library}
    assert kinds["ambulance"] == "Van" and kinds["pickup"] == "Truck"
    assert kinds["hatchback"] == "Car"
    for model in library:
        lo = model.vertices.min(axis=0)
        assert abs(lo[2]) < 1e-6  # stands on z = 0
        assert (model.part == PART_WHEEL).any() and (model.part == PART_WINDOW).any()
