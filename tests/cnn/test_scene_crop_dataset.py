"""The scene-crop data set's argument checks (rendering, shards and --resume end to end:
tests/commands/test_scene_crops.py)."""

from __future__ import annotations

import pytest

from vehrecon_jax.cnn.scene_crop_dataset import render_scene_crops
from vehrecon_jax.cnn.scene_crops import SceneCropSettings
from vehrecon_jax.errors import InputError

SETTINGS = SceneCropSettings(crop_size=32)


def test_needs_meshes_or_templates(tmp_path):
    with pytest.raises(InputError, match="--templates SEED"):
        render_scene_crops(tmp_path / "out", [], None, ("sedan",), SETTINGS, seed=0, frames=1)


@pytest.mark.parametrize("field", ["frames", "workers", "frames_per_shard"])
def test_counts_must_be_positive(tmp_path, field):
    counts = {"frames": 1, "workers": 1, "frames_per_shard": 1, field: 0}
    with pytest.raises(InputError, match="must be >= 1"):
        render_scene_crops(tmp_path / "out", [], 0, ("sedan",), SETTINGS, seed=0, **counts)
    assert not (tmp_path / "out").exists()


def test_out_must_be_a_folder(tmp_path):
    (tmp_path / "file").write_text("")
    with pytest.raises(InputError, match="not a folder"):
        render_scene_crops(
            tmp_path / "file", [], 0, ("sedan",), SETTINGS, seed=0, frames=1, progress=False
        )
