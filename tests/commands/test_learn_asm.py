"""``vehrecon learn-asm``: template mode end to end; CAD mode on two meshes (shared data)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehrecon_jax.cli import main
from vehrecon_jax.errors import InputError
from vehrecon_jax.shape import load_shape_model

REPORT_KEYS = {
    "n_exemplars",
    "n_keypoints",
    "types",
    "registration_residual_median_m",
    "heldout_keypoint_rmse_m",
    "seconds",
}


def test_template_mode_writes_asset_report_and_figures(tmp_path):
    out = tmp_path / "asm.npz"
    assert main(["learn-asm", "--out", str(out), "--figures", str(tmp_path)]) == 0
    report = json.loads((tmp_path / "asm.npz.report.json").read_text())
    assert REPORT_KEYS <= set(report)
    assert report["n_exemplars"] == 36 and report["n_keypoints"] >= 100
    assert set(report["heldout_keypoint_rmse_m"]) == {"3", "5", "10"}
    assert (tmp_path / "asm_modes.png").stat().st_size > 10_000
    assert (tmp_path / "asm_rmse.png").stat().st_size > 5_000
    model = load_shape_model(out, n_components=3)
    assert model.type_modes.shape == (7, 3)


def test_cad_mode_on_two_meshes(tmp_path, shared_data):
    gazebo = shared_data / "cad" / "gazebo"
    if not gazebo.is_dir():
        pytest.skip(f"needs {gazebo}")
    out = tmp_path / "cad.npz"
    regs = tmp_path / "regs"
    argv = [
        "learn-asm",
        "--cad",
        str(gazebo),
        "--out",
        str(out),
        "--limit",
        "3",
        "--steps",
        "20",
        "--save-registrations",
        str(regs),
    ]
    assert main(argv) == 0
    report = json.loads((tmp_path / "cad.npz.report.json").read_text())
    assert REPORT_KEYS <= set(report) and report["n_exemplars"] == 3
    assert 0 < report["registration_residual_median_m"] < 0.15
    assert len(list(regs.glob("*.ply"))) == 3
    model = load_shape_model(out, n_components=2)
    assert np.isfinite(np.asarray(model.basis)).all()


def test_missing_cad_folder_is_input_error(tmp_path, capsys):
    argv = ["learn-asm", "--cad", str(tmp_path / "nope"), "--out", str(tmp_path / "x.npz")]
    assert main(argv) == 2
    assert "nope" in capsys.readouterr().err
    with pytest.raises(InputError, match="nope"):
        from vehrecon_jax.shape.cad import list_cad_models

        list_cad_models([tmp_path / "nope"])
