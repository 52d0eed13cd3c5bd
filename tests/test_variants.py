"""One table of variants: every ablation variant resolves to the same terms in the config, the
energy, the pipeline, the benchmark and the experiments, and ``full_refine`` refines however its
config is built (issue 18)."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import pytest

from tests.experiments.scripts import load_script
from vehrecon_jax import cli, variants
from vehrecon_jax.benchmark import suite
from vehrecon_jax.commands.reconstruct import resolve_config
from vehrecon_jax.config import (
    REFINING_VARIANTS,
    VARIANTS,
    Config,
    EnergyConfig,
    SMCConfig,
    from_dict,
    load_config,
    smc_for_variant,
)
from vehrecon_jax.energy.total import TERMS, VARIANT_TERMS, active_terms
from vehrecon_jax.pipeline import energy_config_for

CONFIGS = Path(__file__).resolve().parents[1] / "experiments" / "configs"


@pytest.fixture(scope="module")
def ablation():
    return load_script("ablation")


def test_every_table_names_the_same_variants(ablation):
    # one table: the config, the energy and the pipeline read vehrecon_jax.variants
    assert VARIANTS is variants.VARIANTS and VARIANT_TERMS is variants.VARIANT_TERMS
    assert tuple(TERMS) == variants.ENERGY_TERMS  # a function for every term name
    assert set(variants.CNN_TERMS) <= set(variants.ENERGY_TERMS)
    for terms in VARIANT_TERMS.values():
        assert set(terms) <= set(variants.ENERGY_TERMS)
    assert tuple(VARIANT_TERMS) == VARIANTS
    assert tuple(ablation.VARIANT_TITLES) == VARIANTS
    assert suite.BenchSettings().variants == VARIANTS
    assert set(REFINING_VARIANTS) <= set(VARIANTS)
    for variant in VARIANTS:
        assert (CONFIGS / f"{variant}.toml").is_file(), variant


@pytest.mark.parametrize("variant", VARIANTS)
def test_a_variant_has_the_same_terms_everywhere(variant):
    expected = VARIANT_TERMS[variant]
    from_file = load_config(CONFIGS / f"{variant}.toml")
    assert from_file.energy.variant == variant
    assert active_terms(from_file.energy) == expected
    # the pipeline with a CNN runs the variant's terms as they are
    assert active_terms(energy_config_for(from_file.energy, has_cnn=True)) == expected
    # the command line's --variant gives the experiment file's config
    args = cli.build_parser("reconstruct").parse_args(
        ["reconstruct", "--root", "r", "--out", "o", "--variant", variant]
    )
    assert resolve_config(args) == from_file
    # the benchmark times the same energy
    assert active_terms(EnergyConfig(variant=variant)) == expected


@pytest.mark.parametrize("variant", VARIANTS)
def test_refinement_follows_the_variant_however_the_config_is_built(variant, tmp_path):
    refines = variant in REFINING_VARIANTS
    toml = tmp_path / "v.toml"
    toml.write_text(f'[energy]\nvariant = "{variant}"\n')  # no [smc] section at all
    built = {
        "constructor": Config(energy=EnergyConfig(variant=variant)),
        "replace": dataclasses.replace(Config(), energy=EnergyConfig(variant=variant)),
        "overrides": load_config(None, {"energy": {"variant": variant}}),
        "toml": load_config(toml),
        "from_dict": from_dict(Config, {"energy": {"variant": variant}}),
        "experiment file": load_config(CONFIGS / f"{variant}.toml"),
    }
    for how, config in built.items():
        assert config.sampler.refine is refines, how
    # the default config refines (full_refine): another variant put in its place does not
    assert Config().sampler.refine
    assert (
        dataclasses.replace(Config(), energy=EnergyConfig(variant=variant)).sampler.refine
        is refines
    )
    # the benchmark times each variant's sampler through the same rule
    assert suite.smc_for_variant is smc_for_variant
    assert suite.smc_for_variant(SMCConfig(), variant).refine is refines
    # refinement asked for explicitly stays on for every variant
    assert smc_for_variant(SMCConfig(refine=True), variant).refine is True
