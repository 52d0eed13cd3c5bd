"""One rendered KITTI-like stereo frame: camera, street, vehicles, the two views and the LiDAR.

Camera (defaults = KITTI's): 1242x375, f = 721.5377 px, principal point (609.5593, 172.854),
baseline 0.5327 m, camera 2 displaced 6 cm from camera 0 as in KITTI's P2. The camera stands
``h ~ N(1.65, 0.03)`` m above the road, pitched ``N(0, 1 deg)`` and rolled ``N(0, 0.5 deg)``
relative to it: ``X_C = R X_C0`` with C0 the level camera, so the road plane in C is
``n = R (0, -1, 0)``, ``n.X + h = 0``, and G is :meth:`GroundFrame.from_plane` of it. Vehicles
are placed by :mod:`vehrecon_jax.synth.layout` as states ``(t, theta)`` in G; the world frame of
the renderer is C (the left camera).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vehrecon_jax.data.kitti import Calibration
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.geometry.ground import GroundFrame, GroundPlane
from vehrecon_jax.render.rasterizer import Intrinsics
from vehrecon_jax.render.scene import (
    PART_BODY,
    PART_LIGHT,
    PART_NONE,
    PART_WHEEL,
    PART_WINDOW,
    Material,
    Mesh,
    PackedScene,
    Scene,
    View,
    render_view,
)
from vehrecon_jax.render.sensor import expose
from vehrecon_jax.synth import LIGHT_LAYOUTS
from vehrecon_jax.synth.background import MeshBuilder, build_background
from vehrecon_jax.synth.layout import Placement, Street, place_vehicles, sample_street
from vehrecon_jax.synth.lidar import simulate_sweep, velo_to_cam_matrix
from vehrecon_jax.synth.vehicles import VehicleModel

#: Linear-RGB paint colours with the rough frequencies of a European street.
PAINTS = (
    ((0.80, 0.80, 0.80), 0.22),  # white
    ((0.45, 0.46, 0.48), 0.20),  # silver
    ((0.18, 0.18, 0.19), 0.15),  # dark grey
    ((0.03, 0.03, 0.035), 0.15),  # black
    ((0.05, 0.09, 0.25), 0.09),  # blue
    ((0.45, 0.05, 0.04), 0.08),  # red
    ((0.20, 0.03, 0.04), 0.04),  # dark red
    ((0.55, 0.48, 0.35), 0.04),  # beige
    ((0.06, 0.18, 0.08), 0.03),  # green
)


#: Albedo of clear (head) and red (tail) light lenses, before the look's brightness scale.
HEAD_LIGHT_ALBEDO = (0.75, 0.72, 0.65)
TAIL_LIGHT_ALBEDO = (0.55, 0.08, 0.05)


@dataclasses.dataclass(frozen=True)
class SynthConfig:
    width: int = 1242
    height: int = 375
    focal: float = 721.5377
    cx: float = 609.5593
    cy: float = 172.854
    baseline: float = 0.5327
    cam2_offset_x: float = 0.06217  # P2[0,3] / f in KITTI
    camera_height: float = 1.65
    camera_height_sigma: float = 0.03
    pitch_sigma_deg: float = 1.0
    roll_sigma_deg: float = 0.5
    min_vehicles: int = 1
    max_vehicles: int = 8
    min_distance: float = 4.0
    max_distance: float = 45.0
    lidar: bool = True
    right_view: bool = True  # False: left view only (training crops; no disparity, no LiDAR)
    free_heading_probability: float = 0.0  # layout.place_vehicles' free role (training only)
    max_along_m: float = 45.0  # farthest placement along the road
    #: "one_colour" (default): one colour per vehicle for all its lights, clear or red at even
    #: odds (the renderer of every table and of the shipped CNN's crops); "front_rear": head
    #: lights clear, tail lights red, as on real cars (opt-in since 2026-12-24; docs/results.md
    #: Part 0k: not the default because a CNN fine-tuned on it did not yet beat the shipped one
    #: where it counts). Both draw the same random numbers, so a seed gives the same scene in
    #: both, and only the tail (or head) lights' colour differs.
    light_layout: str = "one_colour"
    #: Turn every vehicle round in place after the layout is drawn (heading + pi about its
    #: centre; the footprints stay where they are). The frame draws the same random numbers, so a
    #: seed with and without it gives the same street, vehicles, paint and light, each vehicle
    #: seen from its other end: training pairs in which only the end shown decides the
    #: viewpoint (issue 17: both CNNs read a far end-on car the same whichever end it shows).
    turn_around: bool = False

    def __post_init__(self):
        if self.light_layout not in LIGHT_LAYOUTS:
            raise ValueError(
                f"SynthConfig.light_layout must be one of {LIGHT_LAYOUTS}, "
                f"got {self.light_layout!r}"
            )

    def calibration(self) -> Calibration:
        k = np.array([[self.focal, 0, self.cx], [0, self.focal, self.cy], [0, 0, 1.0]])

        def proj(tx):
            return k @ np.concatenate([np.eye(3), np.array([[tx], [0.0], [0.0]])], axis=1)

        return Calibration(
            P2=proj(self.cam2_offset_x),
            P3=proj(self.cam2_offset_x - self.baseline),
            P0=proj(0.0),
            P1=proj(-0.5372),  # camera 1 sits 0.537 m right of camera 0 (KITTI)
            R0_rect=np.eye(3),
            Tr_velo_to_cam=velo_to_cam_matrix(),
            Tr_imu_to_velo=np.array(
                [[1.0, 0, 0, -0.8087], [0, 1.0, 0, 0.3196], [0, 0, 1.0, -0.7997]]
            ),
        )

    @property
    def intrinsics(self) -> Intrinsics:
        return Intrinsics(self.focal, self.focal, self.cx, self.cy, self.width, self.height)


@dataclasses.dataclass(frozen=True)
class FrameLook:
    """Domain randomisation of a frame's appearance, for training crops (beyond the benchmark).

    The defaults are the benchmark's renderer exactly (same values, no extra random draws): a
    range ``(a, a)`` is the constant ``a``; a probability of 0 draws nothing.

    Attributes:
      random_paint_probability: share of vehicles painted a uniformly random colour (HSV with
        any hue) instead of a street paint.
      glass_albedo_scale: multiplies the window glass albedo (dark tinted to light).
      light_albedo_scale: multiplies the head/tail light colour (dim to bright).
      sun_elevation_deg, ambient, exposure: the sun's elevation, the ambient term and the
        exposure (all uniform in their range).
      sky_scale: multiplies the sky's colours (overcast-bright to dim).
      gamma, blur_sigma_px, noise_sigma: the sensor model (:func:`~vehrecon_jax.render.sensor.
        expose`), uniform in their ranges, one draw per frame.
    """

    random_paint_probability: float = 0.0
    glass_albedo_scale: tuple[float, float] = (1.0, 1.0)
    light_albedo_scale: tuple[float, float] = (1.0, 1.0)
    sun_elevation_deg: tuple[float, float] = (25.0, 65.0)
    ambient: tuple[float, float] = (0.35, 0.55)
    exposure: tuple[float, float] = (0.9, 1.2)
    sky_scale: tuple[float, float] = (1.0, 1.0)
    gamma: tuple[float, float] = (2.2, 2.2)
    blur_sigma_px: tuple[float, float] = (0.6, 0.6)
    noise_sigma: tuple[float, float] = (1.5, 1.5)


#: A wide randomisation for CNN training crops (:mod:`vehrecon_jax.cnn.scene_crops`).
TRAINING_LOOK = FrameLook(
    random_paint_probability=0.3,
    glass_albedo_scale=(0.3, 4.0),
    light_albedo_scale=(0.6, 1.3),
    sun_elevation_deg=(8.0, 80.0),
    ambient=(0.2, 0.7),
    exposure=(0.6, 1.5),
    sky_scale=(0.6, 1.15),
    gamma=(1.7, 2.8),
    blur_sigma_px=(0.3, 1.4),
    noise_sigma=(0.5, 4.0),
)


def _draw(rng: np.random.Generator, bounds: tuple[float, float]) -> float:
    """Uniform in ``bounds``; a constant range draws nothing (keeps the benchmark's stream)."""
    lo, hi = bounds
    return float(lo) if lo == hi else float(rng.uniform(lo, hi))


def random_paint(rng: np.random.Generator) -> tuple[float, float, float]:
    """A linear-RGB paint of any hue: HSV with saturation U(0, 1), value U(0.03, 0.9)."""
    import colorsys

    hue, sat, val = rng.uniform(), rng.uniform(), rng.uniform(0.03, 0.9)
    return tuple(float(c) ** 2.2 for c in colorsys.hsv_to_rgb(hue, sat, val ** (1 / 2.2)))


@dataclasses.dataclass
class VehicleInstance:
    """A placed vehicle (instance id k = index + 1)."""

    model: VehicleModel
    placement: Placement
    paint: tuple[float, float, float]
    vertices_c: np.ndarray  # (N, 3) mesh in C


@dataclasses.dataclass
class SynthFrame:
    left: np.ndarray  # (H, W, 3) uint8
    right: np.ndarray | None  # None without SynthConfig.right_view
    view_left: View
    view_right: View | None
    calib: Calibration
    rig: StereoRig
    plane: GroundPlane
    ground: GroundFrame
    street: Street
    vehicles: list[VehicleInstance]
    velodyne: np.ndarray | None  # (N, 4) float32
    packed: PackedScene


def sample_paint(rng: np.random.Generator) -> tuple[float, float, float]:
    weights = np.array([w for _, w in PAINTS])
    colour = np.array(PAINTS[int(rng.choice(len(PAINTS), p=weights / weights.sum()))][0])
    return tuple(float(c) for c in np.clip(colour * rng.uniform(0.85, 1.15), 0, 1))


def camera_pose(rng: np.random.Generator, config: SynthConfig) -> tuple[GroundPlane, GroundFrame]:
    height = rng.normal(config.camera_height, config.camera_height_sigma)
    pitch = np.deg2rad(rng.normal(0.0, config.pitch_sigma_deg))
    roll = np.deg2rad(rng.normal(0.0, config.roll_sigma_deg))
    cp, sp, cr, sr = np.cos(pitch), np.sin(pitch), np.cos(roll), np.sin(roll)
    rot_x = np.array([[1, 0, 0], [0, cp, -sp], [0, sp, cp]])
    rot_z = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    normal = rot_z @ rot_x @ np.array([0.0, -1.0, 0.0])
    plane = GroundPlane(normal, float(height))
    return plane, GroundFrame.from_plane(plane)


def light_faces_at_rear(model) -> np.ndarray:
    """(F,) bool: the model's light faces behind the middle of its length (tail lights).

    x_V points forward (docs/conventions.md, frame V), so a light face whose centroid lies at x
    below the middle of the bounding box's length is at the back.
    """
    vertices = np.asarray(model.vertices, dtype=np.float64)
    centroid_x = vertices[np.asarray(model.faces)][:, :, 0].mean(axis=1)
    middle = 0.5 * (vertices[:, 0].min() + vertices[:, 0].max())
    return (np.asarray(model.part) == PART_LIGHT) & (centroid_x < middle)


def vehicle_vertices_in_camera(ground: GroundFrame, placement: Placement, vertices_v: np.ndarray):
    """V -> G -> C: ``X_C = R_GC (R_z(theta) X_V + (t, 0)) + o``."""
    c, s = np.cos(placement.heading), np.sin(placement.heading)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x_g = vertices_v @ rz.T + np.array([*placement.translation, 0.0])
    return ground.to_camera(x_g)


def turned_round(placement: Placement) -> Placement:
    """``placement`` with its heading + pi, wrapped to (-pi, pi]: the same footprint (V's origin
    is the footprint's centre), the vehicle facing the other way."""
    heading = float((placement.heading + np.pi) % (2 * np.pi))
    heading = heading - 2 * np.pi if heading > np.pi else heading
    return dataclasses.replace(placement, heading=heading)


def make_frame(
    rng: np.random.Generator,
    library: list[VehicleModel],
    config: SynthConfig = SynthConfig(),
    look: FrameLook = FrameLook(),
) -> SynthFrame:
    """Samples and renders one frame (``look``: appearance randomisation, default none).

    Without ``config.right_view`` the right image and view are None and no LiDAR is swept.
    """
    calib = config.calibration()
    rig = calib.rig
    plane, ground = camera_pose(rng, config)
    street = sample_street(rng)
    builder = MeshBuilder(street)
    build_background(builder, rng)
    # X_C = R_GC X_G + o, so X_G = R_GC^T X_C - R_GC^T o
    ground_rt = np.asarray(ground.rotation).T
    ground_frame = (ground_rt, -ground_rt @ np.asarray(ground.origin))
    for mesh in builder.meshes:  # G -> C
        mesh.local = mesh.vertices
        mesh.local_frame = ground_frame
        mesh.vertices = ground.to_camera(mesh.vertices)

    half_fov = float(np.arctan2(config.width / 2, config.focal))
    n_vehicles = int(rng.integers(config.min_vehicles, config.max_vehicles + 1))
    placements = place_vehicles(
        rng,
        street,
        [m.dimensions for m in library],
        n_vehicles,
        half_fov,
        config.min_distance,
        config.max_distance,
        free_probability=config.free_heading_probability,
        max_along=config.max_along_m,
    )
    if config.turn_around:
        placements = [turned_round(p) for p in placements]
    vehicles = []
    g = _draw(rng, look.glass_albedo_scale)
    glass_albedo = (0.03 * g, 0.035 * g, 0.04 * g)
    glass = builder.material(Material(glass_albedo, 0.3, 0.05, 0.6, 60.0, 0.25))
    tyre = builder.material(Material((0.04, 0.04, 0.04), 0.4, 0.01))
    for index, placement in enumerate(placements):
        model = library[placement.model]
        paint = sample_paint(rng)
        if look.random_paint_probability > 0 and rng.random() < look.random_paint_probability:
            paint = random_paint(rng)
        paint_mat = builder.material(Material(paint, 0.10, 0.06, 0.35, 25.0, 0.1))
        # The coin is drawn in both layouts so that a seed's scenes do not depend on the layout.
        one_colour = HEAD_LIGHT_ALBEDO if rng.random() < 0.5 else TAIL_LIGHT_ALBEDO
        brightness = _draw(rng, look.light_albedo_scale)
        if config.light_layout == "one_colour":
            head_albedo = tail_albedo = one_colour
        else:
            head_albedo, tail_albedo = HEAD_LIGHT_ALBEDO, TAIL_LIGHT_ALBEDO
        head_mat, tail_mat = (
            builder.material(
                Material(
                    tuple(float(c) for c in np.clip(np.array(a) * brightness, 0.0, 1.0)),
                    0.1,
                    0.02,
                    0.5,
                    50.0,
                )
            )
            for a in (head_albedo, tail_albedo)
        )
        by_part = np.zeros(5, dtype=np.int32)
        by_part[[PART_NONE, PART_BODY, PART_WINDOW, PART_WHEEL, PART_LIGHT]] = (
            paint_mat,
            paint_mat,
            glass,
            tyre,
            head_mat,
        )
        face_material = by_part[model.part]
        face_material[light_faces_at_rear(model)] = tail_mat
        vertices_c = vehicle_vertices_in_camera(ground, placement, model.vertices)
        # X_V = R_z^T (X_G - t) = R_z^T R_GC^T X_C + R_z^T (-R_GC^T o - t)
        c, s = np.cos(placement.heading), np.sin(placement.heading)
        rz_t = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
        offset_t = ground_frame[1] - np.array([*placement.translation, 0.0])
        vehicle_frame = (rz_t @ ground_rt, rz_t @ offset_t)
        builder.meshes.append(
            Mesh(
                vertices_c,
                model.faces,
                face_material,
                local=model.vertices,
                local_frame=vehicle_frame,
                part=model.part,
                instance=index + 1,
            )
        )
        vehicles.append(VehicleInstance(model, placement, paint, vertices_c))

    sun_el = np.deg2rad(rng.uniform(*look.sun_elevation_deg))
    sun_az = rng.uniform(-np.pi, np.pi)
    sun_g = np.array(
        [np.cos(sun_el) * np.cos(sun_az), np.cos(sun_el) * np.sin(sun_az), np.sin(sun_el)]
    )
    ambient = float(rng.uniform(*look.ambient))
    sky = _draw(rng, look.sky_scale)
    sky_colours = {}
    if sky != 1.0:
        defaults = Scene([], [])
        sky_colours = {
            "sky_top": tuple(float(c) * sky for c in defaults.sky_top),
            "sky_horizon": tuple(float(c) * sky for c in defaults.sky_horizon),
        }
    scene = Scene(
        builder.meshes,
        builder.materials,
        sun_direction=tuple(ground.rotation @ sun_g),
        ambient=ambient,
        **sky_colours,
    )
    packed = scene.packed()
    eye = np.eye(3)
    view_left = render_view(packed, eye, np.zeros(3), config.intrinsics)
    sensor = {
        "gamma": _draw(rng, look.gamma),
        "blur_sigma_px": _draw(rng, look.blur_sigma_px),
        "noise_sigma": _draw(rng, look.noise_sigma),
    }
    exposure = rng.uniform(*look.exposure)
    left = expose(view_left.radiance, rng, exposure, rng.uniform(0.97, 1.03), **sensor)
    view_right = right = velodyne = None
    if config.right_view:
        view_right = render_view(
            packed, eye, np.array([-rig.baseline, 0.0, 0.0]), config.intrinsics
        )
        right = expose(view_right.radiance, rng, exposure, rng.uniform(0.97, 1.03), **sensor)
    if config.lidar and config.right_view:
        # W = C; X_cam0 = X_C - offset
        velodyne = simulate_sweep(packed, (eye, -np.asarray(rig.offset)), rng)
    return SynthFrame(
        left,
        right,
        view_left,
        view_right,
        calib,
        rig,
        plane,
        ground,
        street,
        vehicles,
        velodyne,
        packed,
    )
