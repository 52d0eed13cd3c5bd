"""The learning of the term weights, without the sampler: the split check refuses held-out CAD
models, the step towards the fitted weights and the candidates' selection by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.term_weights import (
    LearningSettings,
    check_split,
    interpolated,
    select_candidate,
    weights_toml,
)


def _root_with_models(tmp_path, models_by_frame):
    root = tmp_path / "scenes"
    (root / "image_2").mkdir(parents=True)
    (root / "vehicles").mkdir()
    for frame_id, models in models_by_frame.items():
        (root / "image_2" / f"{frame_id}.png").write_bytes(b"")
        records = {"vehicles": [{"cad_model": m} for m in models]}
        (root / "vehicles" / f"{frame_id}.json").write_text(json.dumps(records))
    return root


def _split(tmp_path):
    path = tmp_path / "split.json"
    path.write_text(
        json.dumps(
            {
                "learn": [{"model": "apollocar3d/a", "type": "SUV"}],
                "benchmark": [{"model": "apollocar3d/b", "type": "SUV"}],
            }
        )
    )
    return path


def test_split_refuses_a_held_out_model(tmp_path):
    root = _root_with_models(tmp_path, {"000000": ["apollocar3d/a"], "000001": ["apollocar3d/b"]})
    with pytest.raises(InputError, match=r"000001\.json.*held-out CAD model.*apollocar3d/b"):
        check_split(root, _split(tmp_path))


def test_split_accepts_the_learning_part(tmp_path):
    root = _root_with_models(tmp_path, {"000000": ["apollocar3d/a"], "000001": ["apollocar3d/a"]})
    check_split(root, _split(tmp_path))


def test_split_needs_records_and_a_split_file(tmp_path):
    root = _root_with_models(tmp_path, {})
    with pytest.raises(InputError, match="no vehicles"):
        check_split(root, _split(tmp_path))
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(InputError, match="not a split.json"):
        check_split(root, bad)


def test_split_refuses_a_frame_it_cannot_check(tmp_path):
    root = _root_with_models(tmp_path, {"000000": ["apollocar3d/a"]})
    (root / "image_2" / "000001.png").write_bytes(b"")  # a frame without a vehicles record
    with pytest.raises(InputError, match=r"000001\.json.*1 frame\(s\) without a record"):
        check_split(root, _split(tmp_path))
    (root / "vehicles" / "000001.json").write_text("[not json")
    with pytest.raises(InputError, match=r"000001\.json.*not a vehicles record"):
        check_split(root, _split(tmp_path))


def test_settings_are_checked_before_any_sampling():
    for options, match in (
        ({"select_by": "best"}, "--select-by must be one of"),
        ({"candidates": (0.5, 1.5)}, r"--candidates must lie in \(0, 1\]"),
        ({"candidates": ()}, "--candidates"),
        ({"max_loss_points": -1.0}, "loss guard"),
    ):
        with pytest.raises(InputError, match=match):
            LearningSettings(**options)


def _report(selected):
    summary = {"vehicles": 0}
    interval = {"mean": 0.8, "std": 0.1, "p2.5": 0.6, "p97.5": 1.05}
    return {
        "variant": "full",
        "vehicles": 10,
        "frames": 4,
        "root": "scenes",
        "selection": {
            "selected": selected,
            "rule": "rule",
            "candidates": [{"name": "config", "sampler_on_learning_scenes": summary}],
        },
        "bootstrap": {"3d": interval},
        "fit_bootstrap": {"3d": {**interval, "mean": 0.5}},
        "fit_weights": {"3d": 0.55},
    }


def test_weights_file_states_the_ranking_fit_when_the_config_is_kept():
    kept = weights_toml(["3d"], [1.0], _report("config"), "vehrecon learn-weights ...")
    assert "# (the config's own weights were kept; the ranking fit, alpha 1, was:)" in kept
    assert "#   3d: 0.550, bootstrap 0.500 +- 0.100 [0.600, 1.050]" in kept
    assert kept.endswith("[energy]\nw_3d = 1\n")
    moved = weights_toml(["3d"], [0.8], _report("alpha=1"), "vehrecon learn-weights ...")
    assert "ranking fit" not in moved and moved.endswith("w_3d = 0.8\n")


def test_interpolated_by_hand():
    start = np.ones(3)
    fitted = np.array([2.5, 7.0, 0.5])  # term 1 uninformative: held at its start
    informative = np.array([True, False, True])
    np.testing.assert_allclose(
        interpolated(start, fitted, informative, 1.0), [1.666667, 1, 0.333333], rtol=1e-5
    )
    # alpha 0.5: (1.75, 0.75) -> mean 1 -> (1.4, 0.6)
    np.testing.assert_allclose(interpolated(start, fitted, informative, 0.5), [1.4, 1.0, 0.6])
    np.testing.assert_allclose(interpolated(start, fitted, informative, 0.0), start)


def test_interpolated_keeps_a_config_that_is_not_mean_one():
    # a config's own weights (alpha 0) come back unchanged, not rescaled to mean 1
    start = np.array([2.0, 1.0, 1.0])
    fitted = np.array([0.5, 3.0, 1.5])
    informative = np.array([True, False, True])
    np.testing.assert_allclose(interpolated(start, fitted, informative, 0.0), [2.0, 1.0, 1.0])
    # alpha 1: the fitted ratio 1 : 3, scaled to start's informative total 3 -> (0.75, 2.25)
    np.testing.assert_allclose(interpolated(start, fitted, informative, 1.0), [0.75, 1.0, 2.25])
    # alpha 0.5: (1.25, 1.25) totals 2.5 -> x 3 / 2.5 -> (1.5, 1.5)
    np.testing.assert_allclose(interpolated(start, fitted, informative, 0.5), [1.5, 1.0, 1.5])


def _candidate(name, t75, theta5, both, median=0.3):
    summary = {
        "vehicles": 10,
        "t75_percent": t75,
        "theta5_percent": theta5,
        "t75_theta5_percent": both,
        "median_position_m": median,
    }
    return {"name": name, "alpha": 0.0, "sampler_on_learning_scenes": summary}


def test_selection_guards_t75_and_theta5():
    config = _candidate("config", 80.0, 90.0, 70.0)
    better_but_loses_heading = _candidate("a", 90.0, 85.0, 78.0)
    modest = _candidate("b", 83.0, 88.5, 73.0)
    assert select_candidate([config, better_but_loses_heading, modest], 2.0)["name"] == "b"
    assert select_candidate([config, better_but_loses_heading], 2.0)["name"] == "config"
    assert select_candidate([config, better_but_loses_heading], 6.0)["name"] == "a"
    # a tie on t75+theta5 goes to the lower median position error
    tie = _candidate("c", 83.0, 88.5, 73.0, median=0.2)
    assert select_candidate([config, modest, tie], 2.0)["name"] == "c"


def test_selection_by_median_position():
    config = _candidate("config", 80.0, 90.0, 70.0, median=0.5)
    closer = _candidate("a", 80.0, 89.0, 65.0, median=0.4)
    closest_but_loses_t75 = _candidate("b", 77.0, 90.0, 66.0, median=0.3)
    candidates = [config, closer, closest_but_loses_t75]
    assert select_candidate(candidates, 2.0, by="median_position")["name"] == "a"
    assert select_candidate(candidates, 2.0)["name"] == "config"
