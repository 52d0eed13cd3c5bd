"""vehrecon learn-weights: the split check, an end-to-end run on rendered frames, --resume, and
the weights file as --energy-weights of reconstruct."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.runs.test_term_weights import _root_with_models, _split
from tests.test_demo import demo_root  # noqa: F401  (session fixture)
from vehrecon_jax import cli
from vehrecon_jax.config import energy_weights_overrides, load_config
from vehrecon_jax.errors import InputError

SMALL = "[smc]\nn_particles = 30\nn_iterations = 3\nn_seeds = 3\n"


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
    # the ranking fit's own interval (alpha 1) beside the selected weights' one
    assert set(report["fit_bootstrap"]) == set(report["terms"])
    for interval in report["fit_bootstrap"].values():
        assert interval["p2.5"] <= interval["p97.5"] and interval["std"] >= 0
    assert report["fit_bootstrap"]["shape"]["std"] == 0.0  # not informative: kept at 1
    if selection["selected"] == "alpha=1":
        assert report["fit_bootstrap"] == report["bootstrap"]

    cached = sorted((tmp_path / "learned" / "weights.toml.cache").rglob("*.npz"))
    assert len(cached) == 6  # (2 rounds + 1 candidate) x 2 frames
    stamps = [p.stat().st_mtime_ns for p in cached]
    assert cli.main([*argv, "--resume"]) == 0
    assert [p.stat().st_mtime_ns for p in cached] == stamps
    again = json.loads((tmp_path / "learned" / "weights.toml.report.json").read_text())
    assert again["weights"] == report["weights"]

    # --resume with settings that change a frame's draws refuses the cache, naming the change
    changed = [*argv[: argv.index("--per-kind") + 1], "2", *argv[argv.index("--per-kind") + 2 :]]
    capsys.readouterr()
    assert cli.main([*changed, "--resume"]) == 2
    err = capsys.readouterr().err
    assert "cached with other settings" in err and "per_kind: 3 -> 2" in err
    assert [p.stat().st_mtime_ns for p in cached] == stamps
    records = sorted((tmp_path / "learned" / "weights.toml.cache").rglob("settings.json"))
    assert [r.parent.name for r in records] == ["candidate0_alpha1", "round0", "round1"]
    # round 1 was sampled with round 0's weights, and its record says so
    round1 = json.loads(records[2].read_text())
    assert round1["settings"]["per_kind"] == 3
    assert (
        round1["config"]["config_sha256"]
        != json.loads(records[1].read_text())["config"]["config_sha256"]
    )
