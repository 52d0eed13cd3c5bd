"""experiments/cnn_end_pairs.py's pairing and figures on hand-made cases (the CNN run itself is
an experiment, not a test)."""

from __future__ import annotations

import numpy as np
import pytest

from tests.experiments.scripts import load_script


@pytest.fixture(scope="module")
def script():
    return load_script("cnn_end_pairs")


def test_end_seen_by_hand(script):
    got = script.end_seen([0.0, 29.0, 331.0, 31.0, 150.0, 151.0, 209.0, 90.0, 360.0])
    assert list(got) == ["front", "front", "front", "side", "side", "rear", "rear", "side", "front"]


def test_angular_difference_wraps(script):
    np.testing.assert_allclose(
        script.angular_difference_deg(
            np.radians([350.0, 0.0, 90.0]), np.radians([10.0, 180.0, 90.0])
        ),
        [20.0, 180.0, 0.0],
        atol=1e-9,
    )


def test_pairs_only_frames_with_the_same_crops(script):
    plain = {
        "frame": np.array([0, 0, 1, 1, 2, 3]),
        "distance_m": np.array([10.0, 20.0, 5.0, 6.0, 7.0, 8.0]),
    }
    turned = {
        # frame 0 kept (same distances), frame 1 lost a crop, frame 2 a different vehicle,
        # frame 3 kept, frame 4 only here
        "frame": np.array([0, 0, 1, 2, 3, 4]),
        "distance_m": np.array([10.0, 20.0, 5.0, 9.0, 8.0, 1.0]),
    }
    i, j = script.pair_indices(plain, turned)
    np.testing.assert_array_equal(i, [0, 1, 5])
    np.testing.assert_array_equal(j, [0, 1, 4])


def test_pair_figures_by_hand(script):
    r = np.radians
    truth_a = r(np.array([0.0, 10.0, 180.0, 90.0]))
    truth_b = truth_a + np.pi
    # pair 0: both right; pair 1: both read as fronts (blind, b wrong); pair 2: both wrong
    # (read the other way round: not blind); pair 3: a 30 deg off, b right
    mode_a = r(np.array([5.0, 15.0, 0.0, 120.0]))
    mode_b = r(np.array([180.0, 20.0, 180.0, 270.0]))
    got = script.pair_figures(mode_a, mode_b, truth_a, truth_b)
    assert got["pairs"] == 4
    assert got["front_back"] == pytest.approx(3 / 8)
    assert got["end_blind"] == pytest.approx(1 / 4)
    assert got["vp22_5"] == pytest.approx(4 / 8)
    assert script.pair_figures(mode_a[:0], mode_b[:0], truth_a[:0], truth_b[:0]) == {"pairs": 0}


def test_summarise_splits_by_end_and_distance(script):
    r = np.radians
    truth_a = r(np.array([0.0, 180.0, 180.0, 90.0]))
    mode = truth_a.copy()
    got = script.summarise(mode, mode + np.pi, truth_a, truth_a + np.pi, np.array([30, 30, 10, 40]))
    assert got["all"]["pairs"] == 4
    assert got["front"]["pairs"] == 1 and got["front beyond 25 m"]["pairs"] == 1
    assert got["rear"]["pairs"] == 2 and got["rear beyond 25 m"]["pairs"] == 1
    assert got["side"]["pairs"] == 1 and got["all"]["front_back"] == 0.0
