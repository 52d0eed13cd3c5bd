"""A vehicle's Observation depends on its data, not on the sampler: the free-space window is
centred on its points' footprint; the initial particle follows the CNN's distributions."""

from __future__ import annotations

import types

import numpy as np

from tests.pipeline.test_frame import frame_result, reconstructor  # noqa: F401  (fixtures)
from tests.test_demo import demo_root  # noqa: F401  (session fixture)
from vehrecon_jax.inference.initialisation import initial_position
from vehrecon_jax.pipeline.observations import (
    FREESPACE_WINDOW_CELLS,
    cnn_distributions,
    initial_particle_of,
)


def test_free_space_window_centred_on_the_points_footprint(frame_result):  # noqa: F811
    _, result = frame_result
    assert result.observations
    for observation in result.observations:
        points = np.asarray(observation.points)[np.asarray(observation.point_mask)]
        centre = initial_position(points, ground=result.layout.frame)
        cell = float(observation.freespace_cell_size)
        origin = np.asarray(observation.freespace_origin, np.float64)
        # the centre falls in the window's middle cell (index size // 2 on both axes; the
        # stored origin is float32, hence the millimetre of slack)
        offset = (centre - origin) / cell - FREESPACE_WINDOW_CELLS // 2
        assert np.all(offset > -1e-3) and np.all(offset < 1 + 1e-3), offset
        assert np.asarray(observation.freespace_rho).shape == (FREESPACE_WINDOW_CELLS,) * 2


def test_without_cnn_the_distributions_are_uniform():
    viewpoint, types_ = cnn_distributions(None, 4)
    np.testing.assert_allclose(viewpoint, np.full(360, 1 / 360))
    np.testing.assert_allclose(types_, np.full(4, 0.25))


def test_initial_particle_takes_the_cnns_most_likely_type(frame_result, reconstructor):  # noqa: F811
    _, result = frame_result
    model = reconstructor.model
    n_types = int(model.type_modes.shape[0])
    points = np.asarray(result.observations[0].points)[
        np.asarray(result.observations[0].point_mask)
    ]
    stereo = types.SimpleNamespace(points=points)
    type_probs = np.full(n_types, 0.1)
    type_probs[n_types - 1] = 0.5
    prediction = types.SimpleNamespace(viewpoint_probs=np.eye(360)[90], type_probs=type_probs)
    initial = initial_particle_of(result.layout, stereo, model, prediction)
    np.testing.assert_allclose(initial.shape, model.type_modes[n_types - 1], rtol=1e-6)
    np.testing.assert_allclose(
        initial.translation, initial_position(points, ground=result.layout.frame)
    )
    plain = initial_particle_of(result.layout, stereo, model, None)
    np.testing.assert_allclose(plain.shape, model.type_modes[0], rtol=1e-6)
