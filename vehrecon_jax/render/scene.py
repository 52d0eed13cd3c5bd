"""Textured, shaded triangle scenes rendered into a view: colour, depth, instance, face, part ids.

A :class:`Scene` is a list of meshes (vertices in one world frame W, per-face material and part
label, one instance id per mesh: 0 for background, k > 0 for vehicle k) and a material table.
:func:`render_view` draws it from a camera ``X_cam = R X_W + t``.

Shading (linear radiance in [0, 1], before the sensor model of :mod:`vehrecon_jax.render.sensor`):

``L = albedo (a + (1 - a) max(0, n.l)) + k_s max(0, n.h)^s + k_r (1 - |n.v|)^2 L_sky``

with ``albedo = colour (1 + A T(p))`` (``T`` the solid texture of
:mod:`vehrecon_jax.render.texture` at the surface point ``p`` in the mesh's own frame, amplitude
``A``), flat face normals ``n`` turned towards the camera, sun direction ``l``, view direction
``v``, half vector ``h``. The diffuse and textured part is view-independent, so both stereo views
agree there; specular highlights and sky reflections on windows move with the viewpoint, as on real
cars, and are what makes car bodies hard for a stereo matcher.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import numpy as np

from vehrecon_jax.render.rasterizer import Fragments, Intrinsics, interpolate, rasterize
from vehrecon_jax.render.texture import solid_texture

#: Part labels written per pixel.
PART_NONE, PART_BODY, PART_WINDOW, PART_WHEEL, PART_LIGHT = 0, 1, 2, 3, 4
PART_NAMES = ("none", "body", "window", "wheel", "light")


@dataclasses.dataclass(frozen=True)
class Material:
    """Surface appearance.

    Attributes:
      colour: linear RGB albedo in [0, 1].
      texture_amplitude: relative albedo variation ``A`` of the solid texture.
      texel_m: size of one noise texel on the surface (metres): the texture's grain.
      specular: ``k_s``; shininess: ``s``.
      sky_reflection: ``k_r`` (glass).
      texture_seed: which noise tiles.
    """

    colour: tuple[float, float, float]
    texture_amplitude: float = 0.3
    texel_m: float = 0.02
    specular: float = 0.0
    shininess: float = 30.0
    sky_reflection: float = 0.0
    texture_seed: int = 0


@dataclasses.dataclass
class Mesh:
    """A triangle mesh in the world frame.

    Attributes:
      vertices: (N, 3) in W.
      faces: (F, 3) int.
      material: (F,) index into the scene's material table.
      local: (N, 3) coordinates in the mesh's own frame, where textures live (default: vertices).
      local_frame: optional (R, t) with ``local = R X_W + t`` for every vertex (a rigid object
        frame). When every mesh has one, views compute the per-pixel local point from the
        visible surface point instead of interpolating, which is cheaper.
      part: (F,) part label per face (PART_*).
      instance: 0 background, k > 0 vehicle k.
    """

    vertices: np.ndarray
    faces: np.ndarray
    material: np.ndarray
    local: np.ndarray | None = None
    local_frame: tuple[np.ndarray, np.ndarray] | None = None
    part: np.ndarray | None = None
    instance: int = 0


@dataclasses.dataclass
class Scene:
    meshes: list[Mesh]
    materials: list[Material]
    sky_top: tuple[float, float, float] = (0.55, 0.70, 0.90)
    sky_horizon: tuple[float, float, float] = (0.92, 0.94, 0.96)
    sun_direction: tuple[float, float, float] = (0.3, 0.4, 0.85)  # in W, towards the sun
    ambient: float = 0.45

    def packed(self) -> PackedScene:
        """Concatenates the meshes into flat arrays (done once per frame, shared by all views)."""
        verts, local, faces, material, part, instance = [], [], [], [], [], []
        frames, face_frame, frame_ids = [], [], {}
        offset = 0
        for mesh in self.meshes:
            if mesh.local_frame is not None:
                key = id(mesh.local_frame)
                if key not in frame_ids:
                    frame_ids[key] = len(frames)
                    rot, trans = mesh.local_frame
                    frames.append(np.concatenate([np.asarray(rot), np.asarray(trans)[:, None]], 1))
                face_frame.append(np.full(len(mesh.faces), frame_ids[key], dtype=np.int32))
            else:
                face_frame.append(np.full(len(mesh.faces), -1, dtype=np.int32))
            v = np.asarray(mesh.vertices, dtype=np.float64)
            f = np.asarray(mesh.faces, dtype=np.int64)
            verts.append(v)
            local.append(v if mesh.local is None else np.asarray(mesh.local, dtype=np.float64))
            faces.append(f + offset)
            material.append(np.broadcast_to(np.asarray(mesh.material, dtype=np.int32), (len(f),)))
            part.append(
                np.zeros(len(f), np.uint8) if mesh.part is None else np.asarray(mesh.part, np.uint8)
            )
            instance.append(np.full(len(f), mesh.instance, dtype=np.int32))
            offset += len(v)
        table = self.materials
        all_local = np.concatenate(local)
        all_faces = np.concatenate(faces)
        return PackedScene(
            vertices=np.concatenate(verts),
            local=all_local.astype(np.float32),
            faces=all_faces,
            face_normal_local=face_normals(all_local, all_faces).astype(np.float32),
            face_frame=np.concatenate(face_frame),
            frames=np.asarray(frames, dtype=np.float64).reshape(-1, 3, 4),
            face_material=np.concatenate(material),
            face_part=np.concatenate(part),
            face_instance=np.concatenate(instance),
            colour=np.array([m.colour for m in table], dtype=np.float32),
            amplitude=np.array([m.texture_amplitude for m in table], dtype=np.float32),
            texel=np.array([m.texel_m for m in table], dtype=np.float32),
            specular=np.array([m.specular for m in table], dtype=np.float32),
            shininess=np.array([m.shininess for m in table], dtype=np.float32),
            sky_reflection=np.array([m.sky_reflection for m in table], dtype=np.float32),
            texture_seed=np.array([m.texture_seed for m in table], dtype=np.int32),
            sky_top=np.asarray(self.sky_top, np.float32),
            sky_horizon=np.asarray(self.sky_horizon, np.float32),
            sun=np.asarray(self.sun_direction, np.float64) / np.linalg.norm(self.sun_direction),
            ambient=float(self.ambient),
            n_instances=int(max([m.instance for m in self.meshes] + [0])),
        )


class PackedScene(NamedTuple):
    vertices: np.ndarray
    local: np.ndarray
    faces: np.ndarray
    face_normal_local: np.ndarray
    face_frame: np.ndarray  # (F,) index into frames, -1 where the mesh has no rigid local frame
    frames: np.ndarray  # (n, 3, 4) [R | t] with local = R X_W + t
    face_material: np.ndarray
    face_part: np.ndarray
    face_instance: np.ndarray
    colour: np.ndarray
    amplitude: np.ndarray
    texel: np.ndarray
    specular: np.ndarray
    shininess: np.ndarray
    sky_reflection: np.ndarray
    texture_seed: np.ndarray
    sky_top: np.ndarray
    sky_horizon: np.ndarray
    sun: np.ndarray
    ambient: float
    n_instances: int


class View:
    """One rendered view.

    Attributes:
      radiance: (H, W, 3) float32 linear colour in [0, ~1.2].
      depth: (H, W) float32 camera z, +inf for sky.
      instance: (H, W) int32, 0 background/sky, k vehicle k (visible surface).
      face: (H, W) int32 index into the packed scene's faces, -1 for sky.
      part: (H, W) uint8 PART_* label.
      coverage: (n_instances, H, W) bool, full unoccluded projection of each vehicle in the image.
      points: (H, W, 3) float32 visible surface point in the camera frame (0 for sky).
    """

    def __init__(self, radiance, depth, instance, face, part, coverage, points):
        self.radiance = radiance
        self.depth = depth
        self.instance = instance
        self.face = face
        self.part = part
        self.coverage = coverage
        self.points = points


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis of length 3 (explicit: NumPy's small-axis sums are slow)."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _affine(points: np.ndarray, rot: np.ndarray, trans: np.ndarray) -> np.ndarray:
    """``points @ rot.T + trans`` for (P, 3) float32 points, elementwise."""
    r = rot.astype(np.float32)
    t = trans.astype(np.float32)
    x, y, z = points[:, 0], points[:, 1], points[:, 2]
    return np.stack([r[i, 0] * x + r[i, 1] * y + r[i, 2] * z + t[i] for i in range(3)], axis=1)


def face_normals(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Unit normals (F, 3) of the triangles (zero for degenerate ones)."""
    tri = vertices[faces]
    n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
    norm = np.linalg.norm(n, axis=1, keepdims=True)
    return n / np.where(norm > 0, norm, 1.0)


def render_view(
    scene: PackedScene, rotation: np.ndarray, translation: np.ndarray, intrinsics: Intrinsics
) -> View:
    """Renders ``scene`` from the camera ``X_cam = rotation X_W + translation``."""
    rotation = np.asarray(rotation, dtype=np.float64)
    vertices = scene.vertices @ rotation.T + np.asarray(translation, dtype=np.float64)
    groups = scene.face_instance - 1
    fragments: Fragments = rasterize(
        vertices, scene.faces, intrinsics, groups=groups, n_groups=scene.n_instances
    )
    face = fragments.face
    drawn = face >= 0
    f = np.where(drawn, face, 0)
    # the visible point by back-projection of each pixel at its depth (exact, cheaper than
    # interpolating the corners)
    height, width = face.shape
    depth = np.where(drawn, fragments.depth, np.float32(0.0))
    cols = (np.arange(width, dtype=np.float32) - np.float32(intrinsics.cx)) / np.float32(
        intrinsics.fx
    )
    rows = (np.arange(height, dtype=np.float32) - np.float32(intrinsics.cy)) / np.float32(
        intrinsics.fy
    )
    points = np.stack([depth * cols[None, :], depth * rows[:, None], depth], axis=-1).astype(
        np.float32
    )
    if np.all(scene.face_frame >= 0):
        # local = R_m X_W + t_m with X_W = R^T (X_cam - t): one rigid map per object frame
        # (composed into one map per frame; elementwise, as BLAS threads fight on shared cores)
        flat_frame = np.where(drawn, scene.face_frame[f], -1).reshape(-1)
        flat_points = points.reshape(-1, 3)
        local = np.zeros_like(flat_points)
        for index in np.unique(flat_frame[flat_frame >= 0]):
            sel = np.flatnonzero(flat_frame == index)
            rt = scene.frames[index]
            rot_local = rt[:, :3] @ rotation.T
            trans_local = rt[:, 3] - rot_local @ np.asarray(translation, dtype=np.float64)
            local[sel] = _affine(flat_points[sel], rot_local, trans_local)
        local = local.reshape(points.shape)
    else:
        local = interpolate(fragments, scene.faces, scene.local)
    mat = scene.face_material[f]

    normals = face_normals(vertices, scene.faces).astype(np.float32)[f]  # (H, W, 3)
    view_dir = -points / np.maximum(np.sqrt(_dot(points, points)), 1e-6)[..., None]
    facing = _dot(normals, view_dir)
    normals = normals * np.where(facing < 0, np.float32(-1.0), np.float32(1.0))[..., None]
    n_dot_v = np.abs(facing)
    sun = (rotation @ scene.sun).astype(np.float32)
    n_dot_l = np.clip(_dot(normals, sun), 0.0, 1.0)
    half = sun[None, None, :] + view_dir
    half /= np.maximum(np.sqrt(_dot(half, half)), 1e-6)[..., None]
    n_dot_h = np.clip(_dot(normals, half), 0.0, 1.0)

    # pixel footprint on the surface (metres): the mip level of the texture
    footprint = np.where(drawn, depth, 1.0) / (intrinsics.fx * np.maximum(n_dot_v, 0.15))
    texture = np.zeros(face.shape, dtype=np.float32)
    for seed in np.unique(scene.texture_seed):
        uses = drawn & (scene.texture_seed[mat] == seed)
        if uses.any():
            sampled = solid_texture(
                local, scene.face_normal_local[f], scene.texel[mat], footprint, int(seed)
            )
            texture = np.where(uses, sampled, texture)
    albedo = scene.colour[mat] * np.clip(1.0 + scene.amplitude[mat] * texture, 0.05, 2.0)[..., None]
    diffuse = albedo * (scene.ambient + (1.0 - scene.ambient) * n_dot_l)[..., None]
    specular = np.zeros(face.shape, dtype=np.float32)
    shiny = np.flatnonzero(drawn.reshape(-1) & (scene.specular[mat].reshape(-1) > 0))
    flat_mat = mat.reshape(-1)[shiny]
    specular.reshape(-1)[shiny] = (
        scene.specular[flat_mat] * n_dot_h.reshape(-1)[shiny] ** scene.shininess[flat_mat]
    )

    rows = np.linspace(0.0, 1.0, height, dtype=np.float32)[:, None, None]
    sky = (1.0 - rows) * scene.sky_top + rows * scene.sky_horizon  # (H, 1, 3)
    sky = np.broadcast_to(sky, (height, width, 3))
    reflection = (scene.sky_reflection[mat] * (1.0 - n_dot_v) ** 2)[..., None] * scene.sky_horizon
    radiance = diffuse + specular[..., None] + reflection
    radiance = np.where(drawn[..., None], radiance, sky).astype(np.float32)
    instance = np.where(drawn, scene.face_instance[f], 0).astype(np.int32)
    part = np.where(drawn, scene.face_part[f], PART_NONE).astype(np.uint8)
    return View(radiance, fragments.depth, instance, face, part, fragments.coverage, points)
