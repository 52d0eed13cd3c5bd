"""Rendered training crops for the multi-branch CNN, with their targets.

The paper trains on real KITTI crops with keypoint annotations by Zia et al. and on the type data
set of Yang et al.; neither is available here. We render crops instead, with the renderer of
:mod:`vehrecon_jax.render` (z-buffer, textured shading, sensor model), of vehicles given as
keypoint sets over the shape topology (:mod:`vehrecon_jax.shape.topology`): by default the
procedural template vehicles (:func:`vehrecon_jax.shape.templates.template_exemplars`), one
template set (seed) for training and another for validation, so validation vehicles are
held out.

One sample:

1. A vehicle (K, 3) keypoints in V and its type; a mesh from the topology's faces with parts
   (body of a random colour, glass, head and tail lights) and four wheel cylinders at the hubs.
2. A camera 1.65 m above a level road (a textured ground quad, optionally a wall behind the car),
   the vehicle at distance ``d ~ U(d_min, d_max)`` and ray azimuth ``rho ~ U(-35, 35) deg``, with
   viewpoint ``vartheta ~ U(0, 2 pi)``; heading ``theta = pi + rho - vartheta``
   (:mod:`vehrecon_jax.geometry.viewpoint`).
3. The view is rendered at KITTI's focal length (721.5 px) when the vehicle is small, or at the
   focal length that makes its box about 1.5 S pixels when it is large (the crop is resized to S
   anyway), through the sensor model (blur, gamma, noise); the tight box is the vehicle's full
   projection (coverage mask), the crop its bilinear resize to S x S
   (:mod:`~vehrecon_jax.cnn.crops`).
4. Targets: appearance keypoints in normalised crop coordinates and their visibility (z-buffer
   test: the keypoint is no farther than ``0.1 m + 1%`` behind the rendered surface at its pixel
   or a neighbour, and inside the box); wireframe maps of the four sides from the visible pieces
   of the side's edges (``topology.edge_sides`` of this vehicle; visibility by the same z-buffer
   test at points every pixel along the edge); viewpoint; type index.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vehrecon_jax.cnn.crops import crop_and_resize, image_to_crop, pixel_range_box
from vehrecon_jax.cnn.targets import wireframe_map
from vehrecon_jax.geometry.ground import GroundFrame, vehicle_to_camera
from vehrecon_jax.render.rasterizer import Intrinsics, project_points
from vehrecon_jax.render.scene import (
    PART_BODY,
    PART_LIGHT,
    PART_NONE,
    PART_WHEEL,
    PART_WINDOW,
    Material,
    Mesh,
    Scene,
    render_view,
)
from vehrecon_jax.render.sensor import expose
from vehrecon_jax.shape import topology as topo

KITTI_FOCAL_PX = 721.5
CAMERA_HEIGHT_M = 1.65


@dataclasses.dataclass(frozen=True)
class RenderSettings:
    crop_size: int = 128
    distance_m: tuple[float, float] = (5.0, 30.0)
    ray_azimuth_deg: float = 35.0
    keypoint_sigma: float = 0.02  # Gaussian blob sigma, fraction of the crop size
    wireframe_sigma: float = 0.012
    wall_probability: float = 0.5


def _station_point(index: int) -> tuple[int, str, str]:
    if index >= topo.N_STATIONS * topo.RING_SIZE:
        return -1, "wheel", "wheel"
    station, j = divmod(index, topo.RING_SIZE)
    point, side = topo.RING[j]
    return station, point, side


_ST = {name: i for i, name in enumerate(topo.STATIONS)}


def face_parts(faces: np.ndarray = topo.FACES) -> np.ndarray:
    """(F,) part label of each topology face: glass, lights or body."""
    parts = np.full(len(faces), PART_BODY, dtype=np.uint8)
    for f, tri in enumerate(faces):
        info = [_station_point(int(k)) for k in tri]
        stations = {s for s, _, _ in info}
        points = {p for _, p, _ in info}
        sides = {s for _, _, s in info}
        if stations <= set(range(_ST["cowl"], _ST["deck"] + 1)) and points <= {"belt", "top"}:
            if "centre" not in sides and points == {"belt", "top"}:
                parts[f] = PART_WINDOW  # side windows
        if points <= {"top"} and (
            stations <= {_ST["cowl"], _ST["roof_front"]}
            or stations <= {_ST["roof_back"], _ST["deck"]}
        ):
            parts[f] = PART_WINDOW  # windscreen, rear window
        if points <= {"low", "belt"} and "centre" not in sides:
            if stations <= {_ST["front_face"], _ST["front_bumper"]}:
                parts[f] = PART_LIGHT
            if stations <= {_ST["rear_face"], _ST["rear_bumper"]}:
                parts[f] = PART_LIGHT
    return parts


_FACE_PARTS = face_parts()


def wheel_mesh(hub: np.ndarray, radius: float, width: float, segments: int = 14):
    """A closed cylinder along y_V with its outer disc at ``hub`` (V coordinates)."""
    inward = -np.sign(hub[1]) * width
    angles = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    ring = np.stack([radius * np.cos(angles), np.zeros(segments), radius * np.sin(angles)], 1)
    outer = ring + hub
    inner = ring + hub + np.array([0.0, inward, 0.0])
    vertices = np.concatenate([outer, inner, [hub, hub + np.array([0.0, inward, 0.0])]])
    faces = []
    for i in range(segments):
        j = (i + 1) % segments
        faces += [(i, j, segments + j), (i, segments + j, segments + i)]
        faces += [(2 * segments, j, i), (2 * segments + 1, segments + i, segments + j)]
    return vertices, np.asarray(faces, dtype=np.int64)


@dataclasses.dataclass
class Sample:
    image: np.ndarray  # (S, S, 3) uint8
    wireframe: np.ndarray  # (S, S, 4) uint8 (value x 255)
    keypoints: np.ndarray  # (C_A, 2) normalised crop coordinates
    keypoint_visible: np.ndarray  # (C_A,) bool
    viewpoint: float
    type_index: int
    box_wh: np.ndarray  # (2,) box size in rendered pixels


def zbuffer_visible(points_c, uv, depth, tolerance_m=0.1, neighbourhood: int = 1):
    """Z-buffer visibility of camera-frame points at projected ``uv``: no farther than
    ``tolerance_m + 1 %`` behind the rendered surface at their pixel or, with ``neighbourhood``
    1, at one of its 8 neighbours (0: the pixel alone)."""
    h, w = depth.shape
    col = np.round(uv[:, 0]).astype(int)
    row = np.round(uv[:, 1]).astype(int)
    best = np.full(len(points_c), -np.inf)
    steps = range(-neighbourhood, neighbourhood + 1)
    for dr in steps:
        for dc in steps:
            r, c = np.clip(row + dr, 0, h - 1), np.clip(col + dc, 0, w - 1)
            best = np.maximum(best, depth[r, c])
    z = points_c[:, 2]
    inside = (col >= 0) & (col < w) & (row >= 0) & (row < h)
    return inside & (z <= best + tolerance_m + 0.01 * z)


def inside_box(uv, box) -> np.ndarray:
    """(N,) bool: image points ``uv`` (N, 2) inside the box ``(u0, v0, u1, v1)``, edges included."""
    return (uv[:, 0] >= box[0]) & (uv[:, 0] <= box[2]) & (uv[:, 1] >= box[1]) & (uv[:, 1] <= box[3])


def side_maps(
    keypoints_v, keypoints_c, intrinsics, depth, box, size: int, sigma: float, neighbourhood=1
):
    """(S, S, 4) float32 wireframe-side targets of one vehicle in the crop of ``box``.

    For each side (front, back, left, right; ``topology.edge_sides`` of this vehicle) the visible
    pieces of its edges: points every pixel along each edge, kept where the z-buffer ``depth``
    shows them (:func:`zbuffer_visible` with ``neighbourhood``), drawn as polylines blurred by
    ``sigma`` (fraction of S).
    ``keypoints_c``: the vehicle's keypoints in the camera frame of ``intrinsics``.
    """
    sides = topo.edge_sides(keypoints_v)
    wire = np.zeros((size, size, 4), dtype=np.float32)
    box_px = max(box[2] - box[0], box[3] - box[1])
    for w in range(4):
        edges = topo.EDGES[sides[:, w]]
        if len(edges) == 0:
            continue
        pa, pb = keypoints_c[edges[:, 0]], keypoints_c[edges[:, 1]]
        ua, ub = project_points(pa, intrinsics), project_points(pb, intrinsics)
        counts = np.clip(np.linalg.norm(ub - ua, axis=1), 2, 4 * box_px).astype(int) + 1
        edge_of = np.repeat(np.arange(len(edges)), counts)
        first = np.cumsum(counts) - counts
        t = ((np.arange(len(edge_of)) - first[edge_of]) / (counts[edge_of] - 1))[:, None]
        pts = pa[edge_of] + t * (pb[edge_of] - pa[edge_of])
        puv = project_points(pts, intrinsics)
        vis = zbuffer_visible(pts, puv, depth, neighbourhood=neighbourhood)
        xy = image_to_crop(puv, box, size)
        # runs of consecutive visible points of one edge are the drawn polylines
        starts = vis & ~np.r_[False, vis[:-1] & (edge_of[1:] == edge_of[:-1])]
        run_id = np.cumsum(starts) - 1
        polylines = np.split(xy[vis], np.flatnonzero(np.diff(run_id[vis])) + 1) if vis.any() else []
        wire[..., w] = wireframe_map(polylines, size, sigma * size)
    return wire


def render_sample(
    keypoints_v: np.ndarray,
    type_index: int,
    rng: np.random.Generator,
    settings: RenderSettings = RenderSettings(),
    viewpoint: float | None = None,
) -> Sample | None:
    """One rendered crop with targets (None if the vehicle leaves the rendered window).

    ``viewpoint`` (radians) fixes the azimuth instead of drawing it.
    """
    size = settings.crop_size
    distance = rng.uniform(*settings.distance_m)
    rho = np.deg2rad(rng.uniform(-settings.ray_azimuth_deg, settings.ray_azimuth_deg))
    drawn = rng.uniform(0, 2 * np.pi)
    viewpoint = drawn if viewpoint is None else float(viewpoint)
    theta = np.pi + rho - viewpoint
    translation = np.array([distance * np.cos(rho), distance * np.sin(rho)])
    frame = GroundFrame.level(CAMERA_HEIGHT_M)

    def to_cam(points_v):
        return np.asarray(vehicle_to_camera(frame, translation, theta, np.asarray(points_v)))

    body_c = to_cam(keypoints_v)
    wheel_names = ("wheel.front.left", "wheel.front.right", "wheel.back.left", "wheel.back.right")
    wheels = []
    radius = float(keypoints_v[topo.keypoint_index(wheel_names[0]), 2])
    for name in wheel_names:
        v, f = wheel_mesh(keypoints_v[topo.keypoint_index(name)], radius, 0.22)
        wheels.append((to_cam(v), f))

    # Focal length: KITTI's, reduced when the box would exceed ~1.5 S pixels.
    all_c = np.concatenate([body_c] + [w[0] for w in wheels])
    unit = project_points(all_c, Intrinsics(1.0, 1.0, 0.0, 0.0, 1, 1))
    extent = np.ptp(unit, axis=0).max()
    focal = min(KITTI_FOCAL_PX, 1.5 * size / max(extent, 1e-6))
    lo, hi = unit.min(0) * focal, unit.max(0) * focal
    margin = 0.15 * (hi - lo) + 4
    width = int(np.ceil(hi[0] - lo[0] + 2 * margin[0]))
    height = int(np.ceil(hi[1] - lo[1] + 2 * margin[1]))
    intr = Intrinsics(focal, focal, -lo[0] + margin[0], -lo[1] + margin[1], width, height)

    body_colour = tuple(rng.uniform(0.05, 0.9, 3) * rng.uniform(0.5, 1.0))
    materials = [
        Material(body_colour, texture_amplitude=0.08, specular=0.4, texture_seed=1),
        Material((0.05, 0.06, 0.08), texture_amplitude=0.05, specular=0.6, sky_reflection=0.8),
        Material((0.03, 0.03, 0.03), texture_amplitude=0.2, texel_m=0.01, texture_seed=2),
        Material((0.9, 0.85, 0.7), texture_amplitude=0.05, specular=0.3),
        Material(
            tuple(rng.uniform(0.2, 0.5, 3)), texture_amplitude=0.5, texel_m=0.03, texture_seed=3
        ),
        Material(
            tuple(rng.uniform(0.1, 0.9, 3)), texture_amplitude=0.6, texel_m=0.05, texture_seed=4
        ),
    ]
    material_of_part = np.array([0, 0, 1, 2, 3])  # by PART_*
    meshes = [
        Mesh(
            body_c,
            topo.FACES,
            material_of_part[_FACE_PARTS],
            local=keypoints_v,
            part=_FACE_PARTS,
            instance=1,
        )
    ]
    for v, f in wheels:
        meshes.append(Mesh(v, f, np.full(len(f), 2), part=np.full(len(f), PART_WHEEL), instance=1))
    centre = np.array([translation[0], translation[1]])
    ground_g = np.array([[-40, -40, 0], [40, -40, 0], [40, 40, 0], [-40, 40, 0]], float)
    ground_g[:, :2] += centre
    ground_c = np.asarray(frame.to_camera(ground_g))
    meshes.append(
        Mesh(
            ground_c,
            np.array([[0, 1, 2], [0, 2, 3]]),
            np.array([4, 4]),
            part=np.array([PART_NONE, PART_NONE]),
        )
    )
    if rng.uniform() < settings.wall_probability:
        back = distance + rng.uniform(6, 20)
        g = np.array([[back, -60, 0], [back, 60, 0], [back, 60, 12], [back, -60, 12]], float)
        meshes.append(
            Mesh(
                np.asarray(frame.to_camera(g)),
                np.array([[0, 1, 2], [0, 2, 3]]),
                np.array([5, 5]),
                part=np.array([PART_NONE, PART_NONE]),
            )
        )
    sun = (rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(0.3, 1.0))
    scene = Scene(meshes, materials, sun_direction=sun, ambient=rng.uniform(0.3, 0.6))
    view = render_view(scene.packed(), np.eye(3), np.zeros(3), intr)
    image = expose(view.radiance, rng, exposure=rng.uniform(0.6, 1.4))

    cover = view.coverage[0]
    rows, cols = np.nonzero(cover.any(axis=1))[0], np.nonzero(cover.any(axis=0))[0]
    if len(rows) < 4 or len(cols) < 4 or rows[0] == 0 or cols[0] == 0:
        return None
    if rows[-1] >= height - 1 or cols[-1] >= width - 1:
        return None
    box = pixel_range_box(cols[0], rows[0], cols[-1] + 1, rows[-1] + 1)
    crop = crop_and_resize(image, box, size)

    appearance_c = body_c[topo.APPEARANCE]
    uv = project_points(appearance_c, intr)
    visible = zbuffer_visible(appearance_c, uv, view.depth) & inside_box(uv, box)
    crop_xy = image_to_crop(uv, box, size)
    keypoints = (crop_xy + 0.5) / size

    wire = side_maps(keypoints_v, body_c, intr, view.depth, box, size, settings.wireframe_sigma)
    return Sample(
        image=crop,
        wireframe=np.round(wire * 255).astype(np.uint8),
        keypoints=keypoints.astype(np.float32),
        keypoint_visible=visible,
        viewpoint=float(viewpoint),
        type_index=int(type_index),
        box_wh=np.array([box[2] - box[0], box[3] - box[1]], dtype=np.float32),
    )


def render_dataset(
    vehicles: np.ndarray,
    type_indices,
    n_samples: int,
    seed: int,
    settings: RenderSettings = RenderSettings(),
    progress: bool = True,
) -> dict[str, np.ndarray]:
    """``n_samples`` crops of vehicles drawn uniformly from ``vehicles`` (N, K, 3).

    Returns a dict of stacked arrays (the batch layout of :mod:`vehrecon_jax.cnn.augment`, images
    and wireframe maps as uint8) plus ``box_wh``. Deterministic for a given seed.
    """
    rng = np.random.default_rng(seed)
    type_indices = np.asarray(type_indices)
    samples: list[Sample] = []
    bar = tqdm(total=n_samples, desc="render crops", disable=not progress, leave=False)
    while len(samples) < n_samples:
        i = int(rng.integers(len(vehicles)))
        sample = render_sample(vehicles[i], int(type_indices[i]), rng, settings)
        if sample is not None:
            samples.append(sample)
            bar.update(1)
    bar.close()
    return {
        "images": np.stack([s.image for s in samples]),
        "wireframe": np.stack([s.wireframe for s in samples]),
        "keypoints": np.stack([s.keypoints for s in samples]),
        "keypoint_visible": np.stack([s.keypoint_visible for s in samples]),
        "viewpoint": np.array([s.viewpoint for s in samples], dtype=np.float32),
        "type": np.array([s.type_index for s in samples], dtype=np.int32),
        "box_wh": np.stack([s.box_wh for s in samples]),
    }


def template_vehicles(seed: int) -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    """(N, K, 3) template keypoints, (N,) type indices, type names (templates.TYPE_NAMES)."""
    from vehrecon_jax.shape.templates import TYPE_NAMES, template_exemplars

    points, labels = template_exemplars(seed)
    return points, np.array([TYPE_NAMES.index(t) for t in labels]), tuple(TYPE_NAMES)


def cad_vehicles(folder: Path, type_names, cache: Path):
    """CAD vehicles as keypoint sets: the meshes in ``folder`` registered to the topology.

    Returns (N, K, 3) keypoints in V, (N,) indices into ``type_names`` and the model ids. The
    registration (:func:`vehrecon_jax.shape.annotate.annotate_mesh`) is cached as JSON in
    ``cache`` (the layout of ``vehrecon synth``'s ``cad_keypoints/``).

    Raises:
      InputError: no model in ``folder``, or a model's type is not among ``type_names``.
    """
    from vehrecon_jax.errors import InputError
    from vehrecon_jax.synth.vehicles import load_vehicle_library, registered_keypoints_function

    models = load_vehicle_library([folder])
    names = list(type_names or ())
    missing = sorted({m.fine_type for m in models} - set(names))
    if missing:
        raise InputError(folder, f"types {missing} are not among the network's types {names}")
    keypoints_of = registered_keypoints_function(cache)
    if keypoints_of is None:
        raise InputError(folder, "the shape annotation (CAD registration) is unavailable")
    points = np.stack([keypoints_of(m) for m in models])
    types = np.array([names.index(m.fine_type) for m in models])
    return points, types, [m.name for m in models]
