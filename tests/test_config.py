"""Config: defaults are the paper's, bad keys and values are named, configs are static-hashable."""

from __future__ import annotations

import dataclasses

import pytest

from vehrecon_jax.config import Config, dumps_toml, load_config
from vehrecon_jax.errors import InputError


def test_defaults_are_the_papers_but_two_measured_choices():
    cfg = load_config()
    assert (cfg.smc.n_particles, cfg.smc.n_iterations, cfg.smc.n_seeds) == (200, 10, 10)
    assert cfg.smc.shrink == 0.85 and cfg.scene.cell_size_m == 0.25
    assert cfg.shape.n_components == 3 and cfg.energy.sigma_model_m == 0.10
    assert all(getattr(cfg.energy, f"w_{n}") == 1.0 for n in ("3d", "keypoint", "wireframe"))
    # beyond the paper (docs/results.md, Part 0d): SGBM's measured sigma_disp (paper: 1 px) and
    # the paper's Full energy with the seeds refined (paper: "full" without refinement)
    assert cfg.stereo.sigma_disparity_px == 0.39
    assert cfg.energy.variant == "full_refine" and cfg.sampler.refine and not cfg.smc.refine
    assert cfg.cnn.enabled


def test_config_is_frozen_and_hashable():
    cfg = load_config()
    hash(cfg)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.smc.n_particles = 3  # type: ignore[misc]


def test_load_partial_toml(tmp_path):
    path = tmp_path / "c.toml"
    path.write_text('seed = 3\n[energy]\nvariant = "base_s"\nw_3d = 2\n[smc]\nn_particles = 100\n')
    cfg = load_config(path)
    assert cfg.seed == 3 and cfg.energy.variant == "base_s" and cfg.smc.n_particles == 100
    assert isinstance(cfg.energy.w_3d, float) and cfg.energy.w_3d == 2.0
    assert cfg.smc.n_iterations == 10  # untouched default


def test_unknown_key_is_named(tmp_path):
    path = tmp_path / "typo.toml"
    path.write_text("[smc]\nn_particle = 100\n")
    with pytest.raises(InputError, match=r"typo\.toml: unknown key \[smc\]\.n_particle"):
        load_config(path)


def test_wrong_type_is_named(tmp_path):
    path = tmp_path / "t.toml"
    path.write_text('[smc]\nn_particles = "many"\n')
    with pytest.raises(InputError, match=r"\[smc\]\.n_particles: expected int, got str 'many'"):
        load_config(path)


def test_invalid_value_is_named(tmp_path):
    path = tmp_path / "v.toml"
    path.write_text('[energy]\nvariant = "everything"\n')
    with pytest.raises(InputError, match=r"v\.toml: \[energy\]: variant must be one of"):
        load_config(path)


def test_bad_toml_and_missing_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[smc\n")
    with pytest.raises(InputError, match=r"broken\.toml: not valid TOML"):
        load_config(path)
    with pytest.raises(InputError, match="does not exist"):
        load_config(tmp_path / "nope.toml")


def test_dump_and_reload_roundtrip(tmp_path):
    cfg = load_config(overrides={"smc": {"n_particles": 60, "n_seeds": 6}, "seed": 9})
    path = tmp_path / "round.toml"
    path.write_text(dumps_toml(cfg))
    assert load_config(path) == cfg
    assert load_config(path) != Config()


def test_cnn_weights_names_shipped_none_or_a_folder():
    from vehrecon_jax.config import SHIPPED_CNN, CNNConfig

    assert not CNNConfig(weights="").enabled and CNNConfig(weights="").weights_path == ""
    assert not CNNConfig(weights="none").enabled and not CNNConfig(weights=" None ").enabled
    shipped = CNNConfig(weights="shipped")
    assert shipped.enabled and shipped.weights_path == str(SHIPPED_CNN)
    assert CNNConfig(weights="some/folder").weights_path == "some/folder"


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("split_width_m", "nan", "not NaN"),
        ("structure_height_m", "nan", "not NaN"),
        ("split_width_m", "-1.0", "split_width_m"),
        ("mask_top_margin_m", "-0.1", "mask_top_margin_m"),
        ("structure_min_fraction", "1.5", "structure_min_fraction"),
        ("max_width_m", "nan", "max_width_m must be a number"),
        ("label_box_margin_m", "nan", "label_box_margin_m must be a number"),
        ("split_valley_ratio", "nan", "split_valley_ratio must be a number"),
        ("max_width_m", "-1.0", "max_width_m must be positive"),
        ("min_box_width_m", "-0.1", "min_box_width_m must be >= 0"),
        ("min_top_m", "3.0", "min_top_m <= max_top_m"),
        ("split_valley_ratio", "1.5", "split_valley_ratio"),
        ("min_cluster_points", "-5", "min_cluster_points must be an integer >= 1"),
        ("min_cell_points", "0", "min_cell_points must be an integer >= 1"),
    ],
)
def test_detector_rules_are_checked_with_the_file_named(tmp_path, key, value, message):
    path = tmp_path / "bad.toml"
    path.write_text(f"[detect]\n{key} = {value}\n")
    with pytest.raises(InputError, match=message) as info:
        load_config(path)
    assert "bad.toml" in str(info.value)


def test_switched_off_rules_round_trip_through_toml(tmp_path):
    """inf (a rule switched off) is written and read back as TOML's inf."""
    config = Config()
    assert config.detect.split_width_m == float("inf")
    path = tmp_path / "config.toml"
    path.write_text(dumps_toml(config))
    assert load_config(path) == config
