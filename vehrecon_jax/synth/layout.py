"""Random street layouts and traffic-like vehicle placements, in the ground frame G.

A street is a straight road at a small angle ``psi`` to the camera's viewing direction. Road
coordinates ``(s, r)`` (s along the road, r to the left, r = 0 the centre of the ego lane) map to G
by ``p_G = R(psi) (s, r - e)``, ``e`` the camera's lateral offset in its lane. The cross-section,
right to left: sidewalk (raised by a kerb), optional parking strip, ego lane, oncoming lane,
optional parking strip, kerb, sidewalk; building fronts or vegetation behind each sidewalk.

Vehicles take one of four roles, as in traffic (right-hand driving):

- ``parked_right`` / ``parked_left``: in the parking strips, heading along the road on the right and
  against it on the left (as parked cars face on a two-way street), rows with gaps of 0.4-4 m;
- ``ahead``: in the ego lane, 8-45 m ahead, heading along the road;
- ``oncoming``: in the oncoming lane, heading against the road.

Beyond traffic, for training data only (``free_probability > 0``; the benchmark's layouts have
none): a ``free`` role puts a vehicle anywhere across the road at any heading (uniform), as at
junctions, driveways and turning traffic, so that every viewpoint occurs.

Headings get a small jitter (2-3 degrees), lateral positions 0.1-0.25 m. Placements keep ground
footprints 0.3 m apart, the vehicle centre 4-45 m from the camera, every corner at least 1 m in
front of the camera, and at least part of the footprint inside the horizontal field of view.
"""

from __future__ import annotations

import dataclasses

import numpy as np

ROLES = ("parked_right", "parked_left", "ahead", "oncoming")
ROLE_WEIGHTS = (0.4, 0.25, 0.2, 0.15)


@dataclasses.dataclass(frozen=True)
class Street:
    """Cross-section and orientation of the road (metres, radians)."""

    psi: float  # road direction in G
    lateral_offset: float  # e: camera's r coordinate
    lane_width: float
    parking_right: float  # width of the right parking strip (0: none)
    parking_left: float
    sidewalk_right: float
    sidewalk_left: float
    kerb_height: float
    setback_right: float  # sidewalk edge to building front / vegetation
    setback_left: float

    @property
    def kerb_right(self) -> float:
        return -self.lane_width / 2 - self.parking_right

    @property
    def kerb_left(self) -> float:
        return 1.5 * self.lane_width + self.parking_left

    def to_ground(self, s, r):
        """Road coordinates -> G (x, y)."""
        s, r = (
            np.asarray(s, dtype=np.float64),
            np.asarray(r, dtype=np.float64) - self.lateral_offset,
        )
        c, sn = np.cos(self.psi), np.sin(self.psi)
        return np.stack([c * s - sn * r, sn * s + c * r], axis=-1)


@dataclasses.dataclass(frozen=True)
class Placement:
    """One vehicle: its model index, role and pose (t in G, heading theta about z_G)."""

    model: int
    role: str
    translation: tuple[float, float]
    heading: float


def sample_street(rng: np.random.Generator) -> Street:
    return Street(
        psi=float(np.clip(rng.normal(0.0, np.deg2rad(2.0)), -np.deg2rad(4.0), np.deg2rad(4.0))),
        lateral_offset=float(rng.normal(0.0, 0.25)),
        lane_width=float(rng.uniform(3.0, 3.6)),
        parking_right=float(rng.uniform(2.0, 2.5)) if rng.random() < 0.85 else 0.0,
        parking_left=float(rng.uniform(2.0, 2.5)) if rng.random() < 0.6 else 0.0,
        sidewalk_right=float(rng.uniform(1.8, 4.0)),
        sidewalk_left=float(rng.uniform(1.8, 4.0)),
        kerb_height=float(rng.uniform(0.10, 0.16)),
        setback_right=float(rng.uniform(1.0, 8.0)),
        setback_left=float(rng.uniform(1.0, 8.0)),
    )


def footprint(translation, heading, length, width) -> np.ndarray:
    """(4, 2) corners of the ground rectangle of a vehicle, counter-clockwise, in G."""
    c, s = np.cos(heading), np.sin(heading)
    half = np.array([[1, 1], [-1, 1], [-1, -1], [1, -1]]) * np.array([length / 2, width / 2])
    rot = np.array([[c, -s], [s, c]])
    return half @ rot.T + np.asarray(translation, dtype=np.float64)


def _separated(a: np.ndarray, b: np.ndarray, margin: float) -> bool:
    """Separating-axis test for two convex polygons, with a margin."""
    for poly in (a, b):
        edges = np.roll(poly, -1, axis=0) - poly
        for edge in edges:
            axis = np.array([-edge[1], edge[0]]) / (np.linalg.norm(edge) + 1e-12)
            pa, pb = a @ axis, b @ axis
            if pa.max() + margin < pb.min() or pb.max() + margin < pa.min():
                return True
    return False


def place_vehicles(
    rng: np.random.Generator,
    street: Street,
    dimensions: list[tuple[float, float, float]],
    n_vehicles: int,
    half_fov: float,
    min_distance: float = 4.0,
    max_distance: float = 45.0,
    attempts: int = 400,
    free_probability: float = 0.0,
    max_along: float = 45.0,
) -> list[Placement]:
    """Samples up to ``n_vehicles`` non-overlapping placements (fewer if space runs out).

    The defaults draw exactly the street layouts of the benchmark (no extra random draws).

    Args:
      free_probability: share of attempts that use the ``free`` role (any heading, anywhere on
        the road); 0 draws no extra random number.
      max_along: largest distance along the road of a placement (metres).
      dimensions: (length, width, height) of each available model.
      half_fov: half the horizontal field of view (radians), for the visibility requirement.
    """
    placed: list[Placement] = []
    polygons: list[np.ndarray] = []
    roles = [r for r in ROLES if not (r == "parked_right" and street.parking_right == 0)]
    roles = [r for r in roles if not (r == "parked_left" and street.parking_left == 0)]
    weights = np.array([ROLE_WEIGHTS[ROLES.index(r)] for r in roles])
    weights /= weights.sum()
    lane = street.lane_width
    for _ in range(attempts):
        if len(placed) >= n_vehicles:
            break
        model = int(rng.integers(len(dimensions)))
        length, width, _height = dimensions[model]
        role = roles[int(rng.choice(len(roles), p=weights))]
        if free_probability > 0 and rng.random() < free_probability:
            role = "free"
        if role == "free":
            r = rng.uniform(street.kerb_right + 0.5 * width, street.kerb_left - 0.5 * width)
            heading, s = rng.uniform(-np.pi, np.pi), rng.uniform(2.0, max_along)
        elif role == "parked_right":
            r = street.kerb_right + street.parking_right / 2 + rng.normal(0, 0.1)
            heading, s = rng.normal(0, np.deg2rad(3)), rng.uniform(2.0, max_along)
        elif role == "parked_left":
            r = street.kerb_left - street.parking_left / 2 + rng.normal(0, 0.1)
            heading, s = np.pi + rng.normal(0, np.deg2rad(3)), rng.uniform(2.0, max_along)
        elif role == "ahead":
            r = rng.normal(0, 0.2)
            heading, s = rng.normal(0, np.deg2rad(2)), rng.uniform(8.0, max_along)
        else:
            r = lane + rng.normal(0, 0.25)
            heading, s = np.pi + rng.normal(0, np.deg2rad(2)), rng.uniform(5.0, max_along)
        translation = street.to_ground(s, r)
        heading = float(heading + street.psi)
        distance = float(np.hypot(*translation))
        if not min_distance <= distance <= max_distance:
            continue
        corners = footprint(translation, heading, length, width)
        if corners[:, 0].min() < 1.0:
            continue
        bearings = np.arctan2(corners[:, 1], corners[:, 0])
        if bearings.min() > half_fov or bearings.max() < -half_fov:
            continue
        if not all(_separated(corners, other, 0.3) for other in polygons):
            continue
        placed.append(
            Placement(model, role, (float(translation[0]), float(translation[1])), heading)
        )
        polygons.append(corners)
    return placed
