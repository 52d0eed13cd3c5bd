"""The training sets of train-cnn: the npz cache renders once, CAD sets need both sides, scene
crops need both folders (the crops themselves: tests/commands/test_scene_crops.py)."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.cnn.training_sets import cached_dataset, scene_crop_datasets, vehicle_sets
from vehrecon_jax.config import load_config
from vehrecon_jax.errors import InputError


def test_cached_dataset_renders_once(tmp_path):
    calls = []

    def render(progress):
        calls.append(progress)
        return {"images": np.arange(6, dtype=np.uint8).reshape(2, 3)}

    path = tmp_path / "data" / "train.npz"
    path.parent.mkdir()
    first = cached_dataset(path, render, progress=False)
    again = cached_dataset(path, render, progress=True)
    assert calls == [False]
    np.testing.assert_array_equal(first["images"], again["images"])


def test_cad_sets_need_training_and_validation_meshes(tmp_path):
    cfg = load_config().cnn
    with pytest.raises(InputError, match="give both"):
        vehicle_sets(cfg, ("sedan",), tmp_path, None, tmp_path / "cache")


def test_scene_crops_need_both_folders_and_no_cad(tmp_path):
    cfg = load_config().cnn
    with pytest.raises(InputError, match="give both"):
        scene_crop_datasets([tmp_path], None, None, None, cfg, ("sedan",))
    with pytest.raises(InputError, match="either --crops"):
        scene_crop_datasets([tmp_path], [tmp_path], None, None, cfg, ("sedan",), cad=tmp_path)
