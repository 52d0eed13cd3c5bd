"""Every JAX term agrees with its independent NumPy float64 reference on random scenes."""

from __future__ import annotations

import jax
import numpy as np
import pytest

from tests.energy.scenes import as_float64, jitted, jitted_value_and_grad, make_scene, perturb
from vehrecon_jax.config import EnergyConfig
from vehrecon_jax.energy import total
from vehrecon_jax.testing import reference
from vehrecon_jax.testing.models import box_model, ellipsoid_model

MODELS = {"box": box_model(), "ellipsoid": ellipsoid_model(n_vertices=40, n_edges=16)}
TERMS = ("3d", "keypoint", "wireframe", "position", "orientation", "shape", "shape_mean")


def _value_of(term):
    """The term's value through the same jitted value-and-gradient the robustness tests use."""
    value_and_grad = jitted_value_and_grad(total.TERMS[term])
    return lambda *args: value_and_grad(*args)[0]


@pytest.mark.parametrize("model_name", sorted(MODELS))
@pytest.mark.parametrize("term", TERMS)
@pytest.mark.parametrize("seed", [0, 1])
def test_term_matches_reference(term, model_name, seed):
    model = MODELS[model_name]
    obs, true_state = make_scene(model, seed=seed)
    state = perturb(true_state, seed + 100, scale=0.5)
    cfg = EnergyConfig()
    expected = reference.term_value(term, state, obs, model, cfg.sigma_model_m)
    with jax.enable_x64(True):
        value64 = float(jitted(total.TERMS[term])(*as_float64((state, obs, model)), cfg))
    value32 = float(_value_of(term)(state, obs, model, cfg))
    assert value64 == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert value32 == pytest.approx(expected, rel=2e-4, abs=2e-5)


@pytest.mark.parametrize("variant", ["base", "full"])
def test_total_matches_reference_sum(variant):
    model = MODELS["box"]
    obs, true_state = make_scene(model, seed=7)
    state = perturb(true_state, 3, scale=0.5)
    cfg = EnergyConfig(
        variant=variant,
        w_3d=0.5,
        w_position=2.0,
        w_shape=1.5,
        w_keypoint=0.7,
        w_wireframe=1.3,
        w_orientation=0.9,
    )
    weights = {
        "3d": 0.5,
        "keypoint": 0.7,
        "wireframe": 1.3,
        "position": 2.0,
        "orientation": 0.9,
        "shape": 1.5,
        "shape_mean": 1.5,
    }
    expected = sum(
        weights[name] * reference.term_value(name, state, obs, model)
        for name in reference.VARIANTS[variant]
    )
    with jax.enable_x64(True):
        energy = jax.jit(total.total_energy, static_argnums=3)
        value = float(energy(as_float64(state), as_float64(obs), as_float64(model), cfg))
    assert value == pytest.approx(expected, rel=1e-9, abs=1e-9)
    assert np.isfinite(value)
