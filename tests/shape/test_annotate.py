"""Template registration recovers a known shape (a template of other dimensions and type)."""

from __future__ import annotations

import numpy as np

from vehrecon_jax.shape import annotate, asm, outer_surface, templates
from vehrecon_jax.shape import topology as topo


def test_registration_fits_surface_and_keypoints_of_a_template_target():
    rng = np.random.default_rng(0)
    profile = templates.jitter_profile(templates.PROFILES["sedan"], rng, 0.04)
    truth = templates.template_keypoints(4.9, 1.85, 1.40, profile)
    mesh = annotate.template_mesh(truth)
    result = annotate.annotate_mesh(mesh, "sedan", "synthetic")
    initial = annotate.initial_keypoints(truth[: annotate.N_BODY], "sedan")
    d1_initial, d2_initial = annotate.surface_residual(
        initial, mesh, outer_surface.outer_faces(mesh)
    )
    assert result.residual_m < 0.02
    assert result.residual_cad_to_template_m < 0.5 * d1_initial
    assert result.residual_template_to_cad_m < 0.5 * d2_initial
    app = np.array([i for i in topo.APPEARANCE if i < annotate.N_BODY])
    before = asm.keypoint_rmse(initial[app], truth[app])
    after = asm.keypoint_rmse(result.keypoints[app], truth[app])
    assert after < 0.5 * before
    np.testing.assert_allclose(topo.mirror_points(result.keypoints), result.keypoints, atol=1e-5)


def test_parametric_body_matches_numpy_template():
    import jax.numpy as jnp

    for type_name in templates.TYPE_NAMES:
        p = templates.PROFILES[type_name]
        params = annotate.profile_parameters(p, (4.3, 1.8, 1.5))
        np.testing.assert_allclose(
            np.asarray(annotate.parametric_body(params)),
            templates.template_keypoints(4.3, 1.8, 1.5, p)[: annotate.N_BODY],
            atol=2e-5,
        )
    assert jnp.isfinite(annotate.parametric_body(params)).all()


def test_wheel_radius_from_tyre_chords():
    # points on a tyre disc of radius 0.33 at x = 1.2, on both sides
    rng = np.random.default_rng(0)
    angle = rng.uniform(0, 2 * np.pi, 20000)
    rad = 0.33 * np.sqrt(rng.uniform(0, 1, 20000))
    pts = np.stack([1.2 + rad * np.cos(angle), np.full(20000, 0.8), 0.33 + rad * np.sin(angle)], 1)
    assert abs(annotate.wheel_radius(pts, 1.2, 0.9) - 0.33) < 0.02
