"""``vehrecon synth`` on real CAD meshes (Gazebo models from ../shared)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehrecon_jax.cli import main
from vehrecon_jax.synth.check import check_dataset
from vehrecon_jax.synth.vehicles import load_vehicle_library


@pytest.mark.shared
def test_synth_writes_checked_kitti_frames_from_cad(shared_data, tmp_path):
    cad = shared_data / "cad" / "gazebo"
    out = tmp_path / "scenes"
    rc = main(
        [
            "synth",
            "--out",
            str(out),
            "--frames",
            "2",
            "--seed",
            "5",
            "--cad",
            str(cad),
            "--min-vehicles",
            "3",
            "--max-vehicles",
            "5",
            "--no-keypoints",  # the annotation takes seconds per model; its extra is tested
        ]  # with a stand-in in test_frame.py
    )
    assert rc == 0
    manifest = json.loads((out / "synth.json").read_text())
    assert manifest["frames"] == 2 and len(manifest["cad_models"]) == 5
    meshes = {m.name: (m.vertices, m.faces) for m in load_vehicle_library([cad])}
    report = check_dataset(out, meshes, iou_max_pixels=6000)  # ray casting is slow
    assert report.ok, report.problems[:5]
    assert report.frames == 2 and report.labels >= 3
    assert all(iou > 0.98 for *_, iou in report.iou)
    for name in ("disp_occ_0", "instance_2", "instance_3", "parts_2", "faces_2", "planes"):
        assert len(list((out / "training" / name).iterdir())) == 2
    record = json.loads((out / "training" / "vehicles" / "000000.json").read_text())
    assert all(v["cad_model"] in meshes for v in record["vehicles"])


def test_synth_reports_a_bad_cad_folder(tmp_path, capsys):
    rc = main(
        ["synth", "--out", str(tmp_path / "o"), "--frames", "1", "--cad", str(tmp_path / "missing")]
    )
    assert rc == 2
    assert "CAD folder not found" in capsys.readouterr().err


def _apollo_json_folder(folder):
    """A folder with one ApolloCar3D-format model (x right, y down, z forward, 1-based faces)."""
    import json as _json

    import trimesh

    box = trimesh.creation.box(extents=(1.8, 1.5, 4.4)).subdivide()  # width, height, length
    folder.mkdir()
    record = {
        "car_type": "3x",
        "vertices": np.asarray(box.vertices).tolist(),
        "faces": (np.asarray(box.faces) + 1).tolist(),
    }
    (folder / "test-sedan.json").write_text(_json.dumps(record))
    return folder


def test_parallel_workers_write_the_same_frames_from_an_apollo_json_folder(tmp_path):
    cad = str(_apollo_json_folder(tmp_path / "cad"))
    common = [
        "--frames",
        "2",
        "--seed",
        "9",
        "--cad",
        cad,
        "--max-vehicles",
        "2",
        "--no-lidar",
        "--no-keypoints",
    ]
    assert main(["synth", "--out", str(tmp_path / "one"), *common]) == 0
    assert main(["synth", "--out", str(tmp_path / "two"), *common, "--workers", "2"]) == 0
    record = json.loads((tmp_path / "one" / "training" / "vehicles" / "000000.json").read_text())
    assert record["vehicles"][0]["cad_model"] == "apollocar3d/test-sedan"
    assert record["vehicles"][0]["dimensions_lwh"] == pytest.approx([4.4, 1.8, 1.5])
    for name in (
        "image_2/000000.png",
        "image_3/000001.png",
        "label_2/000001.txt",
        "disp_occ_0/000000.png",
        "vehicles/000001.json",
    ):
        one = (tmp_path / "one" / "training" / name).read_bytes()
        assert one == (tmp_path / "two" / "training" / name).read_bytes(), name
