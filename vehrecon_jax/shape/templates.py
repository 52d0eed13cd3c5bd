"""Procedural template vehicles: keypoint sets for the seven types of the paper.

A template is the topology of :mod:`vehrecon_jax.shape.topology` placed by a few interpretable
parameters: overall length/width/height, ground clearance, wheel radius and overhangs, and a
per-type *side profile* (for each station its position as a fraction of the length from the
front, and the heights of the belt and top ring points as fractions of the height).

The set of templates (:func:`template_exemplars`) is the embedded default exemplar set (the ASM
shipped without any CAD data) and the start of CAD registration. Its dimension statistics follow
the paper's tables "Statistical properties for the vehicle extents" (overall mean/std/min/max)
and "Standard deviations of the vehicle dimensions differentiated by the individual vehicle
types" (per-type std). The paper does not print per-type means; ours (``TYPE_MEAN_DIMENSIONS``)
are typical values chosen so that the mixture's overall mean matches the paper's
(``data_cards/template_vehicles.md`` lists the measured statistics).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from vehrecon_jax.shape import topology as topo

TYPE_NAMES = ("compact", "sedan", "SUV", "estate", "sports", "truck", "van")

#: Paper, Table "Statistical properties ...": (mean, std, max, min) in m.
PAPER_OVERALL = {
    "length": (4.35, 0.40, 5.70, 3.55),
    "width": (1.80, 0.10, 2.34, 1.65),
    "height": (1.49, 0.20, 2.12, 1.11),
}
#: Paper, Table "Standard deviations ... by vehicle type": (length, width, height) std in m.
PAPER_TYPE_STD = {
    "compact": (0.21, 0.05, 0.10),
    "estate": (0.24, 0.07, 0.06),
    "sedan": (0.19, 0.04, 0.05),
    "SUV": (0.39, 0.07, 0.14),
    "van": (0.82, 0.28, 0.28),
    "sports": (0.22, 0.04, 0.13),
    "truck": (0.26, 0.19, 0.12),
}
#: Our per-type means (length, width, height) in m (not in the paper; see module docstring).
TYPE_MEAN_DIMENSIONS = {
    "compact": (3.85, 1.70, 1.45),
    "sedan": (4.55, 1.80, 1.42),
    "SUV": (4.45, 1.85, 1.68),
    "estate": (4.55, 1.80, 1.47),
    "sports": (4.25, 1.83, 1.22),
    "truck": (5.15, 1.88, 1.78),
    "van": (4.60, 1.86, 1.75),
}
#: Exemplars per type in the default set (36 in all, as the paper's CAD set).
TYPE_COUNTS = {"compact": 8, "sedan": 7, "SUV": 6, "estate": 5, "sports": 4, "truck": 2, "van": 4}


@dataclasses.dataclass(frozen=True)
class SideProfile:
    """Per-station shape of one vehicle type (12 values each, front to back).

    x: station position as a fraction of the length from the front (0 = nose, 1 = tail).
    belt, top: heights of the belt and top (side) ring points as fractions of the height;
      the centre of the top is ``top + crown`` (roof and hood camber), capped at 1.
    clearance: sill height in m; low: bumper-line height as a fraction of the height.
    front_overhang, rear_overhang: wheel-centre distance from the nose / tail, fraction of length.
    wheel_radius: m. greenhouse: roof-rail half-width as a fraction of the half-width.
    """

    x: tuple[float, ...]
    belt: tuple[float, ...]
    top: tuple[float, ...]
    clearance: float
    low: float
    front_overhang: float
    rear_overhang: float
    wheel_radius: float
    greenhouse: float = 0.78
    crown: float = 0.025


PROFILES = {
    "sedan": SideProfile(
        x=(0, 0.02, 0.07, 0.17, 0.30, 0.44, 0.57, 0.70, 0.84, 0.95, 0.985, 1),
        belt=(0.47, 0.52, 0.55, 0.58, 0.62, 0.64, 0.65, 0.66, 0.67, 0.66, 0.62, 0.58),
        top=(0.50, 0.54, 0.57, 0.61, 0.65, 0.97, 0.98, 0.96, 0.70, 0.69, 0.64, 0.60),
        clearance=0.16,
        low=0.30,
        front_overhang=0.20,
        rear_overhang=0.23,
        wheel_radius=0.31,
    ),
    "compact": SideProfile(
        x=(0, 0.02, 0.08, 0.16, 0.27, 0.43, 0.60, 0.86, 0.95, 0.98, 0.99, 1),
        belt=(0.45, 0.50, 0.53, 0.56, 0.60, 0.62, 0.63, 0.64, 0.66, 0.64, 0.60, 0.56),
        top=(0.48, 0.52, 0.55, 0.58, 0.62, 0.97, 0.99, 0.95, 0.78, 0.70, 0.62, 0.58),
        clearance=0.15,
        low=0.30,
        front_overhang=0.19,
        rear_overhang=0.16,
        wheel_radius=0.29,
    ),
    "estate": SideProfile(
        x=(0, 0.02, 0.07, 0.17, 0.30, 0.44, 0.62, 0.90, 0.96, 0.98, 0.99, 1),
        belt=(0.47, 0.52, 0.55, 0.58, 0.62, 0.64, 0.65, 0.66, 0.67, 0.66, 0.62, 0.58),
        top=(0.50, 0.54, 0.57, 0.61, 0.65, 0.97, 0.99, 0.95, 0.74, 0.70, 0.64, 0.60),
        clearance=0.16,
        low=0.30,
        front_overhang=0.20,
        rear_overhang=0.22,
        wheel_radius=0.31,
    ),
    "SUV": SideProfile(
        x=(0, 0.02, 0.07, 0.16, 0.27, 0.40, 0.60, 0.90, 0.96, 0.98, 0.99, 1),
        belt=(0.55, 0.60, 0.63, 0.65, 0.67, 0.68, 0.69, 0.70, 0.71, 0.70, 0.66, 0.62),
        top=(0.58, 0.62, 0.66, 0.68, 0.71, 0.98, 0.99, 0.97, 0.78, 0.74, 0.68, 0.64),
        clearance=0.22,
        low=0.35,
        front_overhang=0.19,
        rear_overhang=0.20,
        wheel_radius=0.36,
        greenhouse=0.80,
    ),
    "sports": SideProfile(
        x=(0, 0.02, 0.08, 0.20, 0.36, 0.52, 0.64, 0.76, 0.88, 0.96, 0.985, 1),
        belt=(0.37, 0.43, 0.47, 0.51, 0.56, 0.60, 0.62, 0.64, 0.68, 0.68, 0.62, 0.56),
        top=(0.40, 0.46, 0.50, 0.54, 0.60, 0.95, 0.97, 0.92, 0.74, 0.72, 0.66, 0.60),
        clearance=0.12,
        low=0.28,
        front_overhang=0.20,
        rear_overhang=0.20,
        wheel_radius=0.32,
        greenhouse=0.72,
    ),
    "truck": SideProfile(  # pickup: cab, then a load bed closed at rail height
        x=(0, 0.02, 0.07, 0.16, 0.27, 0.36, 0.45, 0.55, 0.58, 0.98, 0.99, 1),
        belt=(0.52, 0.56, 0.58, 0.59, 0.60, 0.60, 0.60, 0.60, 0.59, 0.59, 0.56, 0.52),
        top=(0.55, 0.58, 0.60, 0.62, 0.64, 0.97, 0.99, 0.98, 0.62, 0.62, 0.58, 0.55),
        clearance=0.25,
        low=0.36,
        front_overhang=0.17,
        rear_overhang=0.22,
        wheel_radius=0.38,
        greenhouse=0.82,
        crown=0.01,
    ),
    "van": SideProfile(
        x=(0, 0.02, 0.05, 0.10, 0.16, 0.26, 0.55, 0.94, 0.97, 0.985, 0.993, 1),
        belt=(0.42, 0.45, 0.48, 0.50, 0.52, 0.54, 0.55, 0.56, 0.57, 0.56, 0.50, 0.44),
        top=(0.45, 0.48, 0.52, 0.56, 0.60, 0.96, 0.99, 0.97, 0.62, 0.58, 0.50, 0.46),
        clearance=0.17,
        low=0.30,
        front_overhang=0.15,
        rear_overhang=0.18,
        wheel_radius=0.32,
        greenhouse=0.86,
        crown=0.015,
    ),
}

#: Half-width fractions of the ring points (sill, low, belt) and the narrowing of the nose/tail.
_SILL_Y, _LOW_Y, _BELT_Y, _HOOD_Y, _FACE_Y, _LIGHT_Y = 0.95, 1.0, 0.99, 0.88, 0.72, 0.9
_HOOD_STATIONS = {"front_face", "front_bumper", "hood_front", "hood_mid", "cowl"}
_TAIL_STATIONS = {"deck", "rear_top", "rear_bumper", "rear_face"}


def template_keypoints(
    length: float,
    width: float,
    height: float,
    profile: SideProfile | str,
) -> np.ndarray:
    """(K, 3) keypoints in V of a vehicle with the given overall dimensions and side profile.

    The bounding box of the result spans x in [-length/2, length/2], y in [-width/2, width/2],
    z in [0, height] up to the rounding of the ring (low points define the width, the roof
    centre of the highest station the height; the wheel contact patches sit at z = 0).
    """
    p = PROFILES[profile] if isinstance(profile, str) else profile
    half_l, half_w = 0.5 * length, 0.5 * width
    points = np.zeros((topo.N_KEYPOINTS, 3))
    for i, station in enumerate(topo.STATIONS):
        x = half_l - p.x[i] * length
        # Nose and tail rings are planar (x constant) so that their cap fans are flat.
        face = station in ("front_face", "rear_face")
        top_y = p.greenhouse if station not in _HOOD_STATIONS | _TAIL_STATIONS else _HOOD_Y
        for j, (point, side) in enumerate(topo.RING):
            sign = {"left": 1.0, "right": -1.0, "centre": 0.0}[side]
            if point == "bottom":
                y, z = 0.0, p.clearance
            elif point == "sill":
                y, z = _SILL_Y, p.clearance
            elif point == "low":
                y, z = _LOW_Y, p.low * height
            elif point == "belt":
                y, z = _BELT_Y, p.belt[i] * height
            else:  # top
                y = top_y if side != "centre" else 0.0
                crown = p.crown if side == "centre" else 0.0
                z = min(p.top[i] + crown, 1.0) * height
            if face:
                y *= _FACE_Y
            if point == "belt" and station in ("front_bumper", "rear_bumper"):
                y = _LIGHT_Y  # the outer light corner is inset from the body corner
            points[i * topo.RING_SIZE + j] = (x, sign * y * half_w, z)
    body = slice(0, topo.N_STATIONS * topo.RING_SIZE)
    points[body, 2] *= height / points[body, 2].max()  # the roof's crown reaches the height
    # Hub keypoint on the wheel's outer face: 1 cm outside the body side at hub height (the
    # side runs from the sill to the bumper line), so that the body occludes the far wheels.
    rise = np.clip((p.wheel_radius - p.clearance) / max(p.low * height - p.clearance, 1e-3), 0, 1)
    wheel_y = (_SILL_Y + (_LOW_Y - _SILL_Y) * rise) * half_w + 0.01
    front_x = half_l - p.front_overhang * length
    back_x = -half_l + p.rear_overhang * length
    for name, x, y in (
        ("wheel.front.left", front_x, wheel_y),
        ("wheel.front.right", front_x, -wheel_y),
        ("wheel.back.left", back_x, wheel_y),
        ("wheel.back.right", back_x, -wheel_y),
    ):
        points[topo.keypoint_index(name)] = (x, y, p.wheel_radius)
    return points


def jitter_profile(profile: SideProfile, rng: np.random.Generator, scale: float) -> SideProfile:
    """A style variant: station positions and heights perturbed (std ``scale``), order kept."""
    x = np.asarray(profile.x, dtype=float)
    inner = x[1:-1] + rng.normal(0, scale, len(x) - 2)
    inner = np.clip(inner, 0.01, 0.995)
    inner = np.maximum.accumulate(np.maximum(inner, 0.01))
    gaps = np.maximum(np.diff(np.concatenate([[0.0], inner])), 0.004)
    inner = np.cumsum(gaps)
    inner = np.minimum(inner, 0.996 - 0.004 * np.arange(len(inner))[::-1])
    top = np.clip(np.asarray(profile.top) + rng.normal(0, scale, len(x)), 0.3, 0.985)
    belt = np.minimum(np.asarray(profile.belt) + rng.normal(0, scale * 0.7, len(x)), top - 0.02)
    return dataclasses.replace(
        profile,
        x=(0.0, *map(float, inner), 1.0),
        top=tuple(map(float, top)),
        belt=tuple(map(float, belt)),
        front_overhang=float(profile.front_overhang + rng.normal(0, scale)),
        rear_overhang=float(profile.rear_overhang + rng.normal(0, scale)),
    )


def template_exemplars(seed: int = 0) -> tuple[np.ndarray, list[str]]:
    """The default exemplar set: (N, K, 3) keypoints and their N type names (N = 36).

    Dimensions per type are drawn from normals with the paper's per-type standard deviations
    around ``TYPE_MEAN_DIMENSIONS``, clipped to the paper's overall min/max; the side profile of
    each type is jittered slightly (std 0.015 of the length/height) to give style variation.
    Deterministic for a given seed.
    """
    rng = np.random.default_rng(seed)
    exemplars, labels = [], []
    limits = [PAPER_OVERALL[k] for k in ("length", "width", "height")]
    for type_name in TYPE_NAMES:
        mean = np.asarray(TYPE_MEAN_DIMENSIONS[type_name])
        std = np.asarray(PAPER_TYPE_STD[type_name])
        for _ in range(TYPE_COUNTS[type_name]):
            dims = mean + std * rng.standard_normal(3)
            dims = np.array(
                [np.clip(d, lim[3], lim[2]) for d, lim in zip(dims, limits, strict=True)]
            )
            profile = jitter_profile(PROFILES[type_name], rng, 0.015)
            exemplars.append(template_keypoints(*dims, profile))
            labels.append(type_name)
    return np.stack(exemplars), labels


def keypoint_dimensions(points: np.ndarray) -> np.ndarray:
    """(..., 3) length, width, height of keypoint sets (extent of the mesh keypoints; z from 0)."""
    body = np.asarray(points)[..., : topo.N_STATIONS * topo.RING_SIZE, :]
    extent = body.max(axis=-2) - body.min(axis=-2)
    return np.stack([extent[..., 0], extent[..., 1], body[..., 2].max(axis=-1)], axis=-1)


def _ring_constants():
    """Per (station, ring point): y fraction of the half-width (NaN where the greenhouse
    parameter applies), side sign, and the kind of z (0 sill/bottom, 1 low, 2 belt, 3 top side,
    4 top centre)."""
    y = np.zeros((topo.N_STATIONS, topo.RING_SIZE))
    kind = np.zeros(topo.RING_SIZE, dtype=np.int32)
    sign = np.zeros(topo.RING_SIZE)
    for j, (point, side) in enumerate(topo.RING):
        sign[j] = {"left": 1.0, "right": -1.0, "centre": 0.0}[side]
        kind[j] = {"bottom": 0, "sill": 0, "low": 1, "belt": 2}.get(
            point, 3 if side != "centre" else 4
        )
    for i, station in enumerate(topo.STATIONS):
        face = station in ("front_face", "rear_face")
        hood = station in _HOOD_STATIONS | _TAIL_STATIONS
        for j, (point, side) in enumerate(topo.RING):
            value = {"bottom": 0.0, "sill": _SILL_Y, "low": _LOW_Y, "belt": _BELT_Y}.get(point)
            if value is None:  # top
                value = 0.0 if side == "centre" else (_HOOD_Y if hood else np.nan)
            if face:
                value *= _FACE_Y
            if point == "belt" and station in ("front_bumper", "rear_bumper"):
                value = _LIGHT_Y
            y[i, j] = value
    return y, sign, kind


_RING_Y, _RING_SIGN, _RING_KIND = _ring_constants()


def body_keypoints_jax(length, width, height, x, belt, top, clearance, low, greenhouse, crown):
    """JAX twin of :func:`template_keypoints` for the body keypoints (first 12 x 10 of K):
    differentiable in every parameter (x: 12 station fractions from the front; belt, top: 12
    height fractions; clearance in m; low, greenhouse, crown fractions)."""
    import jax.numpy as jnp

    ring_y = jnp.where(jnp.isnan(_RING_Y), greenhouse, jnp.nan_to_num(_RING_Y))
    xs = jnp.broadcast_to((0.5 - x)[:, None] * length, ring_y.shape)
    ys = ring_y * _RING_SIGN[None, :] * 0.5 * width
    z_kinds = jnp.stack(
        [
            jnp.broadcast_to(clearance, belt.shape),
            jnp.broadcast_to(low * height, belt.shape),
            belt * height,
            top * height,
            jnp.minimum(top + crown, 1.0) * height,
        ],
        axis=1,
    )  # (12, 5)
    zs = z_kinds[:, _RING_KIND]
    zs = zs * height / jnp.max(zs)
    return jnp.stack([xs, ys, zs], axis=-1).reshape(-1, 3)
