from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.stereo.synthetic_scene import CAMERA_HEIGHT, RIG, Box, car, render
from vehrecon_jax.config import DetectConfig
from vehrecon_jax.data.kitti import Label, read_calib, read_labels
from vehrecon_jax.detect.detection import mask_box
from vehrecon_jax.detect.from_labels import detections_from_labels, points_in_label_box
from vehrecon_jax.errors import InputError
from vehrecon_jax.stereo.pointcloud import point_cloud_from_disparity


def label_of(box: Box, kind="Car", bbox=None) -> Label:
    """KITTI label of an axis-aligned box whose length runs along z_C: rotation_y = -pi/2
    (the forward axis (cos ry, 0, -sin ry) = (0, 0, 1))."""
    x, y, z = (np.mean(box.x), box.y[1], np.mean(box.z))
    dims = (box.y[1] - box.y[0], box.x[1] - box.x[0], box.z[1] - box.z[0])
    return Label(kind, 0.0, 0, 0.0, bbox or (0, 0, 1, 1), dims, (x, y, z), -np.pi / 2)


def test_points_in_label_box_follows_the_devkit_convention():
    box = car(2.0, 12.0)
    label = label_of(box)
    points = np.array([[2.0, 1.0, 12.0], [2.0, 1.0, 14.0], [2.0, 1.0, 14.25], [2.95, 1.0, 12.0]])
    np.testing.assert_array_equal(points_in_label_box(label, points, RIG, 0.0), [1, 1, 0, 0])
    np.testing.assert_array_equal(points_in_label_box(label, points, RIG, 0.2), [1, 1, 1, 1])
    turned = dataclasses.replace(label, rotation_y=0.0)  # length along x now: 14 m is outside
    np.testing.assert_array_equal(points_in_label_box(turned, points, RIG, 0.0), [1, 0, 0, 1])


def test_mask_is_the_box_pixels_inside_the_3d_box():
    boxes = [car(2.0, 12.0), Box((-8.0, 8.0), (-1.0, CAMERA_HEIGHT), (30.0, 30.5))]
    scene = render(boxes)
    cloud = point_cloud_from_disparity(scene.disparity, RIG)
    truth = scene.instance == 0
    bbox = tuple(float(v) for v in mask_box(truth))
    wide = (bbox[0] - 10, bbox[1] - 10, bbox[2] + 10, bbox[3] + 10)  # loose 2D box
    labels = [label_of(boxes[0], bbox=wide), label_of(boxes[0], kind="Pedestrian")]
    (detection,) = detections_from_labels(labels, cloud, RIG, DetectConfig(label_box_margin_m=0.1))
    assert detection.box == wide and detection.label == "Car"
    # car pixels all in, wall pixels out; road pixels within 10 cm of the car's footprint leak
    assert detection.mask[truth].all()
    assert not detection.mask[scene.instance == 1].any()
    extra = detection.mask & ~truth
    assert extra.sum() < 0.15 * truth.sum()


@pytest.mark.shared
def test_reference_detection_of_000046(kitti_data):
    from vehrecon_jax.data.kitti import read_disparity_png

    root = kitti_data / "stereo2015_000046"
    rig = read_calib(root / "calib/000046_10.txt").rig
    cloud = point_cloud_from_disparity(read_disparity_png(root / "disp_occ_0/000046_10.png"), rig)
    labels = read_labels(root / "ref_detection/000046_10.txt")  # type written as "car"
    (detection,) = detections_from_labels(labels, cloud, rig)
    x1, y1, x2, y2 = mask_box(detection.mask)
    bx1, by1, bx2, by2 = detection.box
    assert bx1 <= x1 and by1 <= y1 and x2 <= bx2 and y2 <= by2
    assert detection.mask.sum() > 0.3 * (bx2 - bx1) * (by2 - by1)  # the car fills the box


def test_a_label_without_volume_is_an_input_error_naming_its_row():
    scene = render([car(2.0, 12.0)])
    cloud = point_cloud_from_disparity(scene.disparity, RIG)
    good = label_of(car(2.0, 12.0), bbox=(10, 10, 50, 50))
    flat = dataclasses.replace(good, dimensions=(1.5, -1.0, 4.0))
    dont_care = dataclasses.replace(good, type="DontCare", dimensions=(-1.0, -1.0, -1.0))
    # DontCare rows (KITTI writes -1 dimensions there) are not the detector's business
    assert len(detections_from_labels([dont_care, good], cloud, RIG)) == 1
    with pytest.raises(InputError, match=r"000007\.txt:3.*dimensions \(h, w, l\) = \(1\.5, -1\.0"):
        detections_from_labels([dont_care, good, flat], cloud, RIG, source="label_2/000007.txt")
