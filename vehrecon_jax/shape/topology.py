"""The fixed topology of the vehicle ASM (paper, "Geometrical representation").

Defined once and shared by every deformed model:

- **Keypoints** ``K``: a lofted body of ``len(STATIONS)`` cross-sections ("stations", front to
  back) with ``len(RING)`` points each, plus four wheel-hub keypoints that lie on no face (the
  paper keeps wheel centres out of the triangulation). 12 x 10 + 4 = 124 keypoints.
  Names are ``"<station>.<point>.<side>"`` (side ``left``/``right``/``centre``) and
  ``"wheel.<front|back>.<left|right>"``.
- **Mesh** ``M_Delta``: quads between consecutive stations split into two triangles, the front
  and rear stations closed by fans. The split diagonal mirrors between the left and the right
  half so that the triangulation itself is left/right symmetric.
- **Wireframe** ``M_W``: mesh edges tagged *crease* (outline: sills, roof rails/shoulders, front
  and rear faces, body corners) or *semantic* (windscreen, rear window, window line, B-pillar,
  lights). Their front/back/left/right membership depends on geometry and is computed from the
  adjacent faces' normals of a given shape (:func:`edge_sides`); an edge may get two sides.
- **Appearance keypoints** ``K_A``: 36 keypoints of distinctive appearance, in the spirit of
  Zia et al.'s set (wheel centres, windscreen and rear-window corners, head and tail lights,
  bumper corners, B-pillars, hood and trunk corners).
- **Symmetry**: :data:`MIRROR` maps every keypoint to its mirror image under ``y -> -y``.

The vehicle frame V is x forward, y left, z up, origin at the bottom centre.
"""

from __future__ import annotations

import numpy as np

#: Cross-sections of the lofted body, front to back.
STATIONS = (
    "front_face",  # narrow nose ring: grille, inner headlight corners, hood front edge
    "front_bumper",  # full-width front corners, outer headlight corners
    "hood_front",
    "hood_mid",
    "cowl",  # windscreen base
    "roof_front",  # windscreen top
    "roof_mid",  # B-pillar
    "roof_back",  # rear-window top
    "deck",  # rear-window base (trunk lid / tailgate start)
    "rear_top",  # rear edge of the trunk / top of the tail
    "rear_bumper",  # full-width rear corners, outer tail-light corners
    "rear_face",  # narrow tail ring
)

#: Points of one ring, in order around the section (bottom centre, up the left side, over the
#: top, down the right side). ``sill`` = lower body edge, ``low`` = bumper / body line,
#: ``belt`` = shoulder / window line / light height, ``top`` = roof rail or hood/trunk edge.
RING = (
    ("bottom", "centre"),
    ("sill", "left"),
    ("low", "left"),
    ("belt", "left"),
    ("top", "left"),
    ("top", "centre"),
    ("top", "right"),
    ("belt", "right"),
    ("low", "right"),
    ("sill", "right"),
)
RING_SIZE = len(RING)
N_STATIONS = len(STATIONS)
WHEELS = ("wheel.front.left", "wheel.front.right", "wheel.back.left", "wheel.back.right")

KEYPOINT_NAMES: tuple[str, ...] = (
    tuple(f"{station}.{point}.{side}" for station in STATIONS for point, side in RING) + WHEELS
)
N_KEYPOINTS = len(KEYPOINT_NAMES)
_INDEX = {name: i for i, name in enumerate(KEYPOINT_NAMES)}


def keypoint_index(name: str) -> int:
    """Index of a keypoint by name (KeyError for an unknown name)."""
    return _INDEX[name]


def ring_index(station: str, point: str, side: str) -> int:
    return _INDEX[f"{station}.{point}.{side}"]


def _mirror_name(name: str) -> str:
    if name.endswith(".left"):
        return name[: -len("left")] + "right"
    if name.endswith(".right"):
        return name[: -len("right")] + "left"
    return name


#: (K,) index of each keypoint's mirror image under y -> -y.
MIRROR = np.array([_INDEX[_mirror_name(n)] for n in KEYPOINT_NAMES], dtype=np.int32)


def _build_faces() -> np.ndarray:
    faces = []
    half = RING_SIZE // 2
    for i in range(N_STATIONS - 1):
        for j in range(RING_SIZE):
            k = (j + 1) % RING_SIZE
            a, b = i * RING_SIZE + j, i * RING_SIZE + k
            c, d = (i + 1) * RING_SIZE + k, (i + 1) * RING_SIZE + j
            if j < half:  # left half: diagonal a-c
                faces += [(a, c, b), (a, d, c)]
            else:  # right half: the mirrored diagonal b-d
                faces += [(a, d, b), (b, d, c)]
    # Caps: fans from the bottom centre (ring point 0); mirror-symmetric by construction.
    front = 0
    back = (N_STATIONS - 1) * RING_SIZE
    for j in range(1, RING_SIZE - 1):
        faces.append((front, front + j, front + j + 1))
        faces.append((back, back + j + 1, back + j))
    return np.asarray(faces, dtype=np.int32)


#: (F, 3) triangles; winding gives outward normals for a body with x forward, y left, z up.
FACES = _build_faces()


def _ring_edge(station: str, p: tuple[str, str], q: tuple[str, str]) -> tuple[str, str]:
    return (f"{station}.{p[0]}.{p[1]}", f"{station}.{q[0]}.{q[1]}")


def _longitudinal(point: str, side: str, first: str, last: str) -> list[tuple[str, str]]:
    i0, i1 = STATIONS.index(first), STATIONS.index(last)
    return [
        (f"{STATIONS[i]}.{point}.{side}", f"{STATIONS[i + 1]}.{point}.{side}")
        for i in range(i0, i1)
    ]


def _build_wireframe() -> tuple[np.ndarray, np.ndarray, tuple[str, ...]]:
    crease: list[tuple[str, str]] = []
    semantic: list[tuple[str, str]] = []
    for side in ("left", "right"):
        crease += _longitudinal("sill", side, "front_bumper", "rear_bumper")
        crease += _longitudinal("top", side, "front_bumper", "rear_bumper")  # shoulder + roof rail
        crease += _longitudinal("belt", side, "front_bumper", "cowl")
        crease += _longitudinal("belt", side, "deck", "rear_bumper")
        semantic += _longitudinal("belt", side, "cowl", "deck")  # window line
        for station in ("front_bumper", "rear_bumper"):  # vertical body corners
            crease += [
                _ring_edge(station, ("sill", side), ("low", side)),
                _ring_edge(station, ("low", side), ("belt", side)),
                _ring_edge(station, ("belt", side), ("top", side)),
            ]
        semantic.append(_ring_edge("roof_mid", ("belt", side), ("top", side)))  # B-pillar
        semantic.append((f"front_bumper.belt.{side}", f"front_face.belt.{side}"))  # headlight
        semantic.append((f"rear_bumper.belt.{side}", f"rear_face.belt.{side}"))  # tail light
        semantic.append((f"front_bumper.low.{side}", f"front_face.low.{side}"))  # bumper line
        semantic.append((f"rear_bumper.low.{side}", f"rear_face.low.{side}"))
        for station in ("cowl", "roof_front", "roof_back", "deck"):  # glass top/bottom edges
            semantic.append(_ring_edge(station, ("top", side), ("top", "centre")))
    for station in ("front_face", "rear_face"):  # closed outline of the nose and the tail
        for j in range(RING_SIZE):
            crease.append(_ring_edge(station, RING[j], RING[(j + 1) % RING_SIZE]))
    pairs = crease + semantic
    names = tuple(f"{a}--{b}" for a, b in pairs)
    edges = np.array([(_INDEX[a], _INDEX[b]) for a, b in pairs], dtype=np.int32)
    is_semantic = np.array([False] * len(crease) + [True] * len(semantic))
    return edges, is_semantic, names


#: (E, 2) wireframe edges, (E,) True for semantic edges, (E,) edge names.
EDGES, EDGE_SEMANTIC, EDGE_NAMES = _build_wireframe()


#: The 36 appearance keypoints K_A (the CNN's heatmap channels, in this order).
APPEARANCE_NAMES: tuple[str, ...] = tuple(
    name
    for side in ("left", "right")
    for name in (
        f"wheel.front.{side}",
        f"wheel.back.{side}",
        f"cowl.top.{side}",  # windscreen bottom corner
        f"roof_front.top.{side}",  # windscreen top corner
        f"roof_back.top.{side}",  # rear window top corner
        f"deck.top.{side}",  # rear window bottom corner
        f"front_bumper.belt.{side}",  # headlight outer
        f"front_face.belt.{side}",  # headlight inner
        f"rear_bumper.belt.{side}",  # tail light outer
        f"rear_face.belt.{side}",  # tail light inner
        f"front_bumper.sill.{side}",  # front bumper lower corner
        f"rear_bumper.sill.{side}",  # rear bumper lower corner
        f"front_bumper.low.{side}",  # front bumper line corner
        f"rear_bumper.low.{side}",  # rear bumper line corner
        f"roof_mid.top.{side}",  # B-pillar top
        f"roof_mid.belt.{side}",  # B-pillar bottom
        f"hood_front.top.{side}",  # hood front corner
        f"rear_top.top.{side}",  # trunk rear corner
    )
)
APPEARANCE = np.array([_INDEX[n] for n in APPEARANCE_NAMES], dtype=np.int32)

#: Unit directions of the four sides in V.
SIDE_DIRECTIONS = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0]])


def face_normals(vertices: np.ndarray, faces: np.ndarray = FACES) -> np.ndarray:
    """(F, 3) unit normals ``(b - a) x (c - a)`` (outward for this topology's winding)."""
    v = np.asarray(vertices, dtype=np.float64)
    a, b, c = v[faces[:, 0]], v[faces[:, 1]], v[faces[:, 2]]
    n = np.cross(b - a, c - a)
    return n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)


def edge_sides(vertices: np.ndarray, threshold: float = 0.35) -> np.ndarray:
    """(E, 4) bool: edge in subset front/back/left/right of ``M_W``.

    An edge belongs to side ``w`` when one of its (at most two) adjacent faces has an outward
    normal whose component along ``w``'s direction exceeds ``threshold`` (cos 70 deg): so a body
    corner belongs to both sides it separates, a roof-rail edge to its side only. An edge that
    no adjacent face faces that much (hood and roof edges) gets the side its faces face most.
    """
    normals = face_normals(vertices)
    scores = normals @ SIDE_DIRECTIONS.T  # (F, 4)
    edge_faces: dict[tuple[int, int], list[int]] = {}
    for f, tri in enumerate(FACES):
        for u, w in ((tri[0], tri[1]), (tri[1], tri[2]), (tri[2], tri[0])):
            edge_faces.setdefault((min(u, w), max(u, w)), []).append(f)
    sides = np.zeros((len(EDGES), 4), dtype=bool)
    for e, (u, w) in enumerate(EDGES):
        adjacent = edge_faces[(min(u, w), max(u, w))]
        sides[e] = (scores[adjacent] > threshold).any(axis=0)
        if not sides[e].any():  # a near-horizontal edge (hood/roof): its most facing side
            sides[e, np.argmax(scores[adjacent].max(axis=0))] = True
    return sides


def mirror_points(points: np.ndarray) -> np.ndarray:
    """Mirror image of a keypoint set: ``y -> -y`` and left/right names swapped."""
    p = np.asarray(points)[..., MIRROR, :].copy()
    p[..., 1] *= -1
    return p


def symmetrize(points: np.ndarray) -> np.ndarray:
    """The closest exactly left/right-symmetric keypoint set: mean of the set and its mirror."""
    return 0.5 * (np.asarray(points) + mirror_points(points))
