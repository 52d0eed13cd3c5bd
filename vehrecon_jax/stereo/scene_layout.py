"""The whole stereo stage of one frame: disparity -> points -> ground plane -> free-space grid.

:func:`scene_layout` chains :mod:`disparity`, :mod:`pointcloud`, :mod:`ground_plane` and
:mod:`freespace` and returns every intermediate result, which the detectors, the per-vehicle
observations (:mod:`vehicle_points`) and the figures need.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from vehrecon_jax.config import SceneConfig, StereoConfig
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.geometry.ground import GroundFrame
from vehrecon_jax.stereo.disparity import compute_disparity
from vehrecon_jax.stereo.freespace import FreeSpaceGrid, build_free_space_grid
from vehrecon_jax.stereo.ground_plane import GroundPlaneFit, fit_ground_plane
from vehrecon_jax.stereo.pointcloud import PointCloud, point_cloud_from_disparity

DEFAULT_SCENE = SceneConfig()  # frozen, so a shared default is safe
DEFAULT_STEREO = StereoConfig()  # frozen, so a shared default is safe


class SceneLayout(NamedTuple):
    disparity: np.ndarray  # (H, W) float32, NaN invalid
    cloud: PointCloud
    ground: GroundPlaneFit
    frame: GroundFrame
    free_space: FreeSpaceGrid


def scene_layout_from_disparity(
    disparity: np.ndarray,
    rig: StereoRig,
    stereo: StereoConfig = DEFAULT_STEREO,
    scene: SceneConfig = DEFAULT_SCENE,
    source: str = "disparity",
) -> SceneLayout:
    """Points, ground plane and free-space grid of a given disparity map."""
    cloud = point_cloud_from_disparity(
        disparity, rig, stereo.sigma_disparity_px, stereo.max_depth_m, source=source
    )
    ground = fit_ground_plane(cloud, scene)
    frame = GroundFrame.from_plane(ground.plane)
    grid = build_free_space_grid(cloud.points, ground.labels, frame, scene)
    return SceneLayout(np.asarray(disparity, dtype=np.float32), cloud, ground, frame, grid)


def scene_layout(
    left: np.ndarray,
    right: np.ndarray,
    rig: StereoRig,
    stereo: StereoConfig = DEFAULT_STEREO,
    scene: SceneConfig = DEFAULT_SCENE,
) -> SceneLayout:
    """Matches the pair (``stereo.matcher``) and builds the layout from its disparity."""
    disparity = compute_disparity(left, right, stereo)
    return scene_layout_from_disparity(disparity, rig, stereo, scene, source="stereo pair")
