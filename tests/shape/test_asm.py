"""ASM learning: PCA exactness, normal equations of the type modes, ordering of the modes."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.shape import asm, templates


@pytest.fixture(scope="module")
def template_fit():
    exemplars, labels = templates.template_exemplars()
    return exemplars, labels, asm.learn_asm(exemplars, labels, templates.TYPE_NAMES)


def test_all_components_reproduce_exemplars_exactly(template_fit):
    exemplars, _, fit = template_fit
    assert fit.n_components == len(exemplars) - 1
    basis = fit.basis()
    gamma = asm.project(fit.mean, basis, exemplars)
    np.testing.assert_allclose(asm.reconstruct(fit.mean, basis, gamma), exemplars, atol=1e-9)
    # gamma are in standard deviations: unit sample variance per component
    np.testing.assert_allclose(gamma.var(axis=0, ddof=1), 1.0, rtol=1e-6)


def test_components_are_orthonormal_and_sorted(template_fit):
    _, _, fit = template_fit
    e = fit.components.reshape(fit.n_components, -1)
    np.testing.assert_allclose(e @ e.T, np.eye(fit.n_components), atol=1e-9)
    assert np.all(np.diff(fit.sigmas) <= 0)


@pytest.mark.parametrize("n", [1, 3, 5])
def test_type_modes_satisfy_normal_equations(template_fit, n):
    _, _, fit = template_fit
    a = fit.basis(n).reshape(n, -1).T
    modes = fit.type_modes(n)
    for t in range(len(fit.type_names)):
        residual = (fit.type_means[t] - fit.mean).ravel() - a @ modes[t]
        np.testing.assert_allclose(a.T @ residual, 0.0, atol=1e-8)


@given(st.integers(2, 12), st.integers(0, 10_000))
def test_normal_equations_on_random_data(n_exemplars, seed):
    rng = np.random.default_rng(seed)
    x = rng.normal(size=(n_exemplars, 5, 3))
    labels = [("a", "b")[i % 2] for i in range(n_exemplars)]
    fit = asm.learn_asm(x, labels)
    n = fit.n_components
    a = fit.basis(n).reshape(n, -1).T
    modes = fit.type_modes(n)
    for t in range(len(fit.type_names)):
        r = (fit.type_means[t] - fit.mean).ravel() - a @ modes[t]
        np.testing.assert_allclose(a.T @ r, 0.0, atol=1e-8)
    gamma = asm.project(fit.mean, fit.basis(), x)
    np.testing.assert_allclose(asm.reconstruct(fit.mean, fit.basis(), gamma), x, atol=1e-8)


def test_type_mode_dimensions_follow_data(template_fit):
    """The modes reproduce the types' dimension ordering: van and SUV taller than compact, van and
    truck longer than compact, sports lowest."""
    _, _, fit = template_fit
    modes = fit.type_modes(3)
    dims = {
        t: templates.keypoint_dimensions(asm.reconstruct(fit.mean, fit.basis(3), g))
        for t, g in zip(fit.type_names, modes, strict=True)
    }
    assert dims["van"][2] > dims["compact"][2] + 0.15
    assert dims["van"][0] > dims["compact"][0] + 0.3
    assert dims["truck"][0] > dims["sedan"][0]
    assert dims["SUV"][2] > dims["sedan"][2]
    assert min(dims, key=lambda t: dims[t][2]) == "sports"


def test_type_fit_rmse_decreases_to_zero(template_fit):
    _, _, fit = template_fit
    rmse = asm.type_fit_rmse(fit)
    assert np.all(np.diff(rmse, axis=1) <= 1e-9)
    np.testing.assert_allclose(rmse[:, -1], 0.0, atol=1e-9)


def test_heldout_rmse_decreases_with_components():
    exemplars, labels = templates.template_exemplars()
    h = asm.heldout_rmse(exemplars[::2], labels[::2], (1, 3, 10))
    assert h[1] > h[3] > h[10] > 0


def test_cad_asset_type_modes_follow_the_cad_data():
    """Committed CAD-learned asset: the n_s = 3 type modes order the dimensions as the type means
    of the annotated CAD exemplars do (van taller and longer than compact, truck longer than
    sedan, SUV taller than sedan and compact, sedan longer than compact)."""
    from vehrecon_jax.shape import asset

    arrays = asset.read_asset(asset.packaged_asset(asset.CAD_ASSET))
    fit = asset.fit_from_arrays(arrays)
    modes = fit.type_modes(3)
    mode_dims = {
        t: templates.keypoint_dimensions(asm.reconstruct(fit.mean, fit.basis(3), g))
        for t, g in zip(fit.type_names, modes, strict=True)
    }
    data_dims = dict(
        zip(fit.type_names, templates.keypoint_dimensions(fit.type_means), strict=True)
    )
    length, height = 0, 2
    orderings = [
        ("van", "compact", height),
        ("van", "compact", length),
        ("truck", "sedan", length),
        ("SUV", "sedan", height),
        ("SUV", "compact", height),
        ("sedan", "compact", length),
    ]
    for big, small, axis in orderings:
        assert data_dims[big][axis] > data_dims[small][axis], (big, small, axis)  # data says so
        assert mode_dims[big][axis] > mode_dims[small][axis] + 0.05, (big, small, axis)
