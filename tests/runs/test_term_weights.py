"""The learning of the term weights, without the sampler: the split check refuses held-out CAD
models, the step towards the fitted weights and the candidates' selection by hand."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.term_weights import check_split, interpolated, select_candidate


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
