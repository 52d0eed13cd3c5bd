from __future__ import annotations

import numpy as np
import pytest

from tests.stereo.test_disparity import textured_pair
from vehrecon_jax.cli import main
from vehrecon_jax.data.kitti import read_disparity_png, write_disparity_png, write_image


@pytest.fixture
def pair(tmp_path):
    left, right, truth = textured_pair()
    paths = tmp_path / "l.png", tmp_path / "r.png", tmp_path / "gt.png"
    write_image(paths[0], np.repeat(left[..., None], 3, axis=2))
    write_image(paths[1], np.repeat(right[..., None], 3, axis=2))
    write_disparity_png(paths[2], truth)
    return paths


def test_writes_kitti_disparity_and_scores_it(tmp_path, pair, capsys):
    config = tmp_path / "c.toml"
    config.write_text("[stereo]\nnum_disparities = 48\n")
    out = tmp_path / "d.png"
    argv = ["disparity", "--left", str(pair[0]), "--right", str(pair[1]), "--out", str(out)]
    assert main([*argv, "--config", str(config), "--ground-truth", str(pair[2])]) == 0
    disparity = read_disparity_png(out)
    assert np.median(disparity[disparity > 0]) == pytest.approx(12.0, abs=0.1)
    assert (disparity[:, :40] == 0).all()  # invalid -> 0 in the KITTI format
    printed = capsys.readouterr().out
    assert "D1-all" in printed and "density" in printed


def test_bad_input_exits_2_with_the_file_named(tmp_path, pair, capsys):
    missing = tmp_path / "nope.png"
    argv = ["disparity", "--left", str(missing), "--right", str(pair[1]), "--out", "x.png"]
    assert main(argv) == 2
    assert "nope.png" in capsys.readouterr().err
