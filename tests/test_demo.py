"""The embedded default: template-vehicle scenes in the KITTI layout, readable by our reader."""

from __future__ import annotations

import numpy as np
import pytest

from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.demo import DEMO_VEHICLE_SEED, make_demo_dataset, template_vehicle_library


@pytest.fixture(scope="session")
def demo_root(tmp_path_factory):
    """Two rendered frames of 2-3 template vehicles (shared by the pipeline/CLI tests)."""
    root = tmp_path_factory.mktemp("demo_scenes")
    return make_demo_dataset(root, frames=2, seed=3, min_vehicles=2, max_vehicles=3)


def test_library_is_not_the_training_draw():
    from vehrecon_jax.shape.templates import template_exemplars

    assert DEMO_VEHICLE_SEED != 0
    library = template_vehicle_library()
    trained, _ = template_exemplars(0)
    assert len(library) == len(trained)
    assert not np.allclose(library[0].vertices, trained[0])


def test_demo_frames_load_with_the_kitti_reader(demo_root):
    dataset = KittiDataset(demo_root.parent)
    assert dataset.frame_ids() == ["000000", "000001"]
    for frame in dataset.frames():
        left, right = frame.load_stereo()
        assert left.shape == (375, 1242, 3)
        labels = frame.load_labels()
        assert 1 <= len(labels) <= 3
        assert frame.load_calib().rig.baseline == pytest.approx(0.5327, abs=1e-4)


def test_vehicle_table_has_a_row_per_matched_vehicle():
    from vehrecon_jax.demo import vehicle_table

    vehicles = [
        {
            "frame": "000000",
            "ref_row": 1,
            "ref_type": "sedan",
            "pred_type": "compact",
            "distance_m": 12.34,
            "position_error_m": 0.234,
            "heading_error_deg": 3.21,
        },
        {
            "frame": "000001",
            "ref_row": 0,
            "ref_type": None,
            "pred_type": None,
            "distance_m": 20.0,
            "position_error_m": 1.0,
            "heading_error_deg": 179.0,
        },
    ]
    table = vehicle_table(vehicles, {"000000": 2.5})
    rows = [line for line in table.splitlines() if line.startswith("| 00")]
    assert rows[0] == "| 000000 | 1 | sedan | compact | 12.3 | 0.23 | 3.2 | 2.5 |"
    assert rows[1] == "| 000001 | 0 | - | - | 20.0 | 1.00 | 179.0 | nan |"


@pytest.mark.parametrize(
    "setting, value", [("light_layout", "front_rear"), ("template_parts", "topology")]
)
def test_demo_scenes_with_other_lights_or_parts_are_the_same_scenes(tmp_path, setting, value):
    """Red tail lights or the template parts from the topology: the same labels (the same
    scenes), other pixels, the setting recorded in synth.json."""
    import json

    default = make_demo_dataset(tmp_path / "a", frames=1, seed=3, min_vehicles=2, max_vehicles=2)
    other = make_demo_dataset(
        tmp_path / "b", frames=1, seed=3, min_vehicles=2, max_vehicles=2, **{setting: value}
    )
    assert (default / "label_2" / "000000.txt").read_text() == (
        other / "label_2" / "000000.txt"
    ).read_text()
    assert (default / "image_2" / "000000.png").read_bytes() != (
        other / "image_2" / "000000.png"
    ).read_bytes()
    assert json.loads((tmp_path / "b" / "synth.json").read_text())[setting] == value


def test_demo_scenes_turned_round_label_the_same_places_facing_the_other_way(tmp_path):
    import json

    from vehrecon_jax.data.kitti import read_labels

    plain = make_demo_dataset(tmp_path / "a", frames=1, seed=3, min_vehicles=2, max_vehicles=2)
    turned = make_demo_dataset(
        tmp_path / "b", frames=1, seed=3, min_vehicles=2, max_vehicles=2, turn_around=True
    )
    a = read_labels(plain / "label_2" / "000000.txt")
    b = read_labels(turned / "label_2" / "000000.txt")
    assert len(a) == len(b) > 0
    for x, y in zip(a, b, strict=True):
        np.testing.assert_allclose(x.location, y.location, atol=0.02)
        turn = (y.rotation_y - x.rotation_y) % (2 * np.pi)
        np.testing.assert_allclose(turn, np.pi, atol=0.02)
    assert json.loads((tmp_path / "b" / "synth.json").read_text())["turn_around"] is True
