"""End-to-end ground truth of rendered frames (box stand-ins; no shared data needed): the KITTI
format check, boxes = mask bounding boxes, and the ray-cast silhouette of every unoccluded
vehicle against its instance mask."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.synth.check import check_dataset
from vehrecon_jax.synth.frame import SynthConfig, make_frame
from vehrecon_jax.synth.labels import frame_labels
from vehrecon_jax.synth.vehicles import box_vehicle
from vehrecon_jax.synth.writer import make_folders, write_frame

LIBRARY = [
    box_vehicle(4.3, 1.75, 1.45, "box-sedan"),
    box_vehicle(3.7, 1.65, 1.50, "box-compact"),
    box_vehicle(4.9, 1.9, 1.9, "box-suv"),
]


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    root = tmp_path_factory.mktemp("synth")
    training = make_folders(root)
    config = SynthConfig(min_vehicles=4, max_vehicles=6)
    frames = []
    for index in range(2):
        frame = make_frame(np.random.default_rng([3, index]), LIBRARY, config)
        labels, records = frame_labels(frame, config.intrinsics)
        write_frame(
            training,
            f"{index:06d}",
            frame,
            labels,
            records,
            config.intrinsics,
            keypoints_of=lambda model: model.vertices[:7],  # stand-in "keypoints": mesh vertices
        )
        frames.append((frame, labels, records))
    return root, frames


def test_frames_pass_the_format_check_and_masks_match_ray_cast_meshes(rendered):
    root, frames = rendered
    meshes = {m.name: (m.vertices, m.faces) for m in LIBRARY}
    report = check_dataset(root, meshes, iou_max_pixels=8000)  # ray casting is slow
    assert report.ok, report.problems[:5]
    assert report.frames == 2 and report.labels >= 4
    assert len(report.iou) >= 3  # some unoccluded, untruncated vehicles were checked
    assert min(iou for *_, iou in report.iou) > 0.98


def test_reader_sees_the_kitti_layout(rendered):
    root, frames = rendered
    dataset = KittiDataset(root)
    assert dataset.frame_ids() == ["000000", "000001"]
    frame = dataset.frame("000001")
    left, right = frame.load_stereo()
    assert left.shape == (375, 1242, 3)
    calib = frame.load_calib()
    assert calib.rig.fx == pytest.approx(721.5377)
    assert calib.rig.baseline == pytest.approx(0.5327)
    points = frame.load_velodyne()
    assert points.shape[1] == 4 and len(points) > 10000
    # LiDAR returns lie on rendered surfaces: projected into the left image, their depth agrees
    # with the rendered depth map wherever both see the same surface
    synth_frame = frames[1][0]
    cam = calib.velodyne_to_cam0(points) + calib.rig.offset
    front = cam[:, 2] > 2
    u = np.round(721.5377 * cam[front, 0] / cam[front, 2] + 609.5593).astype(int)
    v = np.round(721.5377 * cam[front, 1] / cam[front, 2] + 172.854).astype(int)
    inside = (u >= 0) & (u < 1242) & (v >= 0) & (v < 375)
    rendered_depth = synth_frame.view_left.depth[v[inside], u[inside]]
    lidar_depth = cam[front][inside, 2]
    agree = np.abs(rendered_depth - lidar_depth) < 0.1 + 0.01 * lidar_depth
    assert agree.mean() > 0.9  # the rest: silhouettes seen from the two mounting points


def test_labels_follow_the_visibility(rendered):
    _, frames = rendered
    for frame, labels, records in frames:
        for index, (vis, row, *_rest) in enumerate(records):
            if row is None:
                assert vis.visible_pixels < 20
                continue
            label = labels[row]
            assert label.occluded == vis.occlusion_level
            expected = int(np.searchsorted((0.05, 0.4, 0.8), vis.occluded_fraction, side="right"))
            assert label.occluded == expected
            full = frame.view_left.coverage[index]
            visible = frame.view_left.instance == index + 1
            assert np.all(full[visible])  # visible pixels are part of the full projection
            # a vehicle touching the image border is truncated, one well inside is not
            x1, y1, x2, y2 = label.bbox
            if 5 < x1 and x2 < 1236 and 5 < y1 and y2 < 369:
                assert label.truncated == 0.0
            if label.truncated > 0:
                assert x1 == 0 or x2 == 1241 or y1 == 0 or y2 == 374


def test_keypoints_extra_is_the_vehicle_pose_applied_to_v(rendered):
    import json

    root, frames = rendered
    frame = frames[0][0]
    document = json.loads((root / "training" / "vehicles" / "000000.json").read_text())
    for vehicle, entry in zip(frame.vehicles, document["vehicles"], strict=True):
        np.testing.assert_allclose(entry["keypoints_v"], vehicle.model.vertices[:7], atol=1e-5)
        expected = vehicle.vertices_c[:7] - frame.rig.offset
        np.testing.assert_allclose(entry["keypoints_cam0"], expected, atol=1e-5)


def test_same_seed_same_frame():
    config = SynthConfig(
        lidar=False, max_vehicles=2, width=400, height=150, focal=240.0, cx=199.5, cy=70.0
    )
    a = make_frame(np.random.default_rng([11, 0]), LIBRARY, config)
    b = make_frame(np.random.default_rng([11, 0]), LIBRARY, config)
    np.testing.assert_array_equal(a.left, b.left)
    np.testing.assert_array_equal(a.view_right.instance, b.view_right.instance)


def test_the_silhouette_check_detects_a_pose_error(rendered):
    import json

    from vehrecon_jax.synth.check import ray_cast_silhouette, vehicle_vertices

    root, frames = rendered
    frame = frames[0][0]
    document = json.loads((root / "training" / "vehicles" / "000000.json").read_text())
    # the largest untruncated vehicle below 6000 pixels (ray casting is slow)
    entry = max(
        document["vehicles"],
        key=lambda e: e["visible_pixels"] * (e["truncation"] == 0) * (e["visible_pixels"] < 6000),
    )
    model = next(m for m in LIBRARY if m.name == entry["cad_model"])
    mask = frame.view_left.instance == entry["instance"]
    rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
    region = (cols[0] - 3, rows[0] - 3, cols[-1] + 3, rows[-1] + 3)
    ours = mask[region[1] : region[3] + 1, region[0] : region[2] + 1]
    ious = []
    for shift in (0.0, 0.05):  # 5 cm sideways is a visible error
        moved = dict(
            entry, translation_g=[entry["translation_g"][0], entry["translation_g"][1] + shift]
        )
        cast = ray_cast_silhouette(
            vehicle_vertices(moved, document, model.vertices), model.faces, frame.calib, region
        )
        ious.append((cast & ours).sum() / (cast | ours).sum())
    coverage = frame.view_left.coverage[entry["instance"] - 1]
    assert ious[0] > 0.98 or not np.array_equal(coverage, mask)  # exact unless occluded
    assert ious[1] < ious[0] - 0.01


def _rear_light_faces(frame):
    """(F,) bool over the packed scene's faces: the vehicles' tail-light faces."""
    from vehrecon_jax.synth.frame import light_faces_at_rear

    packed = frame.packed
    rear = np.zeros(len(packed.face_instance), dtype=bool)
    for instance, vehicle in enumerate(frame.vehicles, start=1):
        # A vehicle's faces are packed in its mesh's order.
        rear[packed.face_instance == instance] = light_faces_at_rear(vehicle.model)
    return rear


def test_tail_lights_are_red_and_head_lights_clear_and_the_scene_is_otherwise_the_seeds():
    from vehrecon_jax.render.scene import PART_LIGHT

    small = dict(lidar=False, max_vehicles=3, width=400, height=150, focal=240.0, cx=199.5, cy=70.0)
    real = make_frame(
        np.random.default_rng([5, 2]), LIBRARY, SynthConfig(**small, light_layout="front_rear")
    )
    legacy = make_frame(np.random.default_rng([5, 2]), LIBRARY, SynthConfig(**small))
    np.testing.assert_array_equal(real.view_left.instance, legacy.view_left.instance)
    np.testing.assert_array_equal(real.view_left.depth, legacy.view_left.depth)
    assert [v.placement for v in real.vehicles] == [v.placement for v in legacy.vehicles]
    rear = _rear_light_faces(real)
    for frame in (real, legacy):
        packed = frame.packed
        for instance in range(1, len(frame.vehicles) + 1):
            lights = (packed.face_instance == instance) & (packed.face_part == PART_LIGHT)
            head = packed.colour[packed.face_material[lights & ~rear]]
            tail = packed.colour[packed.face_material[lights & rear]]
            assert len(head) and len(tail)
            if frame is real:
                # Red: the red channel over 4x the green one; clear: channels within 20 %.
                assert np.all(tail[:, 0] > 4 * tail[:, 1]), tail
                assert np.all(head.min(axis=1) > 0.8 * head.max(axis=1)), head
            else:  # one colour for all of a vehicle's lights
                np.testing.assert_array_equal(tail, np.broadcast_to(head[0], tail.shape))
                np.testing.assert_array_equal(head, np.broadcast_to(head[0], head.shape))
    # And the pixels (seed [5, 2] shows both ends of some vehicle): tail lights render red.
    view = real.view_left
    visible = (view.part == PART_LIGHT) & (view.face >= 0)
    rear_pixels = visible & rear[np.maximum(view.face, 0)]
    head_pixels = visible & ~rear[np.maximum(view.face, 0)]
    assert rear_pixels.sum() >= 5 and head_pixels.sum() >= 5
    red = view.radiance[rear_pixels].mean(axis=0)
    clear = view.radiance[head_pixels].mean(axis=0)
    assert red[0] > 2 * red[1], red
    assert clear[1] > 0.6 * clear[0], clear


def test_light_layout_is_checked():
    with pytest.raises(ValueError, match="light_layout"):
        SynthConfig(light_layout="blue")


def test_turned_round_adds_pi_and_wraps():
    from vehrecon_jax.synth.frame import turned_round
    from vehrecon_jax.synth.layout import Placement

    for heading, expected in ((0.0, np.pi), (0.5, 0.5 - np.pi), (-2.0, np.pi - 2.0), (np.pi, 0.0)):
        turned = turned_round(Placement(2, "parked_right", (10.0, -3.0), heading))
        assert turned.model == 2 and turned.role == "parked_right"
        assert turned.translation == (10.0, -3.0)
        np.testing.assert_allclose(turned.heading, expected, atol=1e-12)
        assert -np.pi < turned.heading <= np.pi


def test_turn_around_shows_the_same_vehicles_from_their_other_end():
    """Same seed with and without ``turn_around``: the same street, models, places and paint, each
    heading + pi, and the pictures differ only where vehicles are (the scene behind is the
    seed's): the turn happens after the layout and draws nothing."""
    small = dict(lidar=False, max_vehicles=4, width=400, height=150, focal=240.0, cx=199.5, cy=70.0)
    plain = make_frame(np.random.default_rng([5, 2]), LIBRARY, SynthConfig(**small))
    turned = make_frame(
        np.random.default_rng([5, 2]), LIBRARY, SynthConfig(**small, turn_around=True)
    )
    assert turned.street == plain.street and len(turned.vehicles) == len(plain.vehicles) > 1
    for a, b in zip(plain.vehicles, turned.vehicles, strict=True):
        assert a.model.name == b.model.name and a.paint == b.paint
        assert a.placement.translation == b.placement.translation
        difference = (b.placement.heading - a.placement.heading) % (2 * np.pi)
        np.testing.assert_allclose(difference, np.pi, atol=1e-9)
        # a half turn about the vertical through the placement: each vertex and its turned self
        # have their midpoint on that vertical (in G: x, y = the translation)
        rotation, origin = np.asarray(plain.ground.rotation), np.asarray(plain.ground.origin)
        midpoints_g = ((a.vertices_c + b.vertices_c) / 2 - origin) @ rotation
        np.testing.assert_allclose(midpoints_g[:, :2] - a.placement.translation, 0.0, atol=1e-6)
    background = (plain.view_left.instance == 0) & (turned.view_left.instance == 0)
    assert background.mean() > 0.5
    np.testing.assert_array_equal(
        plain.view_left.depth[background], turned.view_left.depth[background]
    )
    # the look's draws (sun, exposure, noise) are the seed's: the background's pixels are
    # the same but where the vehicles' shadows moved
    same = np.all(plain.left[background] == turned.left[background], axis=-1)
    assert same.mean() > 0.8, same.mean()
    vehicle = plain.view_left.instance > 0
    assert not np.array_equal(plain.left[vehicle], turned.left[vehicle])
