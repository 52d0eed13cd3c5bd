"""Observations generated from the shape model itself, for the sampler's recovery tests.

For a true state s* = (t*, theta*, gamma*) of the model M:

- 3D points: points spread uniformly over the surface of M(gamma*) at s*, kept where the camera
  sees them (first hit of the ray from the left camera centre, trimesh ray casting), with
  stereo-like noise along the viewing ray: depth sigma ``Z^2 / (f b) * sigma_d`` with
  sigma_d = ``DISPARITY_NOISE_PX`` (0.5 px, sub-pixel matching); the energy is given the
  1-pixel sigma of the paper's error propagation.
- Keypoint heatmaps: what the CNN is trained to output (:mod:`vehrecon_jax.cnn.targets`), as
  :mod:`vehrecon_jax.cnn.infer` hands it to the energy: Gaussian blobs (peak 0.95, sigma
  ``CNNConfig.keypoint_sigma`` = 2 % of the crop) at the projections of the appearance keypoints
  that the model's visibility table marks visible from s*, drawn on the CNN's square crop of each
  detection box (``CNNConfig.input_size`` = 224 px), then area-averaged to the energy's resolution
  ``EnergyConfig.heatmap_size`` (56 px) with the pipeline's resampling. The detection boxes are
  the projected model's bounding boxes.
- Wireframe heatmaps (optional, else zeros): per side, the visible edges of that side blurred
  as the energy blurs them (``f sigma_M / Z`` pixels, sigma_M = 0.1 m), at ``HEATMAP_SIZE``.
  Then E_W has a needle at s* (BC = 1), which 2,200 uniform samples often miss (measured on the
  earlier 16 px version of these scenes: 6/10 within 0.25 m, with the optional gradient
  refinement 8/10; not re-measured at 56 px).
- Free space: a stereo point cloud as the pipeline gets it from a disparity map: one point per
  left-image pixel, the first hit of the pixel's ray with M(s*) (z-buffer of the mesh) or else
  with the road plane, moved along the ray by the same stereo depth noise as the 3D points.
  Road hits whose line of sight crosses the vehicle's ground box M_B are dropped: the road
  under the vehicle and the road seen *under* its body, which a real car's wheels and dark
  underbody hide but the model's mesh (flat bottom about 0.17 m above the road, no wheels)
  does not; kept, those road points reach far into M_B by the depth noise (about 0.3 m at
  15 m), make its hidden far part look certainly free (rho = 1) and move the position prior's
  minimum by up to 0.5 m (E_P(s*) up to 1.0 instead of <= 0.11). The points are labelled
  ground / object by the pipeline's height test
  (:func:`vehrecon_jax.stereo.ground_plane.classify_points`, 1 px depth sigma), counted into
  the pipeline's free-space grid (:func:`vehrecon_jax.stereo.freespace.build_free_space_grid`)
  and cut to the pipeline's 48-cell window around the initial position
  (:func:`vehrecon_jax.energy.observation.freespace_window`, centre
  :func:`vehrecon_jax.inference.initialisation.initial_position`).
- Viewpoint distribution: a von Mises bump (kappa 10, ~18 deg) at the true viewpoint, a
  weaker one (weight 0.3) at the opposite viewpoint (the CNN's typical front/back confusion)
  and a floor; type distribution 0.55 on the true type, the rest spread evenly.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import trimesh

from vehrecon_jax.cnn.infer import resample_matrix
from vehrecon_jax.cnn.targets import keypoint_heatmaps
from vehrecon_jax.config import CNNConfig, EnergyConfig
from vehrecon_jax.energy.observation import Observation, freespace_window, make_observation
from vehrecon_jax.energy.visibility import visible_edges, visible_keypoints
from vehrecon_jax.geometry.camera import StereoRig, depth_sigma, project, project_right
from vehrecon_jax.geometry.ground import GroundFrame, GroundPlane, vehicle_to_camera
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth
from vehrecon_jax.inference.initialisation import initial_position
from vehrecon_jax.pipeline.observations import FREESPACE_WINDOW_CELLS
from vehrecon_jax.shape.model import SIDES, ShapeModel, synthesize
from vehrecon_jax.state import VehicleState
from vehrecon_jax.stereo.freespace import build_free_space_grid
from vehrecon_jax.stereo.ground_plane import classify_points

RIG = StereoRig(721.5, 721.5, 609.6, 172.9, 0.54, np.zeros(3))
IMAGE_SIZE = (1242, 375)
CAMERA_HEIGHT = 1.65
PLANE = GroundPlane(np.array([0.0, -1.0, 0.0]), CAMERA_HEIGHT)
FRAME = GroundFrame.from_plane(PLANE)
DISPARITY_NOISE_PX = 0.5
HEATMAP_SIZE = EnergyConfig().heatmap_size  # the energy's heatmap resolution (56)
CROP_SIZE = CNNConfig().input_size  # the CNN's crop (224)
KEYPOINT_SIGMA = CNNConfig().keypoint_sigma  # blob sigma, fraction of the crop
SIGMA_MODEL_M = 0.10


class Scene(NamedTuple):
    observation: Observation
    truth: VehicleState
    type_index: int


def _camera_mesh(model: ShapeModel, state: VehicleState) -> trimesh.Trimesh:
    vertices_v = np.asarray(synthesize(model, state.shape), np.float64)
    vertices_c = np.asarray(
        vehicle_to_camera(FRAME, state.translation, state.heading, vertices_v), np.float64
    )
    return trimesh.Trimesh(vertices_c, np.asarray(model.faces), process=False)


def _seen(mesh: trimesh.Trimesh, points_c: np.ndarray, tolerance: float = 0.02) -> np.ndarray:
    """Points whose ray from the camera centre first meets the mesh at the point itself."""
    distance = np.linalg.norm(points_c, axis=1)
    directions = points_c / distance[:, None]
    hits, ray_index, _ = mesh.ray.intersects_location(
        np.zeros_like(points_c), directions, multiple_hits=False
    )
    first = np.full(len(points_c), np.inf)
    np.minimum.at(first, ray_index, np.linalg.norm(hits, axis=1))
    return first >= distance - tolerance


def _blobs(centres: np.ndarray, valid: np.ndarray, box: np.ndarray) -> np.ndarray:
    """(C, h, w) keypoint heatmaps over ``box`` with blobs at image points ``centres`` (C, 2):
    the CNN's training target on its ``CROP_SIZE`` crop of the box (peak 0.95), area-averaged
    to ``HEATMAP_SIZE`` as :mod:`vehrecon_jax.cnn.infer` pools the network's output."""
    normalised = (centres - box[:2]) / (box[2:] - box[:2])  # crop x, y in [0, 1]
    maps = np.asarray(
        keypoint_heatmaps(
            normalised[None], valid[None].astype(np.float32), CROP_SIZE, KEYPOINT_SIGMA * CROP_SIZE
        )
    )[0]  # (S, S, C)
    pool = resample_matrix(CROP_SIZE, HEATMAP_SIZE)
    return 0.95 * (pool @ np.moveaxis(maps, -1, 0).astype(np.float64) @ pool.T)


def _segment_maps(starts, ends, valid, box, blur_px):
    """(h, w) max over segments of exp(-d^2 / 2 s_e^2), d the image-pixel distance of a heatmap
    pixel centre to segment e and s_e its blur in image pixels (as the energy renders it)."""
    h = w = HEATMAP_SIZE
    scale = np.array([(box[2] - box[0]) / w, (box[3] - box[1]) / h])
    grid = np.stack(
        np.meshgrid(
            box[0] + (np.arange(w) + 0.5) * scale[0], box[1] + (np.arange(h) + 0.5) * scale[1]
        ),
        -1,
    )  # (h, w, 2) image coordinates of the heatmap pixel centres
    if not np.any(valid):
        return np.zeros((h, w))
    a, b, s = starts[valid], ends[valid], blur_px[valid]
    ab = b - a
    t = np.clip(
        np.einsum("hwse,se->hws", grid[:, :, None] - a, ab) / np.maximum(np.sum(ab**2, -1), 1e-12),
        0,
        1,
    )
    nearest = a + t[..., None] * ab
    d2 = np.sum((grid[:, :, None] - nearest) ** 2, -1)
    return 0.95 * np.exp(-(d2 / (2 * s**2)).min(-1))


def make_scene(
    model: ShapeModel, seed: int, n_points: int = 300, wireframes: bool = False
) -> Scene:
    """A scene at a random s* (seeded); ``wireframes`` False leaves the wireframe heatmaps
    empty (E_W = 0), as the issue's test lists only keypoint blobs."""
    rng = np.random.default_rng(seed)
    type_index = int(rng.integers(len(model.type_names)))
    gamma = np.asarray(model.type_modes[type_index]) + rng.normal(0, 0.3, model.n_components)
    truth = VehicleState.create(
        [rng.uniform(8.0, 18.0), rng.uniform(-4.0, 4.0)], rng.uniform(-np.pi, np.pi), gamma
    )
    mesh = _camera_mesh(model, truth)

    # 3D points: visible surface samples, noisy along the ray.
    samples, _ = trimesh.sample.sample_surface(mesh, 6 * n_points, seed=seed)
    samples = samples[_seen(mesh, samples)]
    samples = samples[rng.permutation(len(samples))[:n_points]]
    depth = samples[:, 2]
    noise = rng.normal(0, 1, len(samples)) * depth**2 / (RIG.fx * RIG.baseline) * DISPARITY_NOISE_PX
    points = samples * (1 + noise / depth)[:, None]  # moves the point along its ray
    sigma = np.asarray(depth_sigma(RIG, points[:, 2]))

    # Boxes: the projected model.
    vertices = np.asarray(mesh.vertices)
    boxes = []
    for uv in (np.asarray(project(RIG, vertices)), np.asarray(project_right(RIG, vertices))):
        lo = np.maximum(uv.min(0), 0)
        hi = np.minimum(uv.max(0), IMAGE_SIZE)
        boxes.append(np.concatenate([lo, hi]))

    # Free space: the stereo cloud of the left image, as the pipeline builds the grid.
    cloud = _stereo_cloud(model, truth, mesh, rng)
    labels, _ = classify_points(PLANE, cloud, np.asarray(depth_sigma(RIG, cloud[:, 2])))
    grid = build_free_space_grid(cloud, labels, FRAME)
    rho, unknown, window_origin = freespace_window(
        grid.rho,
        ~grid.known,
        grid.origin,
        float(grid.cell_size),
        initial_position(points, ground=FRAME),
        FREESPACE_WINDOW_CELLS,
    )

    # Viewpoint and type distributions.
    vartheta = float(viewpoint_azimuth(truth.translation, truth.heading))
    centres = (np.arange(360) + 0.5) * np.pi / 180
    viewpoint_probs = (
        np.exp(10 * np.cos(centres - vartheta))
        + 0.3 * np.exp(10 * np.cos(centres - vartheta - np.pi))
    ) + 1e-3 * np.exp(10)
    type_probs = np.full(len(model.type_names), 0.45 / (len(model.type_names) - 1))
    type_probs[type_index] = 0.55

    base = dict(
        points=points,
        point_sigma=sigma,
        ground=FRAME,
        camera_height=CAMERA_HEIGHT,
        rig=RIG,
        box_left=boxes[0],
        box_right=boxes[1],
        max_points=n_points,
        freespace_rho=rho,
        freespace_unknown=unknown,
        freespace_origin=window_origin,
        freespace_cell_size=float(grid.cell_size),
        viewpoint_probs=viewpoint_probs,
        type_probs=type_probs,
        n_keypoints=int(model.appearance.shape[0]),
        heatmap_size=HEATMAP_SIZE,
    )
    plain = make_observation(**base)

    # Heatmaps of what is visible from s*.
    keypoints_c = np.asarray(
        vehicle_to_camera(FRAME, truth.translation, truth.heading, synthesize(model, truth.shape))
    )
    visible_k = np.asarray(visible_keypoints(truth, plain, model))
    visible_e = np.asarray(visible_edges(truth, plain, model))
    edges = np.asarray(model.edges)
    sides = np.asarray(model.edge_sides)
    appearance = np.asarray(model.appearance)
    ends_depth = keypoints_c[edges][..., 2].mean(-1)
    blur = RIG.fx * SIGMA_MODEL_M / ends_depth  # the energy's wireframe blur (sigma_M = 0.1 m)
    keypoint_maps, wire_maps = [], []
    for uv, box in (
        (np.asarray(project(RIG, keypoints_c)), boxes[0]),
        (np.asarray(project_right(RIG, keypoints_c)), boxes[1]),
    ):
        keypoint_maps.append(_blobs(uv[appearance], visible_k[appearance], box))
        wire_maps.append(
            np.stack(
                [
                    _segment_maps(
                        uv[edges[:, 0]], uv[edges[:, 1]], visible_e & sides[:, s], box, blur
                    )
                    for s in range(len(SIDES))
                ]
            )
        )
    wire = np.stack(wire_maps) if wireframes else np.zeros_like(np.stack(wire_maps))
    observation = make_observation(
        **base, keypoint_heatmaps=np.stack(keypoint_maps), wireframe_heatmaps=wire
    )
    return Scene(observation, truth, type_index)


def _depth_buffer(mesh: trimesh.Trimesh, us: np.ndarray, vs: np.ndarray) -> np.ndarray:
    """(len(vs), len(us)) depth Z of the first hit of each pixel's ray with the mesh (inf where
    none): a z-buffer over the triangles, each pixel's depth from the triangle's plane."""
    depth = np.full((len(vs), len(us)), np.inf)
    vertices = np.asarray(mesh.vertices)
    uv = np.asarray(project(RIG, vertices))
    for face in np.asarray(mesh.faces):
        corners, image = vertices[face], uv[face]
        if np.any(corners[:, 2] <= 0.1):
            continue
        cols = np.nonzero((us >= image[:, 0].min()) & (us <= image[:, 0].max()))[0]
        rows = np.nonzero((vs >= image[:, 1].min()) & (vs <= image[:, 1].max()))[0]
        if not (len(cols) and len(rows)):
            continue
        u, v = np.meshgrid(us[cols], vs[rows])
        edge = []  # signed areas of (pixel, edge k) in the image
        for k in range(3):
            a, b = image[k], image[(k + 1) % 3]
            edge.append((b[0] - a[0]) * (v - a[1]) - (b[1] - a[1]) * (u - a[0]))
        edge = np.stack(edge)
        inside = np.all(edge >= 0, axis=0) | np.all(edge <= 0, axis=0)
        normal = np.cross(corners[1] - corners[0], corners[2] - corners[0])
        rays = np.stack([(u - RIG.cx) / RIG.fx, (v - RIG.cy) / RIG.fy, np.ones_like(u)], -1)
        denominator = rays @ normal
        z = np.where(
            inside & (np.abs(denominator) > 1e-12),
            (corners[0] @ normal) / np.where(denominator == 0, 1.0, denominator),
            np.inf,
        )
        block = depth[np.ix_(rows, cols)]
        depth[np.ix_(rows, cols)] = np.minimum(block, np.where(z > 0, z, np.inf))
    return depth


def _stereo_cloud(
    model: ShapeModel, state: VehicleState, mesh: trimesh.Trimesh, rng: np.random.Generator
) -> np.ndarray:
    """(N, 3) points in C, one per left-image pixel (integer pixel centres) whose ray meets the
    vehicle's mesh or the road: the nearer hit, moved along the ray by stereo depth noise of
    ``DISPARITY_NOISE_PX``. Road hits whose line of sight crosses the vehicle's ground box are
    dropped (:func:`_ray_meets_box`)."""
    width, height = IMAGE_SIZE
    us, vs = np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64)
    u, v = np.meshgrid(us, vs)
    rays = np.stack([(u - RIG.cx) / RIG.fx, (v - RIG.cy) / RIG.fy, np.ones_like(u)], -1)
    along = rays @ PLANE.normal  # ray parameter of the road: n.(z r) + d = 0
    road_z = np.where(along < -1e-9, -PLANE.offset / np.where(along < -1e-9, along, -1.0), np.inf)
    mesh_z = _depth_buffer(mesh, us, vs)
    z = np.minimum(road_z, mesh_z)
    on_road = road_z < mesh_z
    keep = np.isfinite(z)
    points = rays[keep] * z[keep, None]
    on_road = on_road[keep]
    hidden = _ray_meets_box(model, state, np.asarray(FRAME.to_ground(points))[:, :2])
    points = points[~(on_road & hidden)]
    depth = points[:, 2]
    noise = rng.normal(0, 1, len(points)) * depth**2 / (RIG.fx * RIG.baseline) * DISPARITY_NOISE_PX
    return points * (1 + noise / depth)[:, None]


def _ray_meets_box(model: ShapeModel, state: VehicleState, xy_g: np.ndarray) -> np.ndarray:
    """Road points (G, (N, 2)) whose line of sight from the camera (above the G origin) crosses
    the vehicle's ground box M_B in the ground plane's projection: the road under the vehicle,
    seen under its body (which a real car's wheels and underbody hide; the model's mesh has
    neither) or behind it. The box counts as opaque from the road up; where the mesh hides a
    road point anyway the z-buffer has already made it a vehicle point."""
    keypoints = np.asarray(synthesize(model, state.shape))
    lo, hi = keypoints[:, :2].min(0), keypoints[:, :2].max(0)
    c, s = np.cos(float(state.heading)), np.sin(float(state.heading))

    def local(d):
        return np.stack([c * d[..., 0] + s * d[..., 1], -s * d[..., 0] + c * d[..., 1]], -1)

    start = local(-np.asarray(state.translation, np.float64))[None]  # the camera's foot, in V
    step = local(xy_g - np.asarray(state.translation)) - start  # segment to each road point
    safe = np.where(np.abs(step) > 1e-12, step, 1e-12)
    t0, t1 = (lo - start) / safe, (hi - start) / safe
    enter = np.minimum(t0, t1).max(axis=1)
    leave = np.maximum(t0, t1).min(axis=1)
    return (enter <= leave) & (leave >= 0) & (enter <= 1)


def scene_initial_particle(model: ShapeModel, scene) -> VehicleState:
    """The paper's initial particle s_0^1 of one scene (its points, viewpoint and type)."""
    from vehrecon_jax.inference.initialisation import initial_particle

    obs = scene.observation
    return initial_particle(
        np.asarray(obs.points),
        np.asarray(obs.viewpoint_probs),
        np.asarray(obs.type_probs),
        np.asarray(model.type_modes),
        mask=np.asarray(obs.point_mask),
        ground=FRAME,
    )


def alternating_initial_particles(model: ShapeModel, scenes) -> list[VehicleState]:
    """The paper's initial particle of each scene, every second one turned by 180 degrees (so
    that recovery from a front/back-flipped initialisation is exercised too)."""
    import jax.numpy as jnp

    from vehrecon_jax.inference.smc import wrap_heading

    initials = []
    for i, scene in enumerate(scenes):
        particle = scene_initial_particle(model, scene)
        if i % 2:
            particle = particle._replace(heading=wrap_heading(particle.heading + jnp.pi))
        initials.append(particle)
    return initials


def infer_scenes(key, initials, scenes, energy_fn, smc):
    """All scenes' vehicles in one bucketed ``infer_vehicles`` call, as the pipeline runs them."""
    from vehrecon_jax.inference.batching import (
        OBSERVATION_PAD_VALUES,
        OBSERVATION_VARIABLE_AXES,
        infer_vehicles,
    )

    return infer_vehicles(
        key,
        initials,
        [s.observation for s in scenes],
        energy_fn,
        smc,
        OBSERVATION_VARIABLE_AXES,
        pad_values=OBSERVATION_PAD_VALUES,
    )
