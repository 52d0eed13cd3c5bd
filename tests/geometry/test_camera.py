"""Stereo rig: projection / triangulation inverse pair, depth uncertainty, P-matrix parsing."""

from __future__ import annotations

import jax
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from vehrecon_jax.geometry import camera

P2 = np.array(
    [[721.5377, 0, 609.5593, 44.85728], [0, 721.5377, 172.854, 0.2163791], [0, 0, 1, 2.745884e-3]]
)
P3 = np.array(
    [[721.5377, 0, 609.5593, -339.5242], [0, 721.5377, 172.854, 2.199936], [0, 0, 1, 2.729905e-3]]
)
RIG = camera.StereoRig.from_projections(P2, P3)


@given(
    u=st.floats(0, 1241),
    v=st.floats(0, 374),
    d=st.floats(1.0, 200.0),
)
def test_project_inverts_triangulate(u, v, d):
    point = camera.triangulate(RIG, np.float64(u), np.float64(v), np.float64(d))
    uv = np.asarray(camera.project(RIG, np.asarray(point)))
    np.testing.assert_allclose(uv, [u, v], atol=2e-3)  # float32 inside jnp
    # and the right image sees the point d pixels to the left
    uv_r = np.asarray(camera.project_right(RIG, np.asarray(point)))
    np.testing.assert_allclose(uv_r[0], u - d, atol=5e-3)


def test_project_inverts_triangulate_float64():
    with jax.enable_x64(True):
        rng = np.random.default_rng(1)
        u, v, d = rng.uniform(0, 1242, 500), rng.uniform(0, 375, 500), rng.uniform(0.5, 250, 500)
        uv = np.asarray(camera.project(RIG, camera.triangulate(RIG, u, v, d)))
        np.testing.assert_allclose(uv, np.stack([u, v], 1), atol=1e-9)


@given(z=st.floats(2.0, 80.0))
def test_depth_sigma_is_first_order_propagation(z):
    """sigma_Z = |dZ/dd| * 1 px, compared with a finite difference of Z(d) = fB/d."""
    d = RIG.fx * RIG.baseline / z
    dz_dd = (RIG.fx * RIG.baseline / (d - 1e-4) - RIG.fx * RIG.baseline / (d + 1e-4)) / 2e-4
    assert float(camera.depth_sigma(RIG, z)) == pytest.approx(dz_dd, rel=1e-4)
    assert float(camera.depth_sigma(RIG, z)) == pytest.approx(
        z**2 / (RIG.fx * RIG.baseline), rel=1e-6
    )


def test_depth_sigma_at_kitti_distances():
    # at 20 m one pixel of disparity is worth about a metre of depth
    assert float(camera.depth_sigma(RIG, 20.0)) == pytest.approx(1.04, abs=0.01)


def test_rig_from_projections_rejects_bad_matrices():
    with pytest.raises(ValueError, match="baseline must be positive"):
        camera.StereoRig.from_projections(P3, P2)
    bad = P3.copy()
    bad[0, 0] = 700
    with pytest.raises(ValueError, match="share their intrinsic"):
        camera.StereoRig.from_projections(P2, bad)


def test_cam0_camera_roundtrip():
    point = np.array([1.0, 2.0, 10.0])
    np.testing.assert_allclose(camera.camera_to_cam0(RIG, camera.cam0_to_camera(RIG, point)), point)
    # projecting a cam0 point with P2 equals projecting it in C with K
    uv_p2 = P2 @ np.r_[point, 1.0]
    np.testing.assert_allclose(
        np.asarray(camera.project(RIG, camera.cam0_to_camera(RIG, point))),
        uv_p2[:2] / uv_p2[2],
        atol=1e-3,
    )


def test_project_is_jittable_and_batched():
    points = np.random.default_rng(0).uniform([-5, -2, 3], [5, 2, 40], size=(4, 7, 3))
    uv = jax.jit(camera.project)(RIG, points)
    assert uv.shape == (4, 7, 2) and uv.dtype == np.float32
