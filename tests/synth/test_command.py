"""``vehrecon synth`` on real CAD meshes (Gazebo models from ../shared)."""

from __future__ import annotations

import json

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
        ]
    )
    assert rc == 0
    manifest = json.loads((out / "synth.json").read_text())
    assert manifest["frames"] == 2 and len(manifest["cad_models"]) == 5
    meshes = {m.name: (m.vertices, m.faces) for m in load_vehicle_library([cad])}
    report = check_dataset(out, meshes)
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
