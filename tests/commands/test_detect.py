from __future__ import annotations

from pathlib import Path

import pytest

from vehrecon_jax.cli import main
from vehrecon_jax.data.kitti import read_labels
from vehrecon_jax.detect.detection import box_iou
from vehrecon_jax.detect.detections_file import read_detections


def _detect_000046(root) -> list[str]:
    return [
        "detect",
        "--left",
        str(root / "image_2/000046_10.png"),
        "--right",
        str(root / "image_3/000046_10.png"),
        "--calib",
        str(root / "calib/000046_10.txt"),
    ]


@pytest.mark.shared
def test_detect_sources_on_000046(kitti_data, tmp_path, capsys):
    root = kitti_data / "stereo2015_000046"
    base = _detect_000046(root)
    reference = read_labels(root / "ref_detection/000046_10.txt")[0].bbox
    stereo = tmp_path / "stereo.json"
    assert main([*base, "--out", str(stereo), "--overlay", str(tmp_path / "o.png")]) == 0
    detections = read_detections(stereo, (375, 1242))
    assert max(box_iou(d.box, reference) for d in detections) >= 0.7
    assert (tmp_path / "o.png").is_file()

    labels = tmp_path / "labels.json"
    label_file = str(root / "ref_detection/000046_10.txt")
    argv = [*base, "--out", str(labels), "--source", "labels", "--labels", label_file]
    assert main([*argv, "--mask-format", "png"]) == 0
    (from_labels,) = read_detections(labels)
    assert from_labels.box == pytest.approx(reference, abs=0.01) and from_labels.mask.any()

    again = tmp_path / "again.json"
    assert main([*base, "--out", str(again), "--source", str(labels)]) == 0
    (reread,) = read_detections(again)
    assert (reread.mask == from_labels.mask).all()

    assert main([*base, "--out", str(tmp_path / "x.json"), "--source", "labels"]) == 2
    assert "--labels" in capsys.readouterr().err


@pytest.mark.shared
@pytest.mark.slow
def test_detect_runs_the_configured_verifiers(kitti_data, tmp_path):
    """`vehrecon detect --config F` writes what the frame would fit: with verified.toml the
    cluster verifier's detections (the car and the keep-right sign of 000046, rescored), with
    appearance.toml the appearance verifier's (the car only)."""
    configs = Path(__file__).resolve().parents[2] / "experiments" / "configs" / "detector"
    root = kitti_data / "stereo2015_000046"
    base = _detect_000046(root)
    reference = read_labels(root / "ref_detection/000046_10.txt")[0].bbox
    found = {}
    for name in ("verified", "appearance"):
        out = tmp_path / f"{name}.json"
        assert main([*base, "--out", str(out), "--config", str(configs / f"{name}.toml")]) == 0
        found[name] = read_detections(out, (375, 1242))
        assert max(box_iou(d.box, reference) for d in found[name]) >= 0.7
        assert all(d.score < 1.0 for d in found[name])  # probabilities, not the plain 1
    assert len(found["verified"]) == 2 and len(found["appearance"]) == 1


def test_labels_without_the_labels_source_is_refused(tmp_path, capsys):
    # --labels is read only by --source labels: given with another source it was ignored
    argv = ["detect", "--left", "l.png", "--right", "r.png", "--calib", "c.txt"]
    argv += ["--out", str(tmp_path / "d.json"), "--labels", "gt.txt"]
    assert main(argv) == 2
    assert "--labels: only read with --source labels (the source is 'stereo')" in (
        capsys.readouterr().err
    )
    assert not (tmp_path / "d.json").exists()
