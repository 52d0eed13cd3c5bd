"""The Observation builder: padding, validation, free-space windows, uninformative defaults."""

from __future__ import annotations

import numpy as np
import pytest

from tests.energy.scenes import RIG, tilted_frame
from vehrecon_jax.energy.observation import freespace_window, make_observation, pad_points
from vehrecon_jax.errors import InputError

BOX = [500.0, 100.0, 700.0, 250.0]


def _build(**overrides):
    args = dict(
        points=np.random.default_rng(0).normal(0, 1, (30, 3)) + [0, 0, 10],
        point_sigma=np.full(30, 0.1),
        ground=tilted_frame(),
        camera_height=1.6,
        rig=RIG,
        box_left=BOX,
        box_right=BOX,
        max_points=50,
    )
    args.update(overrides)
    return make_observation(**args)


def test_pads_points_with_a_mask_and_subsamples_evenly():
    obs = _build()
    assert obs.points.shape == (50, 3) and int(obs.n_points) == 30
    assert np.all(np.asarray(obs.point_sigma)[30:] == 1.0)
    points, mask, _ = pad_points(np.arange(300.0).reshape(100, 3), np.ones(100), 10)
    assert mask.all() and points[0, 0] == 0.0 and points[-1, 0] == 297.0


def test_empty_point_set_is_allowed():
    obs = _build(points=np.zeros((0, 3)), point_sigma=np.zeros(0))
    assert int(obs.n_points) == 0


def test_uninformative_defaults():
    obs = _build()
    assert float(obs.keypoint_heatmaps.max()) == 0.0 and float(obs.wireframe_heatmaps.max()) == 0
    assert np.allclose(obs.type_probs, 1 / 7) and np.allclose(obs.viewpoint_probs, 1 / 360)
    assert np.allclose(obs.heatmap_boxes, [BOX, BOX])


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        ({"point_sigma": np.full(29, 0.1)}, "point_sigma"),
        ({"point_sigma": np.full(30, -0.1)}, "positive"),
        ({"points": np.full((30, 3), np.nan)}, "non-finite"),
        ({"box_left": [10, 10, 5, 20]}, "box_left"),
        ({"keypoint_heatmaps": np.full((2, 36, 8, 8), 1.5)}, r"\[0, 1\]"),
        (
            {
                "keypoint_heatmaps": np.zeros((2, 36, 8, 8)),
                "wireframe_heatmaps": np.zeros((2, 4, 9, 9)),
            },
            "heatmaps",
        ),
        ({"type_probs": [0.5, -0.5, 1.0]}, "type_probs"),
        ({"freespace_rho": np.zeros((4, 4)), "freespace_unknown": np.zeros((3, 4))}, "unknown"),
    ],
)
def test_bad_inputs_raise_input_error(overrides, message):
    with pytest.raises(InputError, match=message):
        _build(**overrides)


def test_freespace_window_cuts_around_the_centre_and_pads_with_unknown():
    rho = np.arange(100.0).reshape(10, 10) / 100
    unknown = np.zeros((10, 10), bool)
    window, window_unknown, origin = freespace_window(rho, unknown, [0.0, 0.0], 1.0, [2.5, 9.5], 4)
    assert np.allclose(origin, [0.0, 7.0])
    assert np.allclose(window[:, :3], rho[0:4, 7:10]) and window_unknown[:, 3].all()
    assert not window_unknown[:, :3].any()
