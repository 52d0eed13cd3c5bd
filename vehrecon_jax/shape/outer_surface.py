"""The *outer* surface of a mesh: the faces a ray from outside can hit.

CAD vehicle meshes contain interiors (seats, dashboards, engine parts, double walls), so plain
surface sampling mixes in points no camera can see. We cast a grid of parallel rays from each of
``OUTER_DIRECTIONS`` (unit vectors from the vehicle towards the viewer, azimuths all around and
elevations 0..90 deg -- the vehicle stands on the ground, so no ray comes from below) and keep
the first face each ray hits (unless hit at a grazing angle, ``|cos| < MIN_COS``). Faces hit
at least once form the outer surface; area-weighted
samples on them are the outer-surface point set used by registration and its residual.

First hit per ray: orthographic projection onto the plane orthogonal to the direction, a
barycentric inside test against every face and the largest depth along the direction (closest
to the viewer) among the faces containing the ray; vectorised in JAX over rays x faces, with
the face array padded to a fixed size so that one compilation serves every mesh.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

FACE_PAD = 1024  # face arrays are padded to a multiple of this (one jit per size class)
MIN_COS = 0.1  # hits closer than ~84 deg to the face normal's perpendicular do not count


def outer_directions(n_azimuth: int = 8, elevations_deg=(0.0, 40.0)) -> np.ndarray:
    """(D, 3) unit directions: ``n_azimuth`` azimuths per elevation, plus straight down-view."""
    dirs = []
    for el in np.deg2rad(np.asarray(elevations_deg)):
        for az in np.arange(n_azimuth) * 2 * np.pi / n_azimuth + el:  # stagger the rings
            dirs.append((np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)))
    dirs.append((0.0, 0.0, 1.0))
    return np.asarray(dirs)


OUTER_DIRECTIONS = outer_directions()


def _plane(direction):
    helper = jnp.where(jnp.abs(direction[2]) < 0.9, jnp.array([0.0, 0, 1]), jnp.array([1.0, 0, 0]))
    u1 = jnp.cross(direction, helper)
    u1 = u1 / jnp.linalg.norm(u1)
    return jnp.stack([u1, jnp.cross(direction, u1)], axis=-1)  # (3, 2)


@jax.jit
def _first_hits(triangles, directions, grid_unit):
    """(D, R) index of the first face hit by each ray (-1: none).

    Rays of direction d are laid on a regular grid over the projected bounding box of the
    triangles (``grid_unit`` (R, 2) in [0, 1]^2).
    """

    def one(direction):
        plane = _plane(direction)
        t2 = triangles @ plane  # (F, 3, 2)
        td = triangles @ direction  # (F, 3)
        valid = jnp.any(triangles != 0, axis=(1, 2))
        lo = jnp.min(jnp.where(valid[:, None, None], t2, jnp.inf), axis=(0, 1))
        hi = jnp.max(jnp.where(valid[:, None, None], t2, -jnp.inf), axis=(0, 1))
        rays = lo + grid_unit * (hi - lo)  # (R, 2)
        a = t2[:, 1] - t2[:, 0]
        b = t2[:, 2] - t2[:, 0]
        det = a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]
        ok = valid & (jnp.abs(det) > 1e-12)
        inv = jnp.where(ok, 1.0 / jnp.where(ok, det, 1.0), 0.0)
        qx = rays[:, None, 0] - t2[None, :, 0, 0]
        qy = rays[:, None, 1] - t2[None, :, 0, 1]
        beta = (qx * b[None, :, 1] - qy * b[None, :, 0]) * inv
        gamma = (qy * a[None, :, 0] - qx * a[None, :, 1]) * inv
        inside = ok & (beta >= 0) & (gamma >= 0) & (beta + gamma <= 1)
        depth = td[None, :, 0] + beta * (td[:, 1] - td[:, 0]) + gamma * (td[:, 2] - td[:, 0])
        depth = jnp.where(inside, depth, -jnp.inf)
        best = jnp.argmax(depth, axis=1)
        # A face hit at a grazing angle blocks the ray but is not counted as seen: bottoms and
        # slivers seen edge-on would otherwise enter the outer surface by numerical accident.
        normal = jnp.cross(triangles[:, 1] - triangles[:, 0], triangles[:, 2] - triangles[:, 0])
        cos = jnp.abs(normal @ direction) / (jnp.linalg.norm(normal, axis=-1) + 1e-12)
        seen = jnp.isfinite(jnp.max(depth, axis=1)) & (cos[best] > MIN_COS)
        return jnp.where(seen, best, -1)

    return jax.lax.map(one, directions)


def _grid(resolution: int) -> np.ndarray:
    g = (np.arange(resolution) + 0.5) / resolution
    u, v = np.meshgrid(g, g, indexing="ij")
    return np.stack([u.ravel(), v.ravel()], axis=1)


def outer_faces(
    mesh: trimesh.Trimesh, directions: np.ndarray = OUTER_DIRECTIONS, resolution: int = 32
) -> np.ndarray:
    """(F,) bool: faces of ``mesh`` hit first by at least one ray (see module docstring).

    ``resolution`` rays per side of the square grid per direction (32: 6-15 cm spacing on a car).
    """
    faces = np.asarray(mesh.faces)
    n = len(faces)
    padded = int(np.ceil(n / FACE_PAD) * FACE_PAD)
    tri = np.zeros((padded, 3, 3), np.float32)
    tri[:n] = np.asarray(mesh.vertices)[faces]
    hits = np.asarray(
        _first_hits(
            jnp.asarray(tri), jnp.asarray(directions, jnp.float32), jnp.asarray(_grid(resolution))
        )
    )
    mask = np.zeros(n, dtype=bool)
    hit = hits[hits >= 0]
    mask[hit[hit < n]] = True
    return mask


def outer_submesh(mesh: trimesh.Trimesh, mask: np.ndarray | None = None) -> trimesh.Trimesh:
    """The mesh restricted to its outer faces."""
    mask = outer_faces(mesh) if mask is None else mask
    return trimesh.Trimesh(mesh.vertices, np.asarray(mesh.faces)[mask], process=False)


def sample_outer(
    mesh: trimesh.Trimesh,
    count: int,
    seed: int = 0,
    mask: np.ndarray | None = None,
    return_faces: bool = False,
):
    """(count, 3) area-uniform samples of the outer surface (and their face indices)."""
    mask = outer_faces(mesh) if mask is None else mask
    weights = np.asarray(mesh.area_faces) * mask
    if weights.sum() <= 0:
        raise ValueError("mesh has no outer faces")
    points, faces = trimesh.sample.sample_surface(mesh, count, face_weight=weights, seed=seed)
    return (np.asarray(points), np.asarray(faces)) if return_faces else np.asarray(points)
