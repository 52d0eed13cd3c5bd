"""Observations generated from the shape model itself, for the sampler's recovery tests.

For a true state s* = (t*, theta*, gamma*) of the model M:

- 3D points: points spread uniformly over the surface of M(gamma*) at s*, kept where the camera
  sees them (first hit of the ray from the left camera centre, trimesh ray casting), with
  stereo-like noise along the viewing ray: depth sigma ``Z^2 / (f b) * sigma_d`` with
  sigma_d = ``DISPARITY_NOISE_PX`` (0.5 px, sub-pixel matching); the energy is given the
  1-pixel sigma of the paper's error propagation.
- Keypoint heatmaps: Gaussian blobs (peak 0.95, sigma 1.5 heatmap pixels) at the projections of
  the appearance keypoints that the model's visibility table marks visible from s*, in both
  images, over the detection boxes (the projected model's bounding boxes).
- Wireframe heatmaps (optional, else zeros): per side, the visible edges of that side blurred
  as the energy blurs them (``f sigma_M / Z`` pixels, sigma_M = 0.1 m). Then E_W has a needle
  at s* (BC = 1), which 2,200 uniform samples often miss (measured: 6/10 within 0.25 m;
  with the optional gradient refinement 8/10, see ``vehrecon_jax/inference/refine.py``).
- Free space: road points on a grid in front of the camera, dropped where the vehicle hides
  them (ray hits the mesh) or stands on them, plus the vehicle points as object points, counted
  into the free-space grid of :mod:`vehrecon_jax.stereo.freespace`, cut to a window.
- Viewpoint distribution: a von Mises bump (kappa 10, ~18 deg) at the true viewpoint, a
  weaker one (weight 0.3) at the opposite viewpoint (the CNN's typical front/back confusion)
  and a floor; type distribution 0.55 on the true type, the rest spread evenly.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import trimesh

from vehrecon_jax.energy.observation import Observation, make_observation
from vehrecon_jax.energy.visibility import visible_edges, visible_keypoints
from vehrecon_jax.geometry.camera import StereoRig, depth_sigma, project, project_right
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth
from vehrecon_jax.shape.model import SIDES, ShapeModel, synthesize
from vehrecon_jax.state import VehicleState
from vehrecon_jax.stereo.freespace import free_space_from_counts
from vehrecon_jax.stereo.ground_plane import GROUND, OBJECT

RIG = StereoRig(721.5, 721.5, 609.6, 172.9, 0.54, np.zeros(3))
IMAGE_SIZE = (1242, 375)
CAMERA_HEIGHT = 1.65
FRAME = GroundFrame.level(CAMERA_HEIGHT)
DISPARITY_NOISE_PX = 0.5
HEATMAP_SIZE = 16
WINDOW_CELLS = 24
CELL_M = 0.25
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


def _blobs(centres: np.ndarray, valid: np.ndarray, box: np.ndarray, sigma_px: float):
    """(C, h, w) Gaussian blobs at image points ``centres`` (C, 2), in heatmap pixels."""
    h = w = HEATMAP_SIZE
    scale = np.array([(box[2] - box[0]) / w, (box[3] - box[1]) / h])
    cols = box[0] + (np.arange(w) + 0.5) * scale[0]
    rows = box[1] + (np.arange(h) + 0.5) * scale[1]
    du = (cols[None, None, :] - centres[:, 0, None, None]) / scale[0]
    dv = (rows[None, :, None] - centres[:, 1, None, None]) / scale[1]
    maps = 0.95 * np.exp(-(du**2 + dv**2) / (2 * sigma_px**2))
    return np.where(valid[:, None, None], maps, 0.0)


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

    # Free space: visible road points and the vehicle points.
    origin = np.asarray(truth.translation) + rng.uniform(-1, 1, 2) - WINDOW_CELLS * CELL_M / 2
    steps = (np.arange(2 * WINDOW_CELLS) + 0.5) * CELL_M / 2  # two road points per cell and axis
    xs, ys = np.meshgrid(origin[0] + steps, origin[1] + steps, indexing="ij")
    road_g = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], 1)
    road_g = road_g[~_footprint_mask(model, truth, road_g[:, :2])]
    road_c = np.asarray(FRAME.to_camera(road_g))
    road_c = road_c[(road_c[:, 2] > 1.0) & _seen(mesh, road_c)]
    all_points = np.concatenate([road_c, points])
    labels = np.concatenate([np.full(len(road_c), GROUND), np.full(len(points), OBJECT)])
    counts = []
    for label in (GROUND, OBJECT):
        xy = np.asarray(FRAME.to_ground(all_points[labels == label]))[:, :2]
        cell = np.floor((xy - origin) / CELL_M).astype(np.int64)
        inside = np.all((cell >= 0) & (cell < WINDOW_CELLS), axis=1)
        flat = cell[inside, 0] * WINDOW_CELLS + cell[inside, 1]
        counts.append(np.bincount(flat, minlength=WINDOW_CELLS**2).reshape(WINDOW_CELLS, -1))
    grid = free_space_from_counts(counts[0], counts[1], origin, CELL_M)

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
        freespace_rho=grid.rho,
        freespace_unknown=~grid.known,
        freespace_origin=origin,
        freespace_cell_size=CELL_M,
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
        keypoint_maps.append(_blobs(uv[appearance], visible_k[appearance], box, 1.5))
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


def _footprint_mask(model: ShapeModel, state: VehicleState, xy_g: np.ndarray) -> np.ndarray:
    """Ground points under the vehicle's box (in V: inside the keypoints' x-y extent)."""
    keypoints = np.asarray(synthesize(model, state.shape))
    c, s = np.cos(float(state.heading)), np.sin(float(state.heading))
    d = xy_g - np.asarray(state.translation)
    local = np.stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]], 1)
    lo, hi = keypoints[:, :2].min(0), keypoints[:, :2].max(0)
    return np.all((local >= lo) & (local <= hi), axis=1)


def alternating_initial_particles(model: ShapeModel, scenes) -> list[VehicleState]:
    """The paper's initial particle of each scene, every second one turned by 180 degrees (so
    that recovery from a front/back-flipped initialisation is exercised too)."""
    import jax.numpy as jnp

    from vehrecon_jax.inference.initialisation import initial_particle
    from vehrecon_jax.inference.smc import wrap_heading

    initials = []
    for i, scene in enumerate(scenes):
        obs = scene.observation
        particle = initial_particle(
            np.asarray(obs.points),
            np.asarray(obs.viewpoint_probs),
            np.asarray(obs.type_probs),
            np.asarray(model.type_modes),
            mask=np.asarray(obs.point_mask),
            ground=FRAME,
        )
        if i % 2:
            particle = particle._replace(heading=wrap_heading(particle.heading + jnp.pi))
        initials.append(particle)
    return initials
