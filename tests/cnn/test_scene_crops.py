"""Scene crops: boxes from the instance masks, targets against a ray caster, determinism."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import trimesh
from hypothesis import given, settings
from hypothesis import strategies as st

from vehrecon_jax.cnn.crops import crop_and_resize, image_to_crop, pixel_range_box
from vehrecon_jax.cnn.scene_crops import (
    SHARD_KEYS,
    UNKNOWN_TYPE,
    SceneCropSettings,
    frame_crops,
    stack_crops,
    type_index,
    type_masks,
)
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth, viewpoint_azimuth_numpy
from vehrecon_jax.render.rasterizer import project_points
from vehrecon_jax.shape import topology as topo
from vehrecon_jax.shape.templates import template_keypoints
from vehrecon_jax.synth.frame import TRAINING_LOOK, make_frame, vehicle_vertices_in_camera
from vehrecon_jax.synth.labels import frame_labels
from vehrecon_jax.synth.vehicles import VehicleModel, label_parts

TYPES = ("compact", "sedan", "SUV")


def _topology_vehicle(name, dims, type_name) -> VehicleModel:
    """A vehicle whose mesh is the shape topology's surface over template keypoints, so that
    its keypoints are exactly mesh vertices (the visibility oracle below needs that)."""
    keypoints = np.asarray(template_keypoints(*dims, type_name), np.float64)
    faces = np.asarray(topo.FACES, np.int64)
    return VehicleModel(name, type_name, keypoints, faces, label_parts(keypoints, faces))


LIBRARY = [
    _topology_vehicle("t-compact", (3.8, 1.7, 1.5), "compact"),
    _topology_vehicle("t-sedan", (4.6, 1.8, 1.45), "sedan"),
    _topology_vehicle("t-suv", (4.7, 1.9, 1.75), "SUV"),
]
SETTINGS = SceneCropSettings(crop_size=32, min_vehicles=6, max_vehicles=8, jpeg_probability=0.0)


def keypoints_of(model):
    return model.vertices


@pytest.fixture(scope="module")
def frames():
    """(index, frame as frame_crops renders it, its crops) for three frames."""
    out = []
    for index in range(3):
        crops = frame_crops(index, 7, LIBRARY, keypoints_of, TYPES, SETTINGS)
        rng = np.random.default_rng([7, index])
        frame = make_frame(rng, LIBRARY, SETTINGS.synth_config(), TRAINING_LOOK)
        out.append((index, frame, crops))
    return out


def test_frames_give_crops_of_every_kind(frames):
    crops = [c for _, _, cs in frames for c in cs]
    assert len(crops) >= 8
    batch = stack_crops(crops, SETTINGS.crop_size)
    assert set(batch) == set(SHARD_KEYS)
    assert batch["images"].shape == (len(crops), 32, 32, 3) and batch["images"].dtype == np.uint8
    assert batch["wireframe"].shape == (len(crops), 32, 32, 4)
    assert batch["keypoints"].shape == (len(crops), len(topo.APPEARANCE), 2)
    assert batch["wireframe"].max() > 200 and batch["keypoint_visible"].any()
    assert np.all(batch["occlusion_level"] <= SETTINGS.max_occlusion_level)
    assert np.all(batch["box_wh"][:, 1] >= SETTINGS.min_box_height_px)
    assert set(batch["type"]) <= {0, 1, 2}


def labelled_boxes(frame):
    """(vehicle, box) of every vehicle that should give a crop, in vehicle order. Box oracle:
    the extent of the vehicle's pixels in the instance image (not the labels' boxes)."""
    _, records = frame_labels(frame, SETTINGS.synth_config().intrinsics)
    instance = frame.view_left.instance
    out = []
    for k, vehicle in enumerate(frame.vehicles):
        rows, cols = np.nonzero(instance == k + 1)
        vis, row = records[k][0], records[k][1]
        if row is None or vis.occlusion_level > SETTINGS.max_occlusion_level:
            continue
        if rows.max() + 1 - rows.min() < SETTINGS.min_box_height_px:
            continue
        out.append(
            (vehicle, pixel_range_box(cols.min(), rows.min(), cols.max() + 1, rows.max() + 1))
        )
    return out


def test_crops_are_the_visible_silhouette_boxes_of_the_frame(frames):
    for _, frame, crops in frames:
        expected = labelled_boxes(frame)
        assert len(expected) == len(crops)
        for (_, box), crop in zip(expected, crops, strict=True):
            np.testing.assert_array_equal(
                crop["images"], crop_and_resize(frame.left, box, SETTINGS.crop_size)
            )
            np.testing.assert_allclose(crop["box_wh"], [box[2] - box[0], box[3] - box[1]])


def test_keypoint_and_viewpoint_targets_follow_the_true_pose(frames):
    size = SETTINGS.crop_size
    intrinsics = SETTINGS.synth_config().intrinsics
    for _, frame, crops in frames:
        for (vehicle, box), crop in zip(labelled_boxes(frame), crops, strict=True):
            points = vehicle_vertices_in_camera(
                frame.ground, vehicle.placement, vehicle.model.vertices
            )[topo.APPEARANCE]
            uv = project_points(points, intrinsics)
            expected = (image_to_crop(uv, box, size) + 0.5) / size
            np.testing.assert_allclose(crop["keypoints"], expected, rtol=0, atol=1e-5)
            truth = viewpoint_azimuth(
                np.float32(vehicle.placement.translation), np.float32(vehicle.placement.heading)
            )
            error = (float(crop["viewpoint"]) - float(truth) + np.pi) % (2 * np.pi) - np.pi
            assert abs(error) < 1e-5
            assert crop["type"] == TYPES.index(vehicle.model.fine_type)


def test_visible_keypoints_are_the_first_surface_along_their_ray(frames):
    """Visibility oracle independent of the z-buffer: trimesh ray casts against every vehicle
    of the frame. A keypoint marked visible has (but for grazing rays) no vehicle surface more
    than 0.15 m + 1 % in front of it; most keypoints marked hidden (inside the box) do (the
    rest hide behind the scene: trees, kerbs, buildings)."""
    hidden_and_occluded, hidden, wrongly_visible, n_visible = 0, 0, 0, 0
    for _, frame, crops in frames:
        meshes = trimesh.util.concatenate(
            [trimesh.Trimesh(v.vertices_c, v.model.faces, process=False) for v in frame.vehicles]
        )
        caster = trimesh.ray.ray_triangle.RayMeshIntersector(meshes)
        for (vehicle, _), crop in zip(labelled_boxes(frame), crops, strict=True):
            points = vehicle_vertices_in_camera(
                frame.ground, vehicle.placement, keypoints_of(vehicle.model)
            )[topo.APPEARANCE]
            distance = np.linalg.norm(points, axis=1)
            locations, ray_index, _ = caster.intersects_location(
                np.zeros_like(points), points / distance[:, None], multiple_hits=True
            )
            first = np.full(len(points), np.inf)
            np.minimum.at(first, ray_index, np.linalg.norm(locations, axis=1))
            occluded = first < distance - (0.15 + 0.01 * distance)
            visible = crop["keypoint_visible"]
            wrongly_visible += int(np.sum(visible & occluded))
            n_visible += int(visible.sum())
            inside = np.all((crop["keypoints"] >= 0) & (crop["keypoints"] <= 1), axis=1)
            hidden += int(np.sum(~visible & inside))
            hidden_and_occluded += int(np.sum(~visible & inside & occluded))
    # measured on these frames: 1 of 199 visible (a 3x3 z-buffer neighbourhood: 27 of 232)
    assert n_visible > 100 and wrongly_visible <= 0.02 * n_visible, (wrongly_visible, n_visible)
    assert hidden > 20 and hidden_and_occluded >= 0.8 * hidden, (hidden, hidden_and_occluded)


def test_frame_crops_are_a_function_of_seed_and_index_alone():
    a = frame_crops(1, 7, LIBRARY, keypoints_of, TYPES, SETTINGS)
    frame_crops(2, 7, LIBRARY, keypoints_of, TYPES, SETTINGS)  # another frame in between
    b = frame_crops(1, 7, LIBRARY, keypoints_of, TYPES, SETTINGS)
    assert len(a) == len(b) > 0
    for x, y in zip(a, b, strict=True):
        for key in SHARD_KEYS:
            np.testing.assert_array_equal(x[key], y[key])
    c = frame_crops(1, 8, LIBRARY, keypoints_of, TYPES, SETTINGS)
    assert len(c) != len(a) or not np.array_equal(c[0]["images"], a[0]["images"])


def test_a_mesh_type_outside_the_network_types_is_the_unknown_type():
    crops = frame_crops(0, 7, LIBRARY, keypoints_of, ("compact", "sedan"), SETTINGS)
    full = frame_crops(0, 7, LIBRARY, keypoints_of, TYPES, SETTINGS)
    got = np.array([c["type"] for c in crops])
    want = np.array([c["type"] for c in full])
    np.testing.assert_array_equal(got, np.where(want == 2, UNKNOWN_TYPE, want))
    assert np.any(got == UNKNOWN_TYPE) and np.any(got >= 0)


def test_type_index_and_masks_by_hand():
    assert type_index("SUV", TYPES) == 2 and type_index("sports", TYPES) == UNKNOWN_TYPE
    masks = type_masks(np.array([1, UNKNOWN_TYPE, 0]), 3)
    np.testing.assert_array_equal(
        masks, [[False, True, False], [True, True, True], [True, False, False]]
    )


def test_jpeg_recompression_changes_the_crops_only_by_compression():
    jpeg = dataclasses.replace(SETTINGS, jpeg_probability=1.0, jpeg_quality=(40, 40))
    plain = frame_crops(0, 7, LIBRARY, keypoints_of, TYPES, SETTINGS)
    coded = frame_crops(0, 7, LIBRARY, keypoints_of, TYPES, jpeg)
    assert len(plain) == len(coded)
    diff = [
        np.abs(p["images"].astype(int) - c["images"].astype(int)).mean()
        for p, c in zip(plain, coded, strict=True)
    ]
    assert 0 < np.mean(diff) < 12
    for p, c in zip(plain, coded, strict=True):
        np.testing.assert_array_equal(p["keypoints"], c["keypoints"])


@settings(max_examples=50, deadline=None)
@given(
    st.floats(-60, 60),
    st.floats(-60, 60),
    st.floats(-np.pi, np.pi, exclude_max=True),
)
def test_numpy_viewpoint_agrees_with_the_jax_convention(x, y, heading):
    t = np.array([x, y])
    expected = float(viewpoint_azimuth(np.float32(t), np.float32(heading)))
    got = float(viewpoint_azimuth_numpy(t, heading))
    difference = abs((got - expected + np.pi) % (2 * np.pi) - np.pi)
    assert difference < 1e-5


def test_box_jitter_moves_boxes_not_frames(frames):
    """With ``box_jitter`` the frames and the vehicles cropped are those without it; about the
    requested share of crops is cut at a moved box, inside the image, and every target follows
    that box: the viewpoint and type stay, keypoints move by the box's own affine map."""
    jittered = dataclasses.replace(SETTINGS, box_jitter=0.15, box_jitter_probability=0.5)
    moved = same = 0
    for index, _frame, crops in frames:
        other = frame_crops(index, 7, LIBRARY, keypoints_of, TYPES, jittered)
        assert len(other) == len(crops)
        for a, b in zip(crops, other, strict=True):
            for key in ("viewpoint", "type", "distance_m", "truncation", "occlusion_level"):
                np.testing.assert_array_equal(a[key], b[key])
            if np.array_equal(a["box_wh"], b["box_wh"]):
                same += 1
                np.testing.assert_array_equal(a["images"], b["images"])
                np.testing.assert_array_equal(a["keypoints"], b["keypoints"])
                continue
            moved += 1
            # keypoint x in [0, 1] crop units: x_b w_b + x0_b = x_a w_a + x0_a (the same image u)
            scale = a["box_wh"] / b["box_wh"]
            fit = np.polyfit(a["keypoints"][:, 0], b["keypoints"][:, 0], 1)
            np.testing.assert_allclose(fit[0], scale[0], rtol=1e-4)
            fit = np.polyfit(a["keypoints"][:, 1], b["keypoints"][:, 1], 1)
            np.testing.assert_allclose(fit[0], scale[1], rtol=1e-4)
            # a keypoint outside the moved box is not visible
            inside = np.all((b["keypoints"] >= 0) & (b["keypoints"] <= 1), axis=1)
            assert not np.any(b["keypoint_visible"] & ~inside)
    assert moved >= 3 and same >= 3
    # same settings, same crops (the jitter's own generator is seeded by seed and frame)
    again = frame_crops(0, 7, LIBRARY, keypoints_of, TYPES, jittered)
    first = frame_crops(0, 7, LIBRARY, keypoints_of, TYPES, jittered)
    for a, b in zip(again, first, strict=True):
        np.testing.assert_array_equal(a["images"], b["images"])


def test_box_jitter_clipped_to_the_image():
    from vehrecon_jax.cnn.scene_crops import _jittered_label_box

    settings = dataclasses.replace(SETTINGS, box_jitter=5.0, box_jitter_probability=1.0)
    rng = np.random.default_rng(0)
    for _ in range(200):
        box = _jittered_label_box(np.array([-0.5, 10.5, 30.5, 40.5]), rng, settings, 100, 60)
        assert box[0] >= -0.5 and box[2] <= 99.5 and box[1] >= -0.5 and box[3] <= 59.5
        assert box[2] - box[0] >= 1 and box[3] - box[1] >= 1


@pytest.mark.parametrize(
    "field, value",
    [
        ("box_jitter", -0.1),
        ("box_jitter", float("nan")),
        ("box_jitter_probability", 1.5),
        ("template_parts", "painted"),
    ],
)
def test_box_jitter_settings_checked(field, value):
    with pytest.raises(ValueError, match=field):
        SceneCropSettings(**{field: value})


def test_check_crop_folder_names_the_folder_and_whose_types(tmp_path):
    from vehrecon_jax.cnn.scene_crops import check_crop_folder
    from vehrecon_jax.errors import InputError

    manifest = {"type_names": ["compact", "sedan"]}
    images = np.zeros((2, 32, 32, 3), np.uint8)
    check_crop_folder(tmp_path, manifest, images, ("compact", "sedan"), 32, "the weights'")
    check_crop_folder(tmp_path, manifest, images, None, 32, "the weights'")  # types not checked
    with pytest.raises(InputError, match=r"manifest.json.*differ from the weights' \('sedan',\)"):
        check_crop_folder(tmp_path, manifest, images, ("sedan",), 32, "the weights'")
    with pytest.raises(InputError, match="shape model's.*render with --asm"):
        check_crop_folder(
            tmp_path, manifest, images, (), 32, "the shape model's", " (render with --asm)"
        )
    with pytest.raises(InputError, match="crops are 32 px, the network's input 64"):
        check_crop_folder(tmp_path, manifest, images, None, 64, "the weights'")


def test_turn_around_gives_each_crop_its_twin_from_the_other_end(frames):
    """``turn_around``: the same frames, each vehicle turned round in place, so a frame whose
    labelled vehicles are the same gives crops whose viewpoints differ by pi and whose boxes are
    about the same (the same footprint; box meshes are only nearly symmetric front to back)."""
    turned = dataclasses.replace(SETTINGS, turn_around=True)
    assert turned.synth_config().turn_around and not SETTINGS.synth_config().turn_around
    compared = 0
    for index, _frame, crops in frames:
        other = frame_crops(index, 7, LIBRARY, keypoints_of, TYPES, turned)
        if len(other) != len(crops):  # a vehicle's visibility changed with its turn
            continue
        for a, b in zip(crops, other, strict=True):
            np.testing.assert_array_equal(a["distance_m"], b["distance_m"])
            np.testing.assert_array_equal(a["type"], b["type"])
            difference = (float(b["viewpoint"]) - float(a["viewpoint"])) % (2 * np.pi)
            np.testing.assert_allclose(difference, np.pi, atol=1e-4)
            assert np.all(np.abs(a["box_wh"] - b["box_wh"]) <= 0.25 * a["box_wh"] + 2)
            compared += 1
    assert compared >= 6
