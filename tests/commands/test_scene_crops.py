"""vehrecon scene-crops and train-cnn --crops / --kitti, end to end on box meshes."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.commands.test_train_cnn import _cad_folder, _no_real_registration  # noqa: F401
from vehrecon_jax.cli import main
from vehrecon_jax.cnn.scene_crops import SHARD_KEYS, load_shards
from vehrecon_jax.data.kitti import Label, write_image, write_labels

# a small, fast data set: 32 px crops, 3 frames in shards of 2 frames
COMMON = ["--frames", "3", "--frames-per-shard", "2", "--crop-size", "32", "--quiet"]


@pytest.fixture
def meshes(tmp_path):
    cache = tmp_path / "registrations"
    folder = tmp_path / "cad"
    folder.mkdir()
    for name, dims, kind in (
        ("suv", (4.6, 1.9, 1.7), "SUV"),
        ("sedan", (4.7, 1.8, 1.45), "sedan"),
    ):
        sub = _cad_folder(folder, name, dims, kind, cache)
        assert sub.is_dir()
    return folder, cache


def _run(out, meshes, *extra):
    folder, cache = meshes
    args = ["scene-crops", "--cad", str(folder), "--out", str(out), "--registrations", str(cache)]
    return main(args + COMMON + list(extra))


def test_shards_do_not_depend_on_the_workers_and_resume_renders_only_missing_ones(tmp_path, meshes):
    assert _run(tmp_path / "one", meshes, "--seed", "3") == 0
    assert _run(tmp_path / "two", meshes, "--seed", "3", "--workers", "2") == 0
    shards = sorted(p.name for p in (tmp_path / "one").glob("shard_*.npz"))
    assert shards == ["shard_00000.npz", "shard_00001.npz"]
    a, b = load_shards(tmp_path / "one"), load_shards(tmp_path / "two")
    assert len(a["images"]) > 0 and set(a) == set(SHARD_KEYS)
    for key in SHARD_KEYS:
        np.testing.assert_array_equal(a[key], b[key])
    manifest = json.loads((tmp_path / "one" / "manifest.json").read_text())
    assert manifest["seed"] == 3 and manifest["cad_models"] == ["obj/sedan", "obj/suv"]
    assert manifest["type_names"][:3] == ["compact", "sedan", "SUV"]
    # a lost shard comes back identical with --resume; the other is not rewritten
    (tmp_path / "one" / "shard_00001.npz").unlink()
    kept = (tmp_path / "one" / "shard_00000.npz").stat().st_mtime_ns
    assert _run(tmp_path / "one", meshes, "--seed", "3", "--resume") == 0
    assert (tmp_path / "one" / "shard_00000.npz").stat().st_mtime_ns == kept
    c = load_shards(tmp_path / "one")
    np.testing.assert_array_equal(a["images"], c["images"])


def test_an_existing_data_set_needs_resume_and_the_same_settings(tmp_path, meshes, capsys):
    assert _run(tmp_path / "out", meshes, "--seed", "3") == 0
    assert _run(tmp_path / "out", meshes, "--seed", "3") == 2
    assert "--resume" in capsys.readouterr().err
    assert _run(tmp_path / "out", meshes, "--seed", "4", "--resume") == 2
    assert "seed" in capsys.readouterr().err


def test_box_jitter_is_a_setting_and_older_manifests_resume(tmp_path, meshes, capsys):
    assert _run(tmp_path / "out", meshes, "--seed", "3", "--box-jitter", "0.1") == 0
    manifest = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert manifest["settings"]["box_jitter"] == 0.1
    # another jitter is another data set
    assert _run(tmp_path / "out", meshes, "--seed", "3", "--resume") == 2
    assert "settings" in capsys.readouterr().err
    # a data set written before the setting existed resumes at its default (0, no jitter)
    assert _run(tmp_path / "old", meshes, "--seed", "3") == 0
    path = tmp_path / "old" / "manifest.json"
    manifest = json.loads(path.read_text())
    del manifest["settings"]["box_jitter"], manifest["settings"]["box_jitter_probability"]
    path.write_text(json.dumps(manifest))
    assert _run(tmp_path / "old", meshes, "--seed", "3", "--resume") == 0
    assert _run(tmp_path / "bad", meshes, "--box-jitter", "-1") == 2
    assert "box_jitter must be finite and >= 0" in capsys.readouterr().err
    assert not (tmp_path / "bad").exists()


def test_turn_around_is_a_setting_with_the_seeds_frames(tmp_path, meshes, capsys):
    assert _run(tmp_path / "plain", meshes, "--seed", "3") == 0
    assert _run(tmp_path / "turned", meshes, "--seed", "3", "--turn-around") == 0
    manifest = json.loads((tmp_path / "turned" / "manifest.json").read_text())
    assert manifest["settings"]["turn_around"] is True
    a, b = load_shards(tmp_path / "plain"), load_shards(tmp_path / "turned")
    assert len(a["images"]) > 0 and len(b["images"]) > 0
    # the same frames: every frame's vehicles at the same distances; viewpoints half a turn off
    # wherever a frame labels the same vehicles
    assert set(a["frame"]) == set(b["frame"])
    paired = 0
    for frame in set(a["frame"]):
        ia, ib = np.flatnonzero(a["frame"] == frame), np.flatnonzero(b["frame"] == frame)
        if len(ia) != len(ib):
            continue
        np.testing.assert_array_equal(a["distance_m"][ia], b["distance_m"][ib])
        turn = (b["viewpoint"][ib] - a["viewpoint"][ia]) % (2 * np.pi)
        np.testing.assert_allclose(turn, np.pi, atol=1e-4)
        paired += len(ia)
    assert paired > 0
    # a plain data set does not resume as a turned one
    assert _run(tmp_path / "plain", meshes, "--seed", "3", "--turn-around", "--resume") == 2
    assert "settings" in capsys.readouterr().err


def _kitti_root(tmp_path):
    training = tmp_path / "kitti" / "training"
    for name in ("image_2", "label_2"):
        (training / name).mkdir(parents=True)
    image = np.random.default_rng(0).integers(0, 255, (120, 300, 3), dtype=np.uint8)
    write_image(training / "image_2" / "000000.png", image)
    labels = [
        Label("Car", 0.0, 0, -1.57, (40.0, 30.0, 140.0, 90.0), (1.5, 1.7, 4.2), (1, 1.6, 12), 0),
        Label("Van", 0.0, 1, 0.4, (150.0, 20.0, 260.0, 100.0), (2, 1.9, 5), (3, 1.6, 14), 0),
    ]
    write_labels(training / "label_2" / "000000.txt", labels)
    return tmp_path / "kitti"


def test_train_cnn_on_scene_crops_with_kitti_labels(tmp_path, meshes):
    assert _run(tmp_path / "train", meshes, "--seed", "0") == 0
    assert _run(tmp_path / "val", meshes, "--seed", "1") == 0
    out = tmp_path / "cnn"
    args = ["train-cnn", "--out", str(out), "--crops", str(tmp_path / "train")]
    args += ["--val-crops", str(tmp_path / "val"), "--kitti", str(_kitti_root(tmp_path))]
    args += ["--kitti-repeat", "2", "--epochs", "1", "--batch-size", "2", "--input-size", "32"]
    args += ["--quiet"]
    assert main(args) == 0
    meta = json.loads((out / "cnn.json").read_text())
    data = meta["training_data"]
    assert "scene crops" in data["source"] and "2 labelled vehicles" in data["kitti"]
    n_scene = len(load_shards(tmp_path / "train")["images"])
    assert data["n_train"] == n_scene + 4  # two KITTI crops, counted twice
    assert (out / "learning_curve.png").stat().st_size > 1000


def test_train_cnn_refuses_validation_crops_of_the_training_seed(tmp_path, meshes, capsys):
    assert _run(tmp_path / "train", meshes, "--seed", "0") == 0
    args = ["train-cnn", "--out", str(tmp_path / "cnn"), "--crops", str(tmp_path / "train")]
    args += ["--val-crops", str(tmp_path / "train"), "--input-size", "32", "--quiet"]
    assert main(args) == 2
    assert "seed" in capsys.readouterr().err


def test_train_cnn_init_weights_must_match_the_architecture(tmp_path, meshes, capsys):
    from pathlib import Path

    import vehrecon_jax

    shipped = Path(vehrecon_jax.__file__).parent / "assets" / "cnn_narrow"  # 64 px
    assert _run(tmp_path / "train", meshes, "--seed", "0") == 0
    assert _run(tmp_path / "val", meshes, "--seed", "1") == 0
    args = ["train-cnn", "--out", str(tmp_path / "cnn"), "--crops", str(tmp_path / "train")]
    args += ["--val-crops", str(tmp_path / "val"), "--input-size", "32", "--quiet"]
    assert main(args + ["--init-weights", str(shipped)]) == 2
    assert "differs" in capsys.readouterr().err


def test_template_vehicles_alone_or_beside_cad_meshes(tmp_path, meshes):
    out = tmp_path / "tmpl"
    args = ["scene-crops", "--templates", "5", "--out", str(out)] + COMMON + ["--seed", "2"]
    assert main(args) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["template_seed"] == 5 and len(manifest["cad_models"]) == 36
    assert all(name.startswith("template-") for name in manifest["cad_models"])
    crops = load_shards(out)
    assert len(crops["images"]) > 0 and crops["keypoint_visible"].any()
    assert _run(tmp_path / "both", meshes, "--seed", "2", "--templates", "5") == 0
    both = json.loads((tmp_path / "both" / "manifest.json").read_text())["cad_models"]
    assert set(both) == {"obj/sedan", "obj/suv"} | set(manifest["cad_models"])
    # another template seed is another data set: --resume refuses it
    assert _run(tmp_path / "both", meshes, "--seed", "2", "--templates", "6", "--resume") == 2


def test_scene_crops_need_meshes_or_templates(tmp_path, capsys):
    assert main(["scene-crops", "--out", str(tmp_path / "x")] + COMMON) == 2
    assert "--templates" in capsys.readouterr().err


def test_train_cnn_on_several_crop_folders(tmp_path, meshes):
    assert _run(tmp_path / "train", meshes, "--seed", "0") == 0
    tmpl = ["scene-crops", "--templates", "5", "--out", str(tmp_path / "tmpl")] + COMMON
    assert main(tmpl + ["--seed", "4"]) == 0
    assert _run(tmp_path / "val", meshes, "--seed", "1") == 0
    out = tmp_path / "cnn"
    args = ["train-cnn", "--out", str(out), "--crops", str(tmp_path / "train")]
    args += [str(tmp_path / "tmpl"), "--val-crops", str(tmp_path / "val")]
    args += ["--epochs", "1", "--batch-size", "4", "--input-size", "32", "--quiet"]
    assert main(args) == 0
    data = json.loads((out / "cnn.json").read_text())["training_data"]
    n = len(load_shards(tmp_path / "train")["images"]) + len(
        load_shards(tmp_path / "tmpl")["images"]
    )
    assert data["n_train"] == n and "template vehicles of seed 5" in data["train_vehicles"]


def test_crops_of_an_unknown_type_train_no_type_loss(tmp_path, meshes):
    from vehrecon_jax.cnn.scene_crops import UNKNOWN_TYPE
    from vehrecon_jax.cnn.training_sets import scene_crop_datasets
    from vehrecon_jax.config import load_config

    assert _run(tmp_path / "train", meshes, "--seed", "0") == 0
    assert _run(tmp_path / "val", meshes, "--seed", "1") == 0
    # mark the first training shard's crops as of a type the network lacks
    shard = tmp_path / "train" / "shard_00000.npz"
    with np.load(shard) as data:
        arrays = {k: data[k] for k in data.files}
    arrays["type"][:] = UNKNOWN_TYPE
    np.savez(shard, **arrays)
    names = ("compact", "sedan", "SUV", "estate", "sports", "truck", "van")
    cfg = load_config(None, {"cnn": {"input_size": 32}}).cnn
    train, val, _ = scene_crop_datasets(
        [tmp_path / "train"], [tmp_path / "val"], None, None, cfg, names
    )
    unknown = train["type"] == UNKNOWN_TYPE
    assert unknown.any() and (~unknown).any()
    assert train["type_mask"][unknown].all() and train["type_mask"].shape == (len(unknown), 7)
    np.testing.assert_array_equal(train["type_mask"][~unknown].sum(axis=1), 1)
    assert "type_mask" in val and np.all(train["heatmap_weight"] == 1)


def test_depth_channel_crops_and_training(tmp_path, meshes, capsys):
    from vehrecon_jax.cnn.checkpoint import load_weights
    from vehrecon_jax.cnn.scene_crops import DEPTH_KEY

    assert _run(tmp_path / "train", meshes, "--seed", "0", "--depth-channel") == 0
    assert _run(tmp_path / "val", meshes, "--seed", "1", "--depth-channel") == 0
    crops = load_shards(tmp_path / "train")
    depth = crops[DEPTH_KEY]
    assert depth.dtype == np.uint8 and depth.shape == crops["images"].shape[:3]
    # cars are seen against a background: both ends of the channel occur
    assert (depth > 200).any() and (np.abs(depth.astype(int) - 128) < 20).any()
    assert json.loads((tmp_path / "train" / "manifest.json").read_text())["settings"][
        "depth_channel"
    ]
    out = tmp_path / "cnn"
    args = ["train-cnn", "--out", str(out), "--crops", str(tmp_path / "train")]
    args += ["--val-crops", str(tmp_path / "val"), "--depth-channel", "--epochs", "1"]
    args += ["--batch-size", "4", "--input-size", "32", "--quiet"]
    assert main(args) == 0
    arch, _, meta = load_weights(out)
    assert arch.input_channels == 4 and meta["cnn_config"]["depth_channel"] is True
    # RGB-only crops cannot train a depth network
    assert _run(tmp_path / "rgb", meshes, "--seed", "2") == 0
    args = ["train-cnn", "--out", str(tmp_path / "cnn2"), "--crops", str(tmp_path / "rgb")]
    args += ["--val-crops", str(tmp_path / "val"), "--depth-channel", "--input-size", "32"]
    assert main(args + ["--quiet"]) == 2
    assert "--depth-channel" in capsys.readouterr().err


def test_eval_cnn_on_scene_crop_folders(tmp_path, capsys):
    from tests.commands.test_eval_cnn import _tiny_weights

    out = tmp_path / "tmpl"
    assert main(["scene-crops", "--templates", "5", "--out", str(out)] + COMMON) == 0
    n = len(load_shards(out)["images"])
    figures_path = tmp_path / "figures.json"
    args = ["eval-cnn", "--weights", str(_tiny_weights(tmp_path)), "--json", str(figures_path)]
    assert main(args + ["--crops", str(out), "--quiet"]) == 0
    figures = json.loads(figures_path.read_text())["folders"][str(out)]
    assert figures["n_crops"] == n and figures["light_layout"] == "one_colour"
    assert figures["viewpoint_acc_22_5"] + figures["viewpoint_front_back"] <= 1.0
    capsys.readouterr()
    # crops of another size than the network's input: the folder is named
    other = tmp_path / "big"
    big = [a if a != "32" else "48" for a in COMMON]
    assert main(["scene-crops", "--templates", "5", "--out", str(other)] + big) == 0
    assert main(args + ["--crops", str(other), "--quiet"]) == 2
    assert str(other) in capsys.readouterr().err
