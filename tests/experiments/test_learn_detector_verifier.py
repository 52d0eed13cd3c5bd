"""experiments/learn_detector_verifier.py: its argument checks (the learning itself needs rendered
scenes and is run by hand; data_cards/detector_verifier.md)."""

from __future__ import annotations

import pytest

from tests.experiments.scripts import load_script


def test_an_unknown_feature_to_drop_is_refused_before_any_work(tmp_path, capsys):
    script = load_script("learn_detector_verifier")
    with pytest.raises(SystemExit) as exit_info:
        script.main(
            [
                "--root",
                str(tmp_path / "absent"),
                "--out",
                str(tmp_path / "v.json"),
                "--drop-features",
                "box_width_m,wheel_count",
            ]
        )
    assert exit_info.value.code == 2
    assert "wheel_count" in capsys.readouterr().err
    assert not (tmp_path / "v.json").exists()


def test_dropping_every_feature_is_refused(tmp_path, capsys):
    from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES

    script = load_script("learn_detector_verifier")
    with pytest.raises(SystemExit) as exit_info:
        script.main(
            [
                "--root",
                str(tmp_path / "absent"),
                "--out",
                str(tmp_path / "v.json"),
                "--drop-features",
                ",".join(CLUSTER_FEATURES),
            ]
        )
    assert exit_info.value.code == 2
    assert "nothing left" in capsys.readouterr().err
