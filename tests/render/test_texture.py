"""Solid textures: functions of the surface point only (stereo consistency), anti-aliased."""

from __future__ import annotations

import numpy as np

from vehrecon_jax.render.texture import noise_tile, solid_texture


def _plane_points(offset: float = 0.0, n: int = 64):
    s = np.linspace(0.0, 2.0, n, dtype=np.float32)
    x, y = np.meshgrid(s + offset, s)
    return np.stack([x, y, np.zeros_like(x)], axis=-1)


def test_tile_is_normalised_and_periodic_noise():
    tile = noise_tile(0)
    assert abs(float(tile.mean())) < 1e-4 and abs(float(tile.std()) - 1.0) < 1e-3
    assert not np.allclose(tile, noise_tile(1))


def test_value_depends_only_on_the_surface_point():
    points = _plane_points()
    normals = np.broadcast_to(np.float32([0, 0, 1]), points.shape)
    texel = np.full(points.shape[:2], 0.02, np.float32)
    fine = np.full(points.shape[:2], 0.01, np.float32)
    a = solid_texture(points, normals, texel, fine)
    # the same points in another arrangement (a flipped image) give the same values
    b = solid_texture(points[:, ::-1], normals[:, ::-1], texel, fine)
    np.testing.assert_allclose(a, b[:, ::-1], atol=1e-5)
    assert 0.5 < a.std() < 1.5


def test_coarse_footprints_are_smoothed():
    points = _plane_points()
    normals = np.broadcast_to(np.float32([0, 0, 1]), points.shape)
    texel = np.full(points.shape[:2], 0.02, np.float32)
    fine = solid_texture(points, normals, texel, np.full_like(texel, 0.01))
    coarse = solid_texture(points, normals, texel, np.full_like(texel, 0.5))
    assert coarse.std() < 0.6 * fine.std()


def test_axis_aligned_planes_have_no_streaks():
    # on a plane normal to z only the (x, y) term contributes: rows are not constant
    points = _plane_points()
    normals = np.broadcast_to(np.float32([0, 0, 1]), points.shape)
    texel = np.full(points.shape[:2], 0.02, np.float32)
    t = solid_texture(points, normals, texel, np.full_like(texel, 0.01))
    row_std = t.std(axis=1).mean()
    col_std = t.std(axis=0).mean()
    assert row_std > 0.5 and col_std > 0.5
