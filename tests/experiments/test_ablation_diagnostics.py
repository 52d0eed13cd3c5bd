"""experiments/ablation_diagnostics.py's signed errors and heading split on hand-computed cases."""

from __future__ import annotations

import pytest

from tests.experiments.scripts import load_script
from vehrecon_jax.data.kitti import Label


@pytest.fixture(scope="module")
def diagnostics():
    return load_script("ablation_diagnostics")


def _car(x, z, hwl=(1.5, 1.8, 4.2)):
    return Label("Car", 0.0, 0, 0.0, (0, 0, 10, 10), hwl, (x, 1.6, z), 0.0, 1.0)


def test_signed_errors_split_along_and_across_the_viewing_ray(diagnostics):
    # Reference straight ahead at 10 m: 0.5 m farther and 0.2 m to the left.
    errors = diagnostics.signed_errors(_car(-0.2, 10.5, (1.4, 1.7, 4.7)), _car(0.0, 10.0))
    assert errors["longitudinal_m"] == pytest.approx(0.5)
    assert errors["lateral_m"] == pytest.approx(0.2)
    assert errors["length_m"] == pytest.approx(0.5)
    assert errors["width_m"] == pytest.approx(-0.1)
    assert errors["height_m"] == pytest.approx(-0.1)
    # On the 45-degree ray (3, 3): an error (1, 1) is all longitudinal, (1, -1) all lateral.
    along = diagnostics.signed_errors(_car(4.0, 4.0), _car(3.0, 3.0))
    assert along["longitudinal_m"] == pytest.approx(2**0.5) and along["lateral_m"] < 1e-12
    across = diagnostics.signed_errors(_car(4.0, 2.0), _car(3.0, 3.0))
    assert across["lateral_m"] == pytest.approx(2**0.5) and abs(across["longitudinal_m"]) < 1e-12


def test_heading_split_counts_every_error_once(diagnostics):
    split = diagnostics.heading_split([1.0, 4.9, 5.0, 30.0, 90.0, 170.0, 180.0, 120.0])
    assert split == pytest.approx([25.0, 12.5, 12.5, 12.5, 12.5, 25.0])
    assert sum(split) == pytest.approx(100.0)


def test_paired_criteria_use_only_the_vehicles_matched_everywhere(diagnostics):
    def record(frame, row, t, h):
        return {
            "frame": frame,
            "ref_row": row,
            "hard": True,
            "position_error_m": t,
            "heading_error_deg": h,
        }

    evaluations = {
        "a": {"vehicles": [record("0", 0, 0.1, 1.0), record("0", 1, 0.6, 170.0)]},
        "b": {"vehicles": [record("0", 0, 0.3, 2.0), record("1", 0, 0.1, 1.0)]},
    }
    n, criteria = diagnostics.paired_criteria(evaluations, "hard")
    assert n == 1  # only ("0", 0) is matched in both
    assert criteria["a"]["t25"] == 100.0 and criteria["b"]["t25"] == 0.0
    assert criteria["b"]["t50"] == 100.0 and criteria["b"]["t75_theta5"] == 100.0
    assert criteria["a"]["median_t_m"] == 0.1
    assert diagnostics.paired_criteria(evaluations, "easy")[0] == 0


def test_uniform_mixture_mode_is_the_mean_of_the_type_modes(diagnostics, tmp_path):
    import numpy as np

    mean = np.array([[0, 0, 0], [4, 0, 0], [0, 2, 0], [0, 0, 1.5]], np.float32)
    stretch = np.zeros((1, 4, 3), np.float32)
    stretch[0, 1, 0] = 1.0  # one component: moves the front keypoint along x
    path = tmp_path / "asm.npz"
    np.savez(
        path,
        mean=mean,
        components=stretch,
        sigmas=np.array([0.5], np.float32),
        type_names=np.array(["short", "long", "longer"]),
        type_means=np.stack([mean - stretch[0], mean + stretch[0], mean + 4 * stretch[0]]),
    )
    extents = diagnostics.mixture_mode_extents(path)
    assert extents["mean"][0] == pytest.approx(4.0)
    assert extents["short"][0] == pytest.approx(3.0) and extents["longer"][0] == pytest.approx(8.0)
    assert extents["uniform mixture"][0] == pytest.approx(4.0 + (-1 + 1 + 4) / 3)


def test_reference_dimension_offset(diagnostics, tmp_path):
    import json

    (tmp_path / "label_2").mkdir()
    (tmp_path / "vehicles").mkdir()
    vehicle = {"dimensions_lwh": [4.5, 2.0, 1.6], "keypoints_v": [[0, 0, 0], [4.3, 1.8, 1.4]]}
    (tmp_path / "vehicles" / "000000.json").write_text(json.dumps({"vehicles": [vehicle]}))
    n, offset = diagnostics.reference_dimension_offset(tmp_path)
    assert n == 1 and offset == pytest.approx([0.2, 0.2, 0.2])
