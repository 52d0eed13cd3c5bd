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


def _areas_and_normals(model):
    v, f = model.vertices, model.faces
    n = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    area = np.linalg.norm(n, axis=1) / 2
    return area, n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


@pytest.mark.parametrize("seed", [0, 12345, 2026])
def test_every_template_vehicle_has_its_glass_and_lights(seed):
    """The topology's parts: each exemplar of the family has a windscreen (glass facing forward),
    a rear window (facing back), side windows, head and tail lights, and its labels are mirror
    symmetric; under the geometric rules some had no windscreen or no rear window (the rear
    window of template-sedan-13 of seed 12345 was all paint)."""
    from vehrecon_jax.render.scene import PART_LIGHT
    from vehrecon_jax.shape.topology import FACES, MIRROR
    from vehrecon_jax.synth.frame import light_faces_at_rear
    from vehrecon_jax.synth.vehicles import template_vehicle_library

    faces = np.asarray(FACES)
    # the mirror image of a face: the face with the mirrored vertex set
    by_set = {frozenset(face): k for k, face in enumerate(faces.tolist())}
    mirror_face = np.array([by_set[frozenset(MIRROR[face].tolist())] for face in faces])
    for model in template_vehicle_library(seed, parts="topology"):
        area, n = _areas_and_normals(model)
        glass, light = model.part == PART_WINDOW, model.part == PART_LIGHT
        tail = light_faces_at_rear(model)
        assert area[glass & (n[:, 0] > 0.3)].sum() > 0.5, model.name  # windscreen, m^2
        assert area[glass & (n[:, 0] < -0.3)].sum() > 0.3, model.name  # rear window
        assert area[glass & (np.abs(n[:, 1]) > 0.5)].sum() > 1.0, model.name  # side windows
        assert area[light & ~tail].sum() > 0.05 and area[tail].sum() > 0.05, model.name
        np.testing.assert_array_equal(model.part, model.part[mirror_face], err_msg=model.name)


def test_template_parts_by_hand():
    """Quad (i, j) of the topology is faces 2 (10 i + j) and 2 (10 i + j) + 1: the windscreen's
    left top quad (cowl -> roof_front, top.left -> top.centre) and the left head light (front_face
    -> front_bumper, low.left -> belt.left); a roof quad and a door quad are body."""
    from vehrecon_jax.render.scene import PART_LIGHT
    from vehrecon_jax.shape.templates import template_exemplars
    from vehrecon_jax.synth.vehicles import template_parts

    keypoints, _ = template_exemplars(0)
    part = template_parts(np.asarray(keypoints[0], np.float64))
    for (i, j), label in {
        (4, 4): PART_WINDOW,  # windscreen
        (7, 5): PART_WINDOW,  # rear window, right half
        (5, 3): PART_WINDOW,  # side window, left
        (0, 2): PART_LIGHT,  # head light, left
        (10, 7): PART_LIGHT,  # tail light, right
        (5, 4): PART_BODY,  # roof
        (8, 4): PART_BODY,  # trunk lid
    }.items():
        q = 10 * i + j
        assert part[2 * q] == part[2 * q + 1] == label, (i, j)


def test_geometric_template_parts_stay_the_default_and_miss_panes():
    """The default ("geometric", what the shipped CNN was trained on) is unchanged, with the
    defect it has: template-sedan-13 of the demo's family has no rear window; other parts values
    are refused."""
    from vehrecon_jax.synth.vehicles import template_vehicle_library

    default = {m.name: m for m in template_vehicle_library(12345)}
    geometric = {m.name: m for m in template_vehicle_library(12345, parts="geometric")}
    topology = {m.name: m for m in template_vehicle_library(12345, parts="topology")}
    for name, model in default.items():
        np.testing.assert_array_equal(model.part, label_parts(model.vertices, model.faces))
        np.testing.assert_array_equal(model.part, geometric[name].part)
        np.testing.assert_array_equal(model.vertices, topology[name].vertices)
    area, n = _areas_and_normals(default["template-sedan-13"])
    rear_glass = (default["template-sedan-13"].part == PART_WINDOW) & (n[:, 0] < -0.3)
    assert area[rear_glass].sum() == 0.0
    with pytest.raises(ValueError, match="template parts"):
        template_vehicle_library(0, parts="painted")
