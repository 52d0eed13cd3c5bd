"""vehrecon learn-weights: the split check, an end-to-end run on rendered frames, --resume, and
the weights file as --energy-weights of reconstruct."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.test_demo import demo_root  # noqa: F401  (session fixture)
from vehrecon_jax import cli
from vehrecon_jax.commands.learn_weights import check_split, interpolated, select_candidate
from vehrecon_jax.config import energy_weights_overrides, load_config
from vehrecon_jax.errors import InputError

SMALL = "[smc]\nn_particles = 30\nn_iterations = 3\nn_seeds = 3\n"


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


def test_cli_refuses_held_out_scenes(tmp_path, capsys):
    root = _root_with_models(tmp_path, {"000000": ["apollocar3d/b"]})
    argv = ["learn-weights", "--root", str(root), "--out", str(tmp_path / "w.toml")]
    assert cli.main([*argv, "--held-out", str(_split(tmp_path))]) == 2
    assert "held-out CAD model" in capsys.readouterr().err
    assert not (tmp_path / "w.toml").exists()


def test_energy_weights_file_holds_weights_only(tmp_path):
    good = tmp_path / "good.toml"
    good.write_text("# learned\n[energy]\nw_3d = 2.0\nw_wireframe = 0.5\n")
    assert energy_weights_overrides(good) == {"energy": {"w_3d": 2.0, "w_wireframe": 0.5}}
    for text, match in (
        ('[energy]\nvariant = "base"\n', "may set only"),
        ("[smc]\nn_particles = 3\n", "only"),
        ("[energy\n", "not valid TOML"),
    ):
        bad = tmp_path / "bad.toml"
        bad.write_text(text)
        with pytest.raises(InputError, match=match):
            energy_weights_overrides(bad)
    with pytest.raises(InputError, match="does not exist"):
        energy_weights_overrides(tmp_path / "missing.toml")


def test_learn_weights_end_to_end(tmp_path, demo_root, capsys):  # noqa: F811
    config = tmp_path / "small.toml"
    config.write_text(SMALL)
    out = tmp_path / "learned" / "weights.toml"
    argv = [
        "learn-weights",
        "--root",
        str(demo_root),
        "--out",
        str(out),
        "--config",
        str(config),
        "--cnn-weights",
        "none",
        "--variant",
        "base_s_p_o",
        "--rounds",
        "2",
        "--per-kind",
        "3",
        "--bootstrap",
        "5",
        "--candidates",
        "1",
        "--no-progress",
    ]
    assert cli.main(argv) == 0
    assert "learned weights" in capsys.readouterr().out
    report = json.loads((tmp_path / "learned" / "weights.toml.report.json").read_text())
    # without a CNN the orientation term drops out of Base+S+P+O
    assert report["terms"] == ["3d", "shape", "position"]
    weights = np.array([report["weights"][t] for t in report["terms"]])
    assert np.all(weights >= 0)
    # every state of a vehicle shares its shape coefficients: the shape prior cannot be learned
    assert report["informative"] == {"3d": True, "shape": False, "position": True}
    assert report["weights"]["shape"] == 1.0
    assert np.mean([report["weights"]["3d"], report["weights"]["position"]]) == pytest.approx(1.0)
    assert report["frames"] == 2 and report["vehicles"] >= 2
    assert len(report["rounds"]) == 2
    # round 1's sampler ran with round 0's weights
    assert report["rounds"][1]["sampler_weights"] == report["rounds"][0]["weights"]
    assert report["rounds"][0]["sampler_weights"] == {"3d": 1.0, "shape": 1.0, "position": 1.0}
    assert set(report["truth_beats_all_wrong"]) == {"paper", "learned", "fit"}
    assert report["cad_models"] and all(m.startswith("template-") for m in report["cad_models"])
    assert (tmp_path / "learned" / "weights.png").stat().st_size > 0

    # the TOML is a weights file for --energy-weights (and a --config)
    overrides = energy_weights_overrides(out)
    assert overrides["energy"]["w_3d"] == pytest.approx(report["weights"]["3d"], rel=1e-5)
    assert load_config(out).energy.w_position == pytest.approx(
        report["weights"]["position"], rel=1e-5
    )

    # --resume keeps every cached frame and refits to the same weights
    selection = report["selection"]
    assert [c["name"] for c in selection["candidates"]] == ["config", "alpha=1"]
    chosen = next(c for c in selection["candidates"] if c["name"] == selection["selected"])
    assert chosen["weights"] == report["weights"]
    assert selection["candidates"][1]["weights"] == pytest.approx(report["fit_weights"])

    cached = sorted((tmp_path / "learned" / "weights.toml.cache").rglob("*.npz"))
    assert len(cached) == 6  # (2 rounds + 1 candidate) x 2 frames
    stamps = [p.stat().st_mtime_ns for p in cached]
    assert cli.main([*argv, "--resume"]) == 0
    assert [p.stat().st_mtime_ns for p in cached] == stamps
    again = json.loads((tmp_path / "learned" / "weights.toml.report.json").read_text())
    assert again["weights"] == report["weights"]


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
