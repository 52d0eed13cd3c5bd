"""The standard benchmark workload of issue 11, built from the learned shape model.

One vehicle of the learned ASM (``vehrecon_jax.shape.load_shape_model()``) at a random shape,
12 m ahead and 1 m to the left of a KITTI-like rig on a level road, observed as:

- ``P`` vehicle points (default 2000) spread uniformly over the faces of ``M(gamma)`` plus 5 cm
  Gaussian noise, with the depth uncertainty of 1 px of disparity;
- the detection boxes = the projected keypoints' extent plus 5 %;
- keypoint heatmaps (2, C_A = 36, h, w) and wireframe heatmaps (2 images x 4 sides, h, w) at the
  energies' resolution (``EnergyConfig.heatmap_size``, 56), uniform random values in [0, 1];
- a 48 x 48-cell free-space window (0.25 m cells) centred on the vehicle, rho uniform random,
  20 % of the cells unknown;
- a random 360-bin viewpoint and a random type distribution.

The values of the heatmaps and grids do not change the cost of any term (no data-dependent
branch in the jitted energies); their shapes do. ``particles`` draws the evaluated states the way
the sampler's population 0 does: uniform in the true state +- (1.5 m, 180 deg, 3 sigma).

Everything is seeded: the same arguments give the same arrays.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.energy.observation import Observation, make_observation
from vehrecon_jax.geometry.camera import StereoRig, depth_sigma, project, project_right
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera
from vehrecon_jax.shape.model import ShapeModel, synthesize
from vehrecon_jax.state import VehicleState

#: KITTI-like rectified rig (focal length, principal point, baseline of the odometry benchmark).
RIG = StereoRig(721.5, 721.5, 609.6, 172.9, 0.54, np.zeros(3))
CAMERA_HEIGHT_M = 1.65
TRUE_TRANSLATION = (12.0, 1.0)
TRUE_HEADING = 0.7
FREESPACE_CELL_M = 0.25


class Workload(NamedTuple):
    """Inputs of one benchmark case.

    Attributes:
      model: the shape model.
      obs: the observation (``obs.points`` has ``n_points`` rows, all valid).
      truth: the state the observation was generated from.
      particles: (n_particles, ...) states to evaluate.
      description: a short human-readable summary for the report.
    """

    model: ShapeModel
    obs: Observation
    truth: VehicleState
    particles: VehicleState
    description: dict


def surface_points(model: ShapeModel, gamma, n: int, rng: np.random.Generator) -> np.ndarray:
    """(n, 3) points uniform over the faces of ``M(gamma)`` (area-weighted), in V, float64."""
    mesh = np.asarray(synthesize(model, jnp.asarray(gamma, jnp.float32)), np.float64)
    triangles = mesh[np.asarray(model.faces)]
    area = 0.5 * np.linalg.norm(
        np.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0]), axis=1
    )
    face = rng.choice(len(triangles), n, p=area / area.sum())
    weights = rng.dirichlet(np.ones(3), n)
    return np.einsum("pk,pkd->pd", weights, triangles[face])


def particles(truth: VehicleState, n: int, key) -> VehicleState:
    """``n`` states uniform in ``truth`` +- (1.5 m, 1.5 m, pi, 3) (the sampler's population 0)."""
    k_t, k_h, k_s = jax.random.split(key, 3)
    n_s = truth.shape.shape[-1]
    return VehicleState(
        translation=truth.translation + jax.random.uniform(k_t, (n, 2), minval=-1.5, maxval=1.5),
        heading=truth.heading + jax.random.uniform(k_h, (n,), minval=-np.pi, maxval=np.pi),
        shape=truth.shape + jax.random.uniform(k_s, (n, n_s), minval=-3.0, maxval=3.0),
    )


def build_workload(
    model: ShapeModel,
    n_points: int = 2000,
    n_particles: int = 200,
    heatmap_size: int = 56,
    window: int = 48,
    seed: int = 0,
) -> Workload:
    """The standard workload (module docstring) with the given sizes."""
    rng = np.random.default_rng(seed)
    frame = GroundFrame.level(CAMERA_HEIGHT_M)
    t = np.asarray(TRUE_TRANSLATION)
    gamma = rng.normal(0.0, 0.7, model.n_components)
    pts_v = surface_points(model, gamma, n_points, rng) + rng.normal(0.0, 0.05, (n_points, 3))
    pts_c = np.asarray(vehicle_to_camera(frame, t, TRUE_HEADING, pts_v), np.float64)
    sigma = np.asarray(depth_sigma(RIG, pts_c[:, 2]), np.float64)
    keypoints_c = np.asarray(
        vehicle_to_camera(
            frame, t, TRUE_HEADING, synthesize(model, jnp.asarray(gamma, jnp.float32))
        )
    )
    boxes = []
    for uv in (np.asarray(project(RIG, keypoints_c)), np.asarray(project_right(RIG, keypoints_c))):
        lo, hi = uv.min(axis=0), uv.max(axis=0)
        margin = 0.05 * (hi - lo)
        boxes.append(np.concatenate([lo - margin, hi + margin]))
    n_keypoints = int(model.appearance.shape[0])
    n_types = int(model.type_modes.shape[0])
    obs = make_observation(
        points=pts_c,
        point_sigma=sigma,
        ground=frame,
        camera_height=CAMERA_HEIGHT_M,
        rig=RIG,
        box_left=boxes[0],
        box_right=boxes[1],
        max_points=n_points,
        keypoint_heatmaps=rng.uniform(0, 1, (2, n_keypoints, heatmap_size, heatmap_size)),
        wireframe_heatmaps=rng.uniform(0, 1, (2, 4, heatmap_size, heatmap_size)),
        freespace_rho=rng.uniform(0, 1, (window, window)),
        freespace_unknown=rng.uniform(0, 1, (window, window)) < 0.2,
        freespace_origin=t - window * FREESPACE_CELL_M / 2,
        freespace_cell_size=FREESPACE_CELL_M,
        viewpoint_probs=rng.dirichlet(np.ones(360)),
        type_probs=rng.dirichlet(np.ones(n_types)),
        n_keypoints=n_keypoints,
        n_types=n_types,
    )
    truth = VehicleState.create(t, TRUE_HEADING, gamma)
    population = particles(truth, n_particles, jax.random.PRNGKey(seed + 1))
    description = {
        "n_points": int(n_points),
        "n_particles": int(n_particles),
        "n_faces": int(model.faces.shape[0]),
        "n_keypoints": int(model.mean.shape[0]),
        "n_appearance_keypoints": n_keypoints,
        "n_edges": int(model.edges.shape[0]),
        "n_components": int(model.n_components),
        "heatmap_size": int(heatmap_size),
        "freespace_window": int(window),
        "seed": int(seed),
    }
    return Workload(model, obs, truth, population, description)


def with_faces(model: ShapeModel, n_faces: int) -> ShapeModel:
    """A model whose mesh has ``n_faces`` faces covering (part of) the same surface.

    Fewer faces than the model: its first ``n_faces`` faces. More: every face is split at the
    midpoint of its first edge into two (repeatedly, one new keypoint per split, so the
    deformation basis stays linear), then the first ``n_faces`` are kept. Only the mesh, mean and
    basis change (the 3D term's inputs); the scaling benchmark varies the face count with it.
    """
    mean, basis = np.asarray(model.mean), np.asarray(model.basis)
    faces = np.asarray(model.faces)
    while len(faces) < n_faces:
        a, b, c = faces[:, 0], faces[:, 1], faces[:, 2]
        new = len(mean) + np.arange(len(faces))
        mean = np.concatenate([mean, 0.5 * (mean[a] + mean[b])])
        basis = np.concatenate([basis, 0.5 * (basis[:, a] + basis[:, b])], axis=1)
        faces = np.concatenate([np.stack([a, new, c], 1), np.stack([new, b, c], 1)])
    return model.replace(
        mean=jnp.asarray(mean, jnp.float32),
        basis=jnp.asarray(basis, jnp.float32),
        faces=jnp.asarray(faces[:n_faces], jnp.int32),
    )
