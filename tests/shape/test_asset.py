"""The shipped template asset, the loader and ``synthesize``."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from vehrecon_jax.config import ShapeConfig
from vehrecon_jax.errors import InputError
from vehrecon_jax.shape import asm, asset, load_shape_model, load_shape_model_from_config
from vehrecon_jax.shape import topology as topo
from vehrecon_jax.shape.model import synthesize


@pytest.fixture(scope="module")
def model():
    return load_shape_model()


def test_default_asset_loads_with_contract_shapes(model):
    k = topo.N_KEYPOINTS
    assert model.mean.shape == (k, 3) and model.basis.shape == (3, k, 3)
    assert model.type_modes.shape == (7, 3) and len(model.type_names) == 7
    assert model.visibility_keypoints.shape[1:] == (360, k)
    assert model.visibility_edges.shape[1:] == (360, len(topo.EDGES))
    assert model.edge_sides.shape == (len(topo.EDGES), 4)
    assert model.keypoint_names == topo.KEYPOINT_NAMES
    assert model.appearance.shape == (36,)
    assert float(jnp.max(model.elevations)) < np.deg2rad(30)


def test_config_path_and_components():
    cfg = ShapeConfig(asm_path=str(asset.packaged_asset()), n_components=5)
    m = load_shape_model_from_config(cfg)
    assert m.n_components == 5
    with pytest.raises(InputError):
        load_shape_model(n_components=1000)
    with pytest.raises(InputError):
        load_shape_model("/nonexistent/asm.npz")


def test_asset_reproduces_its_exemplars():
    arrays = asset.read_asset(asset.packaged_asset())
    fit = asset.fit_from_arrays(arrays)
    x = arrays["exemplars"].astype(np.float64)
    gamma = asm.project(fit.mean, fit.basis(), x)
    np.testing.assert_allclose(asm.reconstruct(fit.mean, fit.basis(), gamma), x, atol=2e-5)


def test_synthesize_is_jittable_and_differentiable(model):
    gamma = jnp.array([0.5, -1.0, 0.25])
    eager = synthesize(model, gamma)
    jitted = jax.jit(synthesize)(model, gamma)
    np.testing.assert_allclose(jitted, eager, atol=1e-6)

    def height(g):
        return jnp.max(synthesize(model, g)[:, 2])

    grad = jax.grad(height)(gamma)
    assert grad.shape == (3,) and bool(jnp.all(jnp.isfinite(grad)))
    # linear model: the Jacobian is the basis
    jac = jax.jacobian(lambda g: synthesize(model, g))(gamma)
    np.testing.assert_allclose(jac, jnp.moveaxis(model.basis, 0, -1), atol=1e-6)
    np.testing.assert_allclose(synthesize(model, jnp.zeros(3)), model.mean, atol=1e-7)


@pytest.mark.parametrize("name", [asset.TEMPLATE_ASSET, asset.CAD_ASSET])
def test_shipped_visibility_tables(name):
    """Both shipped assets: pure left view hides the right wheels, a view from behind the lights."""
    m = load_shape_model(asset.packaged_asset(name))
    vis = np.asarray(m.visibility_keypoints)
    idx = topo.keypoint_index
    for e in range(vis.shape[0]):
        assert vis[e, 90, idx("wheel.front.left")] and vis[e, 90, idx("wheel.back.left")]
        assert not vis[e, 90, idx("wheel.front.right")] and not vis[e, 90, idx("wheel.back.right")]
        for side in ("left", "right"):
            assert vis[e, 0, idx(f"front_face.belt.{side}")]
            assert not vis[e, 180, idx(f"front_face.belt.{side}")]
            assert not vis[e, 180, idx(f"front_bumper.belt.{side}")]
