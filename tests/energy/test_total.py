"""The total energy: variants, weights, term subsets, gradients, the learned shape model."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from tests.energy.scenes import all_finite, as_float64, make_scene, perturb
from vehrecon_jax.config import EnergyConfig, load_config
from vehrecon_jax.energy import total
from vehrecon_jax.errors import InputError
from vehrecon_jax.state import VehicleState
from vehrecon_jax.testing.models import box_model

MODEL = box_model()
OBS, STATE = make_scene(MODEL, seed=9)


def test_variants_follow_the_papers_test_setup():
    assert total.active_terms(EnergyConfig(variant="base")) == ("3d", "shape_mean")
    assert total.active_terms(EnergyConfig(variant="base_s")) == ("3d", "shape")
    assert set(total.active_terms(EnergyConfig(variant="base_s_p_o"))) == {
        "3d",
        "shape",
        "position",
        "orientation",
    }
    assert set(total.active_terms(EnergyConfig(variant="base_k_w"))) == {
        "3d",
        "keypoint",
        "wireframe",
        "shape_mean",
    }
    full = set(total.active_terms(EnergyConfig(variant="full")))
    assert full == {"3d", "keypoint", "wireframe", "position", "orientation", "shape"}
    assert total.active_terms(EnergyConfig(variant="full_refine")) == total.active_terms(
        EnergyConfig(variant="full")
    )


def test_term_subset_and_weights():
    cfg = EnergyConfig(terms=("shape", "orientation"), w_shape=2.0, w_orientation=0.5)
    values = total.energy_terms(STATE, OBS, MODEL, cfg)
    assert set(values) == {"shape", "orientation"}
    expected = 2.0 * values["shape"] + 0.5 * values["orientation"]
    assert float(total.total_energy(STATE, OBS, MODEL, cfg)) == pytest.approx(float(expected))
    zero = EnergyConfig(terms=("shape", "orientation"), w_shape=0.0, w_orientation=0.0)
    assert float(total.total_energy(STATE, OBS, MODEL, zero)) == 0.0


def test_terms_from_toml_are_a_hashable_tuple_and_validated(tmp_path):
    good = tmp_path / "e.toml"
    good.write_text('[energy]\nterms = ["3d", "position"]\nw_position = 2\n')
    cfg = load_config(good).energy
    assert cfg.terms == ("3d", "position") and hash(cfg)
    bad = tmp_path / "bad.toml"
    bad.write_text('[energy]\nterms = ["3d", "colour"]\n')
    with pytest.raises(InputError, match="bad.toml"):
        load_config(bad)


def test_energy_fn_vmaps_over_particles():
    cfg = EnergyConfig(variant="base")
    energy_fn = jax.jit(jax.vmap(total.make_energy_fn(MODEL, cfg), in_axes=(0, None)))
    states = [perturb(STATE, seed) for seed in range(4)]
    batch = jax.tree_util.tree_map(lambda *xs: jnp.stack(xs), *states)
    values = np.asarray(energy_fn(batch, OBS))
    expected = [
        float(energy_fn(jax.tree_util.tree_map(lambda x: x[None], s), OBS)[0]) for s in states
    ]  # the same function on batches of one
    assert len(set(np.round(values, 5))) == 4
    assert np.allclose(values, expected, rtol=1e-5, atol=1e-5)


def test_gradient_of_the_full_energy_matches_finite_differences():
    cfg = EnergyConfig(variant="full")
    with jax.enable_x64(True):
        obs, model = as_float64(OBS), as_float64(MODEL)
        state = as_float64(perturb(STATE, 4, 0.3))
        value_and_grad = jax.jit(
            jax.value_and_grad(lambda s: total.total_energy(s, obs, model, cfg))
        )

        def energy(s):
            return value_and_grad(s)[0]

        grad = value_and_grad(state)[1]
        rng = np.random.default_rng(0)
        h = 1e-6
        for field in ("translation", "heading", "shape"):
            value = getattr(state, field)
            direction = jnp.asarray(rng.normal(size=np.shape(value)))
            plus = state._replace(**{field: value + h * direction})
            minus = state._replace(**{field: value - h * direction})
            numeric = (float(energy(plus)) - float(energy(minus))) / (2 * h)
            analytic = float(jnp.sum(getattr(grad, field) * direction))
            assert numeric == pytest.approx(analytic, rel=1e-4, abs=1e-6), field


def test_with_the_learned_shape_model():
    shape = pytest.importorskip("vehrecon_jax.shape")
    try:
        model = shape.load_shape_model()
    except (FileNotFoundError, OSError) as exc:
        pytest.skip(f"learned shape asset not available: {exc}")
    obs, state = make_scene(model, seed=2, n_points=300, heatmap_size=16, noise=0.0)
    cfg = EnergyConfig(variant="full")

    def energy_and_terms(s):
        terms = total.energy_terms(s, obs, model, cfg)
        return sum(terms.values()), terms

    value_and_grad = jax.jit(jax.value_and_grad(energy_and_terms, has_aux=True))
    (value, terms), grad = value_and_grad(state)
    assert np.isfinite(float(value)) and all_finite(grad)
    assert float(terms["3d"]) < 1e-3  # surface samples at the true state
    moved = VehicleState(state.translation + jnp.array([0.5, 0.0]), state.heading, state.shape)
    assert float(value_and_grad(moved)[0][1]["3d"]) > 0.1
