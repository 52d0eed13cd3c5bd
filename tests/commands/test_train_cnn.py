"""vehrecon train-cnn: the CAD-mesh training data path (--cad / --val-cad)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehrecon_jax.cli import main
from vehrecon_jax.shape.templates import template_keypoints


def _cad_folder(tmp_path, name, dims, type_name, cache):
    """A box OBJ with a sidecar type, and its registration pre-filled in ``cache`` with a
    template's keypoints (registering a box would take seconds and is not what is tested)."""
    import trimesh

    folder = tmp_path / name
    folder.mkdir()
    trimesh.creation.box(extents=dims).export(folder / f"{name}.obj")
    (folder / f"{name}.json").write_text(json.dumps({"type": type_name}))
    keypoints = np.asarray(template_keypoints(*dims, type_name), float)
    record = {"model": f"obj/{name}", "type": type_name, "keypoints_v": keypoints.tolist()}
    cache.mkdir(exist_ok=True)
    (cache / f"obj__{name}.json").write_text(json.dumps(record))
    return folder


def test_train_cnn_on_cad_meshes_records_its_vehicles(tmp_path):
    cache = tmp_path / "registrations"
    train = _cad_folder(tmp_path, "learn_suv", (4.6, 1.9, 1.7), "SUV", cache)
    val = _cad_folder(tmp_path, "held_sedan", (4.7, 1.8, 1.45), "sedan", cache)
    out = tmp_path / "out"
    args = ["train-cnn", "--out", str(out), "--cad", str(train), "--val-cad", str(val)]
    args += ["--registrations", str(cache), "--epochs", "1", "--n-train", "4", "--n-val", "2"]
    args += ["--batch-size", "2", "--input-size", "32", "--quiet"]
    assert main(args) == 0
    meta = json.loads((out / "cnn.json").read_text())
    data = meta["training_data"]
    assert "CAD meshes" in data["source"] and "obj/learn_suv" in data["train_vehicles"]
    assert "obj/held_sedan" in data["val_vehicles"] and data["n_val"] == 2
    assert sorted(p.name.split("_")[0] for p in (out / "data").glob("*.npz")) == ["train", "val"]


def test_train_cnn_needs_both_cad_folders(tmp_path, capsys):
    cache = tmp_path / "registrations"
    train = _cad_folder(tmp_path, "learn_suv", (4.6, 1.9, 1.7), "SUV", cache)
    args = ["train-cnn", "--out", str(tmp_path / "out"), "--cad", str(train), "--quiet"]
    assert main(args) == 2
    assert "--val-cad" in capsys.readouterr().err


@pytest.fixture(autouse=True)
def _no_real_registration(monkeypatch):
    """Fail loudly if a test would register a mesh instead of reading the cache."""
    import vehrecon_jax.shape.annotate as annotate

    def forbidden(*args, **kwargs):
        raise AssertionError("registration should have come from the cache")

    monkeypatch.setattr(annotate, "annotate_mesh", forbidden)
