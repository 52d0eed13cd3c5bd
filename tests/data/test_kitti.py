"""KITTI formats on the real files in ../shared/data/kitti and on files made here."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.data import kitti
from vehrecon_jax.errors import InputError
from vehrecon_jax.geometry.camera import project, triangulate

F_KITTI = 721.5377
BASELINE_KITTI = 0.5327


# -- calibration ---------------------------------------------------------------------------------


def test_stereo2015_calib_parsed(kitti_data):
    calib = kitti.read_calib(kitti_data / "stereo2015_000046/calib/000046_10.txt")
    assert calib.P0 is None and calib.Tr_velo_to_cam is None
    rig = calib.rig
    assert rig.fx == pytest.approx(F_KITTI, abs=1e-4)
    assert rig.baseline == pytest.approx(BASELINE_KITTI, abs=1e-3)
    np.testing.assert_allclose(rig.offset, 0.0, atol=1e-12)


def test_object_calib_parsed(kitti_data):
    calib = kitti.read_calib(kitti_data / "stereo_rcnn_demo/calib/000000.txt")
    for key in ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        assert getattr(calib, key) is not None, key
    rig = calib.rig
    assert rig.fx == pytest.approx(F_KITTI, abs=1e-4)
    assert rig.baseline == pytest.approx(BASELINE_KITTI, abs=1e-3)
    # P2's 4th column is K t: camera 2 sits about 6 cm right of camera 0
    t_z = 2.745884e-03
    assert rig.offset[2] == pytest.approx(t_z, abs=1e-12)
    assert rig.offset[0] == pytest.approx((44.85728 - 609.5593 * t_z) / F_KITTI, abs=1e-9)


def test_calib_write_read_roundtrip(kitti_data, tmp_path):
    calib = kitti.read_calib(kitti_data / "stereo_rcnn_demo/calib/000000.txt")
    kitti.write_calib(tmp_path / "c.txt", calib)
    again = kitti.read_calib(tmp_path / "c.txt")
    for key in ("P0", "P1", "P2", "P3", "R0_rect", "Tr_velo_to_cam", "Tr_imu_to_velo"):
        np.testing.assert_allclose(getattr(again, key), getattr(calib, key), rtol=1e-12)


def test_calib_missing_p3_names_file(tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text("P2: " + " ".join(["1"] * 12) + "\n")
    with pytest.raises(InputError, match=r"bad\.txt.*missing P3"):
        kitti.read_calib(path)


def test_calib_wrong_count_names_key(tmp_path):
    path = tmp_path / "short.txt"
    path.write_text("P2: 1 2 3\nP3: " + " ".join(["1"] * 12) + "\n")
    with pytest.raises(InputError, match=r"short\.txt: line 1: P2 has 3 values"):
        kitti.read_calib(path)


def test_calib_not_rectified_pair(tmp_path):
    p2 = "700 0 600 0 0 700 170 0 0 0 1 0"
    p3 = "710 0 600 -370 0 710 170 0 0 0 1 0"
    path = tmp_path / "pair.txt"
    path.write_text(f"P2: {p2}\nP3: {p3}\n")
    with pytest.raises(InputError, match="rectified stereo pair"):
        kitti.read_calib(path)


# -- labels --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["000000", "000001", "000002"])
def test_object_labels_roundtrip_bytes(kitti_data, tmp_path, name):
    source = kitti_data / f"object_vis/training/label_2/{name}.txt"
    labels = kitti.read_labels(source)
    assert labels
    kitti.write_labels(tmp_path / "out.txt", labels)
    assert (tmp_path / "out.txt").read_bytes() == source.read_bytes()


def test_result_label_with_score_roundtrip(kitti_data, tmp_path):
    source = kitti_data / "stereo2015_000046/ref_detection/000046_10.txt"
    (label,) = kitti.read_labels(source)
    assert label.score == pytest.approx(0.999)
    assert label.dimensions == (1.53, 1.63, 3.88)
    kitti.write_labels(tmp_path / "out.txt", [label])
    assert (tmp_path / "out.txt").read_bytes() == source.read_bytes()


def test_label_fields(kitti_data):
    labels = kitti.read_labels(kitti_data / "object_vis/training/label_2/000001.txt")
    assert [lab.type for lab in labels[:4]] == ["Truck", "Car", "Cyclist", "DontCare"]
    car = labels[1]
    assert car.bbox == (387.63, 181.54, 423.81, 203.12)
    assert car.location == (-16.53, 2.39, 58.49)
    assert car.score is None and car.occluded == 0


def test_label_with_14_fields_names_file_and_line(tmp_path):
    path = tmp_path / "000007.txt"
    path.write_text(
        "Car 0.00 0 1.85 387.63 181.54 423.81 203.12 1.67 1.87 3.69 -16.53 2.39 58.49\n"
    )
    with pytest.raises(InputError, match=r"000007\.txt:1: label row has 14 fields"):
        kitti.read_labels(path)


def test_empty_label_file_is_no_objects(tmp_path):
    path = tmp_path / "empty.txt"
    path.write_text("")
    assert kitti.read_labels(path) == []


# -- images, disparity, velodyne -----------------------------------------------------------------


def test_empty_image_names_file(tmp_path):
    path = tmp_path / "000001.png"
    path.write_bytes(b"")
    with pytest.raises(InputError, match=r"000001\.png: image file is empty"):
        kitti.read_image(path)


def test_corrupt_image_names_file(tmp_path):
    path = tmp_path / "000002.png"
    path.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 20)
    with pytest.raises(InputError, match=r"000002\.png: not a readable image"):
        kitti.read_image(path)


def test_stereo_pair_of_different_sizes_names_file(tmp_path):
    kitti.write_image(tmp_path / "l.png", np.zeros((10, 20, 3), np.uint8))
    kitti.write_image(tmp_path / "r.png", np.zeros((10, 21, 3), np.uint8))
    with pytest.raises(
        InputError, match=r"r\.png: right image is 21x10 but left image .*l\.png is 20x10"
    ):
        kitti.read_stereo_pair(tmp_path / "l.png", tmp_path / "r.png")


def test_disparity_png_roundtrip(tmp_path):
    rng = np.random.default_rng(0)
    disparity = rng.uniform(0.5, 200.0, size=(7, 9)).astype(np.float32)
    disparity[0, 0] = 0.0
    disparity[1, 1] = np.nan
    kitti.write_disparity_png(tmp_path / "d.png", disparity)
    again = kitti.read_disparity_png(tmp_path / "d.png")
    valid = np.isfinite(disparity) & (disparity > 0)
    assert again[0, 0] == 0 and again[1, 1] == 0
    np.testing.assert_allclose(again[valid], disparity[valid], atol=0.5 / 256 + 1e-6)


def test_ground_truth_disparity_triangulates(kitti_data):
    frame = kitti.KittiDataset(kitti_data / "stereo2015_000046").frame("000046_10")
    rig = frame.load_calib().rig
    disparity = kitti.read_disparity_png(kitti_data / "stereo2015_000046/disp_occ_0/000046_10.png")
    assert disparity.shape == (375, 1242)
    v, u = np.nonzero(disparity > 0)
    assert u.size > 50_000  # disp_occ covers about a third of the pixels
    d = disparity[v, u].astype(np.float64)
    points = np.asarray(triangulate(rig, u.astype(np.float64), v.astype(np.float64), d))
    np.testing.assert_allclose(points[:, 2], rig.fx * rig.baseline / d, rtol=1e-5)
    np.testing.assert_allclose(np.asarray(project(rig, points)), np.stack([u, v], 1), atol=1e-2)
    # a road scene: everything in front of the camera, most of it within 80 m
    assert points[:, 2].min() > 0 and np.median(points[:, 2]) < 80


def test_velodyne_projects_into_image(kitti_data):
    frame = kitti.KittiDataset(kitti_data / "stereo_rcnn_demo").frame("000000")
    calib, scan = frame.load_calib(), frame.load_velodyne()
    assert scan.shape[1] == 4 and scan.shape[0] > 100_000
    points = calib.velodyne_to_cam0(scan)
    front = points[points[:, 2] > 0.5]
    h, w = frame.load_left().shape[:2]
    homogeneous = np.c_[front, np.ones(len(front))] @ calib.P2.T
    uv = homogeneous[:, :2] / homogeneous[:, 2:]
    inside = (uv[:, 0] >= 0) & (uv[:, 0] < w) & (uv[:, 1] >= 0) & (uv[:, 1] < h)
    # A 64-beam sweep has 100-130k points, of which the camera's 90-degree view sees ~15-25%.
    assert 10_000 < inside.sum() < 40_000
    # the same through the rig (C frame): identical pixels
    uv_rig = np.asarray(project(calib.rig, calib.rig.offset + front[inside]))
    np.testing.assert_allclose(uv_rig, uv[inside], atol=1e-2)


def test_velodyne_roundtrip_and_bad_size(tmp_path):
    points = np.arange(40, dtype=np.float32).reshape(10, 4)
    kitti.write_velodyne(tmp_path / "v.bin", points)
    np.testing.assert_array_equal(kitti.read_velodyne(tmp_path / "v.bin"), points)
    (tmp_path / "bad.bin").write_bytes(b"\x00" * 20)
    with pytest.raises(InputError, match=r"bad\.bin: Velodyne file has 5 floats"):
        kitti.read_velodyne(tmp_path / "bad.bin")


# -- dataset -------------------------------------------------------------------------------------


def test_dataset_walks_object_layout(kitti_data):
    dataset = kitti.KittiDataset(kitti_data / "object_vis")  # resolves training/
    assert dataset.frame_ids() == ["000000", "000001", "000002"]
    frames = dataset.frames()
    first = next(frames)  # lazy: a generator of path records
    assert first.has_labels and first.has_velodyne and not first.has_right
    assert first.load_labels()[0].type == "Pedestrian"


def test_dataset_missing_layout(tmp_path):
    with pytest.raises(InputError, match="not a KITTI layout"):
        kitti.KittiDataset(tmp_path)


def test_dataset_stereo2015_calib_name_fallback(tmp_path):
    (tmp_path / "image_2").mkdir()
    (tmp_path / "calib").mkdir()
    kitti.write_image(tmp_path / "image_2/000046_10.png", np.zeros((4, 4, 3), np.uint8))
    p2 = "721.5377 0 609.5593 0 0 721.5377 172.854 0 0 0 1 0"
    p3 = "721.5377 0 609.5593 -384.38148 0 721.5377 172.854 0 0 0 1 0"
    (tmp_path / "calib/000046.txt").write_text(f"P2: {p2}\nP3: {p3}\n")
    frame = kitti.KittiDataset(tmp_path).frame("000046_10")
    assert frame.load_calib().rig.baseline == pytest.approx(BASELINE_KITTI, abs=1e-3)


def test_a_binary_file_in_place_of_labels_or_calib_is_named(tmp_path):
    from vehrecon_jax.data.kitti import read_calib, read_labels

    for name, reader in (("000000.txt", read_labels), ("calib.txt", read_calib)):
        path = tmp_path / name
        path.write_bytes(b"\x89PNG\r\n\x1a\n\x00\x00")
        with pytest.raises(InputError, match=rf"{name.replace('.', '[.]')}: not a text file"):
            reader(path)
