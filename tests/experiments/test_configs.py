"""Each ablation config of experiments/configs loads with the package's loader and names its
variant (paper, "Test setup": Base, Base+S, Base+S+P+O, Base+K+W, Full; plus Full+refine).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from vehrecon_jax.config import VARIANTS, Config, load_config

CONFIGS = Path(__file__).resolve().parents[2] / "experiments" / "configs"


@pytest.mark.parametrize("variant", VARIANTS)
def test_config_loads_and_names_its_variant(variant):
    config = load_config(CONFIGS / f"{variant}.toml")
    assert config.energy.variant == variant
    # only Full+refine turns the gradient refinement on
    assert config.sampler.refine is (variant == "full_refine")


#: Weights files of ``vehrecon learn-weights`` (tests/experiments/test_learned_weights.py).
LEARNED_WEIGHTS = ("learned_weights", "learned_weights_base_k_w")


def test_one_config_per_variant_and_nothing_else():
    stems = sorted(p.stem for p in CONFIGS.glob("*.toml"))
    assert stems == sorted(VARIANTS + LEARNED_WEIGHTS)


@pytest.mark.parametrize("variant", VARIANTS)
def test_configs_change_only_the_variant_and_refinement(variant):
    """Every other parameter keeps the package's default, so the variants differ in terms only."""
    config = load_config(CONFIGS / f"{variant}.toml")
    default = Config()
    assert config.stereo == default.stereo
    assert config.scene == default.scene
    assert config.shape == default.shape
    assert config.cnn == default.cnn
    assert config.detect == default.detect
    for name in ("w_3d", "w_keypoint", "w_wireframe", "w_position", "w_orientation", "w_shape"):
        assert getattr(config.energy, name) == getattr(default.energy, name)
    assert config.smc.n_particles == 200
    assert config.smc.n_iterations == 10
    assert config.smc.n_seeds == 10


def test_long_schedule_file_is_the_package_constant_and_keeps_the_budget():
    """experiments/configs/schedules/long.toml changes the sampler schedule only, to
    ``LONG_SCHEDULE``, and spends no more energy evaluations than the paper's settings."""
    from vehrecon_jax.config import LONG_SCHEDULE, SMCConfig
    from vehrecon_jax.inference.smc import energy_evaluations

    config = load_config(CONFIGS / "schedules" / "long.toml")
    default = Config()
    assert dataclasses.replace(config, smc=default.smc) == default
    assert config.smc == dataclasses.replace(default.smc, **LONG_SCHEDULE)
    assert energy_evaluations(config.smc) <= energy_evaluations(SMCConfig())
    assert config.smc.n_iterations > SMCConfig().n_iterations


def test_calibrated_disparity_sigma_is_the_measured_value_and_nothing_else():
    """experiments/configs/calibration/sigma_disparity_rendered.toml sets only the 3D likelihood's
    sigma_disp, to the value experiments/disparity_noise.py measured on the learning scenes."""
    import json

    config = load_config(CONFIGS / "calibration" / "sigma_disparity_rendered.toml")
    default = Config()
    assert dataclasses.replace(config, stereo=default.stereo) == default
    assert config.stereo == dataclasses.replace(
        default.stereo, sigma_disparity_px=config.stereo.sigma_disparity_px
    )
    measured = json.loads(
        (CONFIGS.parents[1] / "docs" / "stereo" / "disparity_noise_learning.json").read_text()
    )
    # the file carries two decimals of the value the JSON rounds to three
    assert config.stereo.sigma_disparity_px == pytest.approx(
        measured["sigma_disparity_px"], abs=0.0051
    )
    assert "learn" in measured["root"]  # measured on the learning scenes, not the benchmark


def test_default_sigma_is_the_calibrated_one_and_the_paper_file_restores_1_px():
    calibrated = load_config(CONFIGS / "calibration" / "sigma_disparity_rendered.toml")
    assert calibrated == Config()  # the default is the value measured on the learning scenes
    paper = load_config(CONFIGS / "calibration" / "sigma_disparity_paper.toml")
    assert paper.stereo == dataclasses.replace(Config().stereo, sigma_disparity_px=1.0)
    assert dataclasses.replace(paper, stereo=Config().stereo) == Config()


def test_no_test_time_file_restores_the_own_box_and_changes_nothing_else():
    """experiments/configs/cnn/no_test_time.toml: the CNN reads the detection's own box only (the
    paper); every other field keeps the default."""
    config = load_config(CONFIGS / "cnn" / "no_test_time.toml")
    default = Config()
    assert dataclasses.replace(config, cnn=default.cnn) == default
    assert config.cnn == dataclasses.replace(default.cnn, test_time_boxes=1, test_time_mirror=False)
    assert (default.cnn.test_time_boxes, default.cnn.test_time_mirror) == (16, True)
