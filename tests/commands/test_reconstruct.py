"""vehrecon reconstruct over a folder: outputs per frame, a corrupt frame, --resume."""

from __future__ import annotations

import json
import shutil

import pytest

from tests.test_demo import demo_root  # noqa: F401  (session fixture)
from vehrecon_jax import cli
from vehrecon_jax.data.kitti import read_image, read_labels, write_image
from vehrecon_jax.runs import EXIT_FRAMES_FAILED

SMALL = "[smc]\nn_particles = 30\nn_iterations = 3\nn_seeds = 3\n"


@pytest.fixture()
def root_with_corrupt_frame(tmp_path, demo_root):  # noqa: F811
    root = tmp_path / "kitti"
    shutil.copytree(demo_root, root / "training")
    # a third frame whose left image is a truncated PNG
    for folder, suffix in (("image_2", ".png"), ("image_3", ".png"), ("calib", ".txt")):
        shutil.copy(
            root / "training" / folder / f"000001{suffix}",
            root / "training" / folder / f"000002{suffix}",
        )
    data = (root / "training/image_2/000002.png").read_bytes()
    (root / "training/image_2/000002.png").write_bytes(data[: len(data) // 3])
    config = tmp_path / "small.toml"
    config.write_text(SMALL)
    return root, config


def _run(root, config, out, *extra):
    return cli.main(
        [
            "reconstruct",
            "--root",
            str(root),
            "--out",
            str(out),
            "--config",
            str(config),
            "--variant",
            "base_s_p_o",
            *extra,
        ]
    )


def test_corrupt_frame_reported_others_written(root_with_corrupt_frame, tmp_path, capsys):
    root, config = root_with_corrupt_frame
    out = tmp_path / "out"
    assert _run(root, config, out) == EXIT_FRAMES_FAILED  # some frames failed: status 3
    printed = capsys.readouterr().out
    assert "2 frames reconstructed" in printed and "1 failed" in printed and "000002" in printed
    failures = json.loads((out / "failures.json").read_text())
    assert list(failures) == ["000002"] and "000002.png" in failures["000002"]
    for frame_id in ("000000", "000001"):
        labels = read_labels(out / "label_2" / f"{frame_id}.txt")
        assert labels and all(label.score is not None for label in labels)
        document = json.loads((out / "json" / f"{frame_id}.json").read_text())
        # the default config has the shipped CNN, so Base+S+P+O keeps its orientation prior
        assert document["energy_terms"] == ["3d", "shape", "position", "orientation"]
        assert len(document["vehicles"]) == len(labels)
        assert set(document["vehicles"][0]) >= {
            "t",
            "theta",
            "gamma",
            "type_distribution",
            "energy_terms",
        }
        assert (out / "mesh" / f"{frame_id}_0.ply").is_file()
    assert not (out / "label_2" / "000002.txt").exists()
    assert not list(out.rglob("*.tmp"))


def test_resume_gives_the_uninterrupted_outputs(root_with_corrupt_frame, tmp_path):
    root, config = root_with_corrupt_frame
    whole, resumed = tmp_path / "whole", tmp_path / "resumed"
    assert _run(root, config, whole, "--frames", "000000,000001") == 0
    # an "interrupted" run: only the first frame got done
    assert _run(root, config, resumed, "--frames", "000000") == 0
    stamp = (resumed / "json/000000.json").stat().st_mtime_ns
    assert _run(root, config, resumed, "--frames", "000000,000001", "--resume") == 0
    assert (resumed / "json/000000.json").stat().st_mtime_ns == stamp  # skipped, not redone
    for frame_id in ("000000", "000001"):
        a = (whole / "label_2" / f"{frame_id}.txt").read_bytes()
        assert a == (resumed / "label_2" / f"{frame_id}.txt").read_bytes()
        va = json.loads((whole / "json" / f"{frame_id}.json").read_text())["vehicles"]
        vb = json.loads((resumed / "json" / f"{frame_id}.json").read_text())["vehicles"]
        assert va == vb


def test_resume_redoes_a_frame_whose_input_changed(root_with_corrupt_frame, tmp_path, caplog):
    root, config = root_with_corrupt_frame
    out = tmp_path / "out"
    assert _run(root, config, out, "--frames", "000000,000001") == 0
    manifest = json.loads((out / "manifest/000000.json").read_text())
    assert sorted(manifest["inputs"]) == sorted(
        str((root / "training" / sub).resolve())
        for sub in ("image_2/000000.png", "image_3/000000.png", "calib/000000.txt")
    )
    stamps = {f: (out / f"json/{f}.json").stat().st_mtime_ns for f in ("000000", "000001")}
    # one pixel of the right image of 000000 edited in place: 000000 alone is redone
    right = root / "training/image_3/000000.png"
    image = read_image(right)
    image[0, 0] = 255 - image[0, 0]
    write_image(right, image)
    with caplog.at_level("WARNING"):
        assert _run(root, config, out, "--frames", "000000,000001", "--resume") == 0
    assert "frame 000000 is redone: input" in caplog.text and "image_3" in caplog.text
    assert (out / "json/000000.json").stat().st_mtime_ns != stamps["000000"]
    assert (out / "json/000001.json").stat().st_mtime_ns == stamps["000001"]


def test_label_without_volume_fails_its_frame_with_file_and_row(tmp_path, demo_root):  # noqa: F811
    root = tmp_path / "kitti"
    shutil.copytree(demo_root, root / "training")
    path = root / "training" / "label_2" / "000001.txt"
    rows = path.read_text().splitlines()
    fields = rows[0].split()
    fields[8:11] = ["-1.00", "1.80", "4.20"]  # height < 0
    rows[0] = " ".join(fields)
    path.write_text("\n".join(rows) + "\n")
    config = tmp_path / "small.toml"
    config.write_text(SMALL)
    out = tmp_path / "out"
    _run(root, config, out, "--detector", "labels")
    failures = json.loads((out / "failures.json").read_text())
    assert list(failures) == ["000001"]
    assert "000001.txt:1" in failures["000001"] and "dimensions" in failures["000001"]
    assert not (out / "label_2" / "000001.txt").exists()
    assert (out / "label_2" / "000000.txt").exists()
