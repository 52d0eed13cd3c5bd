"""Self-occlusion table: far wheels hidden from the side, front lights hidden from behind."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from vehrecon_jax.shape import templates, visibility
from vehrecon_jax.shape import topology as topo


@pytest.fixture(scope="module")
def table():
    points = templates.template_keypoints(4.5, 1.8, 1.45, "sedan")
    return visibility.visibility_table(points, elevations_deg=(5.0, 25.0))


def _vis(table, name, azimuth_deg, elev=0):
    return bool(table[0][elev, azimuth_deg, topo.keypoint_index(name)])


@pytest.mark.parametrize("elev", [0, 1])
def test_far_side_wheels_hidden_in_side_view(table, elev):
    # azimuth 90 deg: the camera sees the left side
    assert _vis(table, "wheel.front.left", 90, elev) and _vis(table, "wheel.back.left", 90, elev)
    assert not _vis(table, "wheel.front.right", 90, elev)
    assert not _vis(table, "wheel.back.right", 90, elev)
    assert _vis(table, "wheel.front.right", 270, elev)
    assert not _vis(table, "wheel.front.left", 270, elev)


@pytest.mark.parametrize("elev", [0, 1])
def test_front_lights_hidden_from_behind(table, elev):
    for side in ("left", "right"):
        for name in (f"front_bumper.belt.{side}", f"front_face.belt.{side}"):
            assert _vis(table, name, 0, elev)
            assert not _vis(table, name, 180, elev)
        assert _vis(table, f"rear_face.belt.{side}", 180, elev)
        assert not _vis(table, f"rear_face.belt.{side}", 0, elev)


def test_table_is_mirror_symmetric(table):
    vis_k = table[0]
    az = np.arange(360)
    mirrored = vis_k[:, (360 - az) % 360][..., topo.MIRROR]
    assert np.mean(mirrored == vis_k) > 0.995  # exact up to float ties on grazing rays


def test_ray_blocked_simple_triangle():
    tri = jnp.array([[[1.0, -1, -1], [1, 1, -1], [1, 0, 1]]])
    origins = jnp.array([[0.0, 0, 0], [2.0, 0, 0], [0.0, 5, 0]])
    blocked = visibility.ray_blocked(origins, jnp.array([1.0, 0, 0]), tri)
    assert blocked.tolist() == [True, False, False]
