"""The energy's :class:`~vehrecon_jax.energy.observation.Observation` of one vehicle, from the
frame's layout, the vehicle's stereo points and (optionally) the CNN's prediction for its crop.

The observation depends on the data only, not on the sampler: the position prior's free-space
window is centred on the centre of the points' ground footprint (the minimum-area rectangle of
:func:`~vehrecon_jax.inference.initialisation.initial_position`, which is also where the
paper's initialisation puts t_0^1), and the initial particle is made from the observation
(:func:`initial_particle_of`), not the other way round.
"""

from __future__ import annotations

import numpy as np

from vehrecon_jax.config import Config
from vehrecon_jax.energy.heatmap import pad_heatmaps
from vehrecon_jax.energy.observation import Observation, freespace_window, make_observation
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.inference.initialisation import initial_particle, initial_position
from vehrecon_jax.shape.model import ShapeModel
from vehrecon_jax.state import VehicleState
from vehrecon_jax.stereo.scene_layout import SceneLayout
from vehrecon_jax.stereo.vehicle_points import VehicleObservation

#: Free-space window of the position prior, in cells (48 x 0.25 m = 12 m around the vehicle).
FREESPACE_WINDOW_CELLS = 48


def n_model_types(model: ShapeModel) -> int:
    """Number of vehicle types of the shape model (the length of a type distribution)."""
    return len(model.type_names) or int(model.type_modes.shape[0])


def cnn_distributions(cnn_prediction, n_types: int) -> tuple[np.ndarray, np.ndarray]:
    """(viewpoint distribution (360,), type distribution (n_types,)) of a vehicle: the CNN's, or
    uniform without a CNN."""
    if cnn_prediction is None:
        return np.ones(360) / 360, np.ones(n_types) / n_types
    return cnn_prediction.viewpoint_probs, cnn_prediction.type_probs


def vehicle_observation(
    layout: SceneLayout,
    rig: StereoRig,
    stereo: VehicleObservation,
    model: ShapeModel,
    config: Config,
    cnn_prediction=None,
) -> Observation:
    """The Observation every energy term reads for one vehicle.

    Args:
      layout: the frame's scene layout (ground frame, free-space grid).
      rig: the stereo rig.
      stereo: the vehicle's points, their sigma and its left/right boxes.
      model: the shape model (number of keypoints and types).
      config: the run's config (``[energy] heatmap_size``, ``heatmap_margin``).
      cnn_prediction: the CNN's prediction for the vehicle's crops, or None: then the CNN's
        fields are uninformative (zero heatmaps, uniform distributions).
    """
    n_types = n_model_types(model)
    cnn_fields = {}
    if cnn_prediction is not None:
        keypoint_heatmaps, wireframe_heatmaps, heatmap_boxes = pad_heatmaps(
            cnn_prediction.keypoint_heatmaps,
            cnn_prediction.wireframe_heatmaps,
            cnn_prediction.heatmap_boxes,
            config.energy.heatmap_margin,
        )
        cnn_fields = dict(
            keypoint_heatmaps=keypoint_heatmaps,
            wireframe_heatmaps=wireframe_heatmaps,
            heatmap_boxes=heatmap_boxes,
            viewpoint_probs=cnn_prediction.viewpoint_probs,
            viewpoint_mode=cnn_prediction.viewpoint_mode,
            type_probs=cnn_prediction.type_probs,
        )
    grid = layout.free_space
    rho, unknown, window_origin = freespace_window(
        grid.rho,
        ~np.asarray(grid.known),
        grid.origin,
        float(grid.cell_size),
        initial_position(stereo.points, ground=layout.frame),
        FREESPACE_WINDOW_CELLS,
    )
    return make_observation(
        points=stereo.points,
        point_sigma=stereo.sigma,
        ground=layout.frame,
        camera_height=float(layout.ground.plane.offset),
        rig=rig,
        box_left=stereo.left_box,
        box_right=stereo.right_box,
        max_points=len(stereo.points),
        n_keypoints=int(model.appearance.shape[0]),
        heatmap_size=config.energy.heatmap_size,
        freespace_rho=rho,
        freespace_unknown=unknown,
        freespace_origin=window_origin,
        freespace_cell_size=float(grid.cell_size),
        n_types=n_types,
        **cnn_fields,
    )


def initial_particle_of(
    layout: SceneLayout, stereo: VehicleObservation, model: ShapeModel, cnn_prediction=None
) -> VehicleState:
    """The sampler's initial particle s_0^1 of one vehicle (the paper's initialisation,
    :func:`~vehrecon_jax.inference.initialisation.initial_particle`): its points' footprint
    centre, the CNN's most likely viewpoint and type (the first bin and type without a CNN)."""
    viewpoint_probs, type_probs = cnn_distributions(cnn_prediction, n_model_types(model))
    return initial_particle(
        stereo.points, viewpoint_probs, type_probs, model.type_modes, ground=layout.frame
    )
