"""Outer surface: faces hidden inside the body are not outer."""

from __future__ import annotations

import numpy as np
import trimesh

from vehrecon_jax.shape import outer_surface


def test_inner_box_is_not_outer():
    outer = trimesh.creation.box(extents=(4.0, 2.0, 1.5))
    outer.apply_translation((0, 0, 0.75))
    inner = trimesh.creation.box(extents=(1.0, 0.5, 0.5))
    inner.apply_translation((0, 0, 0.75))
    both = trimesh.util.concatenate([outer, inner])
    mask = outer_surface.outer_faces(both)
    n = len(outer.faces)
    bottom = outer.face_normals[:, 2] < -0.9  # the ground hides the bottom
    assert mask[:n][~bottom].all()
    assert not mask[:n][bottom].any()
    assert not mask[n:].any()
    points = outer_surface.sample_outer(both, 500, mask=mask)
    on_outer_box = (
        np.isclose(np.abs(points[:, 0]), 2.0)
        | np.isclose(np.abs(points[:, 1]), 1.0)
        | np.isclose(points[:, 2], 1.5)
    )
    assert on_outer_box.all()
