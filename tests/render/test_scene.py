"""Rendered views: stereo-consistent diffuse texture, ids, sensor model."""

from __future__ import annotations

import numpy as np

from vehrecon_jax.render.rasterizer import Intrinsics
from vehrecon_jax.render.scene import PART_WINDOW, Material, Mesh, Scene, render_view
from vehrecon_jax.render.sensor import expose

K = Intrinsics(200.0, 200.0, 63.5, 47.5, 128, 96)


def _wall_scene():
    z = 5.0
    vertices = np.array([[-3, -3, z], [3, -3, z], [3, 3, z], [-3, 3, z]], dtype=np.float64)
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    box = np.array([[-0.3, -0.3, 3.0], [0.3, -0.3, 3.0], [0.3, 0.3, 3.0], [-0.3, 0.3, 3.0]])
    meshes = [
        Mesh(vertices, faces, np.zeros(2, np.int32)),
        Mesh(box, faces, np.ones(2, np.int32), part=np.full(2, PART_WINDOW), instance=1),
    ]
    materials = [Material((0.5, 0.4, 0.3), 0.4, 0.01), Material((0.2, 0.2, 0.6), 0.3, 0.01)]
    return Scene(meshes, materials, sun_direction=(0.0, 0.0, -1.0)).packed()


def test_diffuse_texture_is_the_same_in_both_views_at_the_true_disparity():
    scene = _wall_scene()
    baseline = 0.25  # disparity of the wall at z = 5: 200 * 0.25 / 5 = 10 px exactly
    left = render_view(scene, np.eye(3), np.zeros(3), K)
    right = render_view(scene, np.eye(3), np.array([-baseline, 0.0, 0.0]), K)
    wall = (left.instance == 0) & np.isfinite(left.depth)
    rows, cols = np.nonzero(wall)
    keep = (cols >= 12) & (right.instance[rows, cols - 10] == 0)
    rows, cols = rows[keep], cols[keep]
    # equal up to cv2.remap's 1/32-texel fixed-point bilinear weights
    difference = np.abs(left.radiance[rows, cols] - right.radiance[rows, cols - 10])
    assert difference.max() < 6e-3 and difference.mean() < 1e-3
    assert left.radiance[rows, cols].std() > 0.02  # textured, not flat


def test_ids_depth_and_coverage():
    scene = _wall_scene()
    view = render_view(scene, np.eye(3), np.zeros(3), K)
    box = view.instance == 1
    assert box.sum() == view.coverage[0].sum() > 0
    assert np.all(view.part[box] == PART_WINDOW)
    np.testing.assert_allclose(view.depth[box], 3.0, rtol=1e-5)
    np.testing.assert_allclose(view.points[box][:, 2], 3.0, rtol=1e-5)
    assert np.all(view.face[box] >= 2)


def test_sensor_noise_is_independent_and_bounded():
    radiance = np.full((32, 32, 3), 0.3, np.float32)
    a = expose(radiance, np.random.default_rng(0))
    b = expose(radiance, np.random.default_rng(1))
    assert a.dtype == np.uint8 and not np.array_equal(a, b)
    expected = 255 * 0.3 ** (1 / 2.2)
    assert abs(float(a.mean()) - expected) < 1.0


def test_rigid_local_frames_give_the_interpolated_texture():
    # the same textured wall, once with per-vertex local coordinates, once with a rigid frame
    z = 5.0
    local = np.array([[-3, -3, 0], [3, -3, 0], [3, 3, 0], [-3, 3, 0]], dtype=np.float64)
    angle = 0.3
    rot = np.array(
        [[np.cos(angle), 0, np.sin(angle)], [0, 1, 0], [-np.sin(angle), 0, np.cos(angle)]]
    )
    world = local @ rot.T + [0.2, 0.1, z]  # X_W = rot X_local + t
    faces = np.array([[0, 1, 2], [0, 2, 3]])
    materials = [Material((0.5, 0.4, 0.3), 0.4, 0.01)]
    frame = (rot.T, -rot.T @ np.array([0.2, 0.1, z]))
    interpolated = Scene([Mesh(world, faces, np.zeros(2, np.int32), local=local)], materials)
    rigid = Scene(
        [Mesh(world, faces, np.zeros(2, np.int32), local=local, local_frame=frame)], materials
    )
    a = render_view(interpolated.packed(), np.eye(3), np.array([-0.1, 0, 0]), K)
    b = render_view(rigid.packed(), np.eye(3), np.array([-0.1, 0, 0]), K)
    drawn = a.face >= 0
    assert drawn.sum() > 1000
    assert np.abs(a.radiance[drawn] - b.radiance[drawn]).max() < 6e-3
