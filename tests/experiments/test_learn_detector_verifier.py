"""experiments/learn_detector_verifier.py: its argument checks (the learning itself needs rendered
scenes and is run by hand; data_cards/detector_verifier.md)."""

from __future__ import annotations

import pytest

from tests.experiments.scripts import load_script
from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES


@pytest.mark.parametrize(
    ("dropped", "message"),
    [
        ("box_width_m,wheel_count", "wheel_count"),  # an unknown name is named
        (",".join(CLUSTER_FEATURES), "nothing left"),  # every feature dropped
    ],
)
def test_bad_feature_lists_are_refused_before_any_work(tmp_path, capsys, dropped, message):
    script = load_script("learn_detector_verifier")
    out = tmp_path / "v.json"
    argv = ["--root", str(tmp_path / "absent"), "--out", str(out), "--drop-features", dropped]
    with pytest.raises(SystemExit) as exit_info:
        script.main(argv)
    assert exit_info.value.code == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_appearance_features_are_known_only_with_appearance(tmp_path, capsys):
    """The CNN's heatmap peaks are features only with --appearance (without it their names are
    unknown); with it they are named and dropped like the cluster features."""
    from vehrecon_jax.cnn.appearance import APPEARANCE_FEATURES

    script = load_script("learn_detector_verifier")
    out = tmp_path / "v.json"
    base = ["--root", str(tmp_path / "absent"), "--out", str(out)]
    with pytest.raises(SystemExit) as exit_info:
        script.main([*base, "--drop-features", APPEARANCE_FEATURES[0]])
    assert exit_info.value.code == 2 and APPEARANCE_FEATURES[0] in capsys.readouterr().err
    with pytest.raises(SystemExit) as exit_info:
        script.main(
            [
                *base,
                "--appearance",
                "--drop-features",
                ",".join(APPEARANCE_FEATURES) + "," + ",".join(CLUSTER_FEATURES),
            ]
        )
    assert exit_info.value.code == 2 and "nothing left" in capsys.readouterr().err
    assert not out.exists()
