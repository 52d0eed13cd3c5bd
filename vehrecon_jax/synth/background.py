"""Street background meshes in G: road with markings, kerbs, sidewalks, building fronts, windows,
hedges and trees, and a far backdrop.

Everything is built from quads (two triangles) in road coordinates and mapped into G by
:meth:`~vehrecon_jax.synth.layout.Street.to_ground`. The road is cut into segments along ``s``
that grow with distance, so that no triangle reaches behind the camera (the rasteriser drops
triangles closer than its near plane rather than clipping them). Textures are solid textures in
G, so a surface keeps its pattern between the two views. Marking and window decals lie 2-5 mm in
front of their surfaces (far below the depth resolution that matters for stereo).
"""

from __future__ import annotations

import numpy as np

from vehrecon_jax.render.scene import Material, Mesh
from vehrecon_jax.synth.layout import Street

#: Road segment boundaries along s (metres).
S_BREAKS = np.array([0.5, 1.5, 3, 5, 7.5, 10, 13, 17, 22, 28, 35, 44, 55, 70, 90, 115, 150.0])
BACKDROP_S = 150.0

FACADE_COLOURS = (
    (0.62, 0.55, 0.45),
    (0.70, 0.68, 0.62),
    (0.45, 0.42, 0.40),
    (0.55, 0.30, 0.22),
    (0.75, 0.66, 0.45),
    (0.50, 0.52, 0.55),
    (0.66, 0.60, 0.55),
)


class MeshBuilder:
    """Collects meshes and materials of one frame."""

    def __init__(self, street: Street):
        self.street = street
        self.meshes: list[Mesh] = []
        self.materials: list[Material] = []

    def material(self, material: Material) -> int:
        self.materials.append(material)
        return len(self.materials) - 1

    def quads(self, corners_srz: np.ndarray, material: int) -> None:
        """Adds quads given as (Q, 4, 3) corners in road coordinates (s, r, z)."""
        corners_srz = np.asarray(corners_srz, dtype=np.float64).reshape(-1, 4, 3)
        xy = self.street.to_ground(corners_srz[..., 0], corners_srz[..., 1])
        vertices = np.concatenate([xy, corners_srz[..., 2:3]], axis=-1).reshape(-1, 3)
        base = 4 * np.arange(len(corners_srz))[:, None]
        faces = np.concatenate([base + [0, 1, 2], base + [0, 2, 3]], axis=0)
        self.meshes.append(Mesh(vertices, faces, np.full(len(faces), material, np.int32)))

    def add_mesh(self, vertices_g: np.ndarray, faces: np.ndarray, material: int) -> None:
        self.meshes.append(Mesh(vertices_g, faces, np.full(len(faces), material, np.int32)))


def _strip(s_breaks, r0, r1, z=0.0):
    """Horizontal quads covering [s_i, s_i+1] x [r0, r1] at height z."""
    s0, s1 = s_breaks[:-1], s_breaks[1:]
    zeros = np.full_like(s0, z)
    return np.stack(
        [
            np.stack([s0, np.full_like(s0, r0), zeros], -1),
            np.stack([s1, np.full_like(s0, r0), zeros], -1),
            np.stack([s1, np.full_like(s0, r1), zeros], -1),
            np.stack([s0, np.full_like(s0, r1), zeros], -1),
        ],
        axis=1,
    )


def _split(s0: float, s1: float) -> tuple[np.ndarray, np.ndarray]:
    """[s0, s1] cut at the road's segment boundaries (so long walls stay in front of the camera)."""
    inner = S_BREAKS[(S_BREAKS > s0) & (S_BREAKS < s1)]
    edges = np.concatenate([[s0], inner, [s1]])
    return edges[:-1], edges[1:]


def _wall(s0, s1, r, z0, z1):
    """Vertical quads (arrays s0, s1 of equal length) at lateral position r."""
    s0, s1 = np.atleast_1d(s0), np.atleast_1d(s1)
    z0, z1 = np.broadcast_to(z0, s0.shape), np.broadcast_to(z1, s0.shape)
    rr = np.full_like(s0, r)
    return np.stack(
        [
            np.stack([s0, rr, z0], -1),
            np.stack([s1, rr, z0], -1),
            np.stack([s1, rr, z1], -1),
            np.stack([s0, rr, z1], -1),
        ],
        axis=1,
    )


def _box(builder: MeshBuilder, s, r, z0, size_s, size_r, height, material):
    """An axis-aligned (road-aligned) box standing at (s, r) on height z0."""
    import trimesh

    box = trimesh.creation.box(extents=(size_s, size_r, height))
    v = np.asarray(box.vertices) + [s, r, z0 + height / 2]
    xy = builder.street.to_ground(v[:, 0], v[:, 1])
    builder.add_mesh(np.concatenate([xy, v[:, 2:3]], -1), np.asarray(box.faces), material)


def _tree(builder: MeshBuilder, rng, s, r, z0, trunk_mat, leaf_mat):
    import trimesh

    trunk_h = rng.uniform(2.0, 3.0)
    _box(builder, s, r, z0, 0.25, 0.25, trunk_h, trunk_mat)
    radius = rng.uniform(1.2, 2.4)
    crown = trimesh.creation.icosphere(subdivisions=2, radius=radius)
    v = np.asarray(crown.vertices) * [1.0, 1.0, rng.uniform(0.8, 1.2)]
    v = v * (1.0 + 0.12 * rng.standard_normal((len(v), 1)))
    v = v + [s, r, z0 + trunk_h + radius * 0.8]
    xy = builder.street.to_ground(v[:, 0], v[:, 1])
    builder.add_mesh(np.concatenate([xy, v[:, 2:3]], -1), np.asarray(crown.faces), leaf_mat)


def _roadside(builder: MeshBuilder, rng, side: int, kerb_r, sidewalk, setback, kerb_h, mats):
    """One side of the street. ``side`` = -1 right, +1 left; r grows away from the road by side."""
    outer_walk = kerb_r + side * sidewalk
    outer_setback = outer_walk + side * setback
    builder.quads(_wall(S_BREAKS[:-1], S_BREAKS[1:], kerb_r, 0.0, kerb_h), mats["kerb"])
    lo, hi = sorted((kerb_r, outer_walk))
    builder.quads(_strip(S_BREAKS, lo, hi, kerb_h), mats["sidewalk"])
    if setback > 0:
        lo, hi = sorted((outer_walk, outer_setback))
        builder.quads(_strip(S_BREAKS, lo, hi, kerb_h), mats["grass"])
    # building fronts (or hedges) in blocks along s
    s = rng.uniform(-5.0, 3.0)
    while s < BACKDROP_S - 5:
        width = rng.uniform(8.0, 25.0)
        s0, s1 = max(s, 2.0), min(s + width, BACKDROP_S)
        if s1 <= s0:
            s += width
            continue
        if rng.random() < 0.75:
            height = rng.uniform(5.0, 16.0)
            colour = FACADE_COLOURS[int(rng.integers(len(FACADE_COLOURS)))]
            jitter = tuple(float(np.clip(c * rng.uniform(0.85, 1.15), 0, 1)) for c in colour)
            facade = builder.material(Material(jitter, 0.25, 0.03))
            builder.quads(_wall(*_split(s0, s1), outer_setback, kerb_h, kerb_h + height), facade)
            # windows: a grid of dark decals 5 mm in front of the facade
            win_r = outer_setback - side * 0.005
            cols = np.arange(s0 + 1.0, s1 - 1.5, rng.uniform(2.5, 3.5))
            floors = np.arange(kerb_h + 1.0, kerb_h + height - 1.6, 3.0)
            if cols.size and floors.size:
                cs, fz = np.meshgrid(cols, floors)
                ww, wh = rng.uniform(1.0, 1.5), rng.uniform(1.2, 1.6)
                builder.quads(
                    _wall(cs.ravel(), cs.ravel() + ww, win_r, fz.ravel(), fz.ravel() + wh),
                    mats["window"],
                )
        else:
            _box(
                builder,
                (s0 + s1) / 2,
                outer_setback + side * 0.5,
                kerb_h,
                s1 - s0,
                1.0,
                rng.uniform(0.8, 2.0),
                mats["hedge"],
            )
            builder.quads(
                _wall(*_split(s0, s1), outer_setback + side * 6.0, kerb_h, kerb_h + 12.0),
                mats["foliage"],
            )
        s += width + (rng.uniform(1.0, 6.0) if rng.random() < 0.4 else 0.0)
    for _ in range(int(rng.integers(0, 5))):
        _tree(
            builder,
            rng,
            rng.uniform(3.0, 60.0),
            kerb_r + side * rng.uniform(0.6, 1.2),
            kerb_h,
            mats["trunk"],
            mats["foliage"],
        )
    for _ in range(int(rng.integers(0, 3))):  # poles
        _box(
            builder,
            rng.uniform(3.0, 60.0),
            kerb_r + side * 0.4,
            kerb_h,
            0.12,
            0.12,
            rng.uniform(3.0, 6.0),
            mats["pole"],
        )


def build_background(builder: MeshBuilder, rng: np.random.Generator) -> None:
    """Adds the road, markings, both roadsides and the backdrop to ``builder``."""
    st = builder.street
    tone = rng.uniform(0.8, 1.2)
    mats = {
        "asphalt": builder.material(Material((0.20 * tone, 0.20 * tone, 0.21 * tone), 0.35, 0.015)),
        "marking": builder.material(Material((0.80, 0.80, 0.78), 0.15, 0.02)),
        "kerb": builder.material(Material((0.55, 0.55, 0.53), 0.3, 0.02)),
        "sidewalk": builder.material(
            Material((0.42 * tone, 0.38 * tone, 0.36 * tone), 0.35, 0.025)
        ),
        "grass": builder.material(Material((0.20, 0.30, 0.12), 0.5, 0.03)),
        "hedge": builder.material(Material((0.12, 0.22, 0.08), 0.6, 0.04)),
        "foliage": builder.material(Material((0.14, 0.24, 0.10), 0.7, 0.05)),
        "trunk": builder.material(Material((0.22, 0.16, 0.10), 0.4, 0.02)),
        "pole": builder.material(Material((0.45, 0.47, 0.48), 0.1, 0.02)),
        "window": builder.material(Material((0.08, 0.09, 0.11), 0.2, 0.05, 0.3, 40.0, 0.5)),
    }
    builder.quads(_strip(S_BREAKS, st.kerb_right, st.kerb_left), mats["asphalt"])
    lane = st.lane_width
    # dashed centre line (3 m dash, 6 m gap), solid edge lines where there is parking
    phase = rng.uniform(0.0, 9.0)
    starts = np.arange(phase - 9.0, BACKDROP_S - 3.0, 9.0)
    starts = starts[starts > 0.5]
    centre = np.stack(
        [_strip(np.array([a, a + 3.0]), lane / 2 - 0.06, lane / 2 + 0.06, 0.002)[0] for a in starts]
    )
    builder.quads(centre, mats["marking"])
    for r in (-lane / 2, 1.5 * lane):
        if rng.random() < 0.6:
            builder.quads(_strip(S_BREAKS, r - 0.06, r + 0.06, 0.002), mats["marking"])
    _roadside(
        builder, rng, -1, st.kerb_right, st.sidewalk_right, st.setback_right, st.kerb_height, mats
    )
    _roadside(
        builder, rng, +1, st.kerb_left, st.sidewalk_left, st.setback_left, st.kerb_height, mats
    )
    # far backdrop across the street
    backdrop = builder.material(Material((0.35, 0.40, 0.33), 0.5, 0.1))
    corners = np.array(
        [
            [
                [BACKDROP_S, 60.0, 0.0],
                [BACKDROP_S, -60.0, 0.0],
                [BACKDROP_S, -60.0, 25.0],
                [BACKDROP_S, 60.0, 25.0],
            ]
        ]
    )
    builder.quads(corners, backdrop)
