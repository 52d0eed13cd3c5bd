"""experiments/cnn_test_time.py's helpers on hand-computed cases (the CNN run itself is an
experiment, not a test)."""

from __future__ import annotations

import pytest

from tests.experiments.scripts import load_script
from vehrecon_jax.config import CNNConfig


@pytest.fixture(scope="module")
def script():
    return load_script("cnn_test_time")


def test_box_iou_by_hand(script):
    assert script.box_iou((0, 0, 2, 2), (1, 1, 3, 3)) == pytest.approx(1 / 7)
    assert script.box_iou((0, 0, 1, 1), (2, 2, 3, 3)) == 0.0
    assert script.box_iou((0, 0, 1, 1), (0, 0, 1, 1)) == 1.0


def test_summary_shares_and_medians(script):
    names = list(script.SETTINGS)
    rows = [{"error_deg": {n: e for n in names}} for e in (10.0, 100.0, 170.0, 20.0)]
    table = script.summary(rows)
    row = table[names[0]]
    assert row["n"] == 4
    assert row["within_22_5_pct"] == 50.0
    assert row["front_back_pct"] == 25.0
    assert row["beyond_90_pct"] == 50.0
    assert row["median_deg"] == pytest.approx(60.0)


def test_the_default_is_one_of_the_compared_settings(script):
    cnn = CNNConfig()
    default = (cnn.test_time_boxes, cnn.test_time_jitter, cnn.test_time_mirror)
    assert default in script.SETTINGS.values()
