"""Street layouts and traffic placements."""

from __future__ import annotations

import numpy as np
from hypothesis import example, given
from hypothesis import strategies as st

from vehrecon_jax.synth.layout import _separated, footprint, place_vehicles, sample_street

DIMS = [(4.3, 1.8, 1.5), (3.7, 1.7, 1.5), (5.2, 2.0, 1.9)]
HALF_FOV = float(np.arctan2(621, 721.5377))


@example(seed=3380)
@given(seed=st.integers(0, 10_000))
def test_placements_are_apart_in_range_and_in_view(seed):
    rng = np.random.default_rng(seed)
    street = sample_street(rng)
    placed = place_vehicles(rng, street, DIMS, 8, HALF_FOV)
    assert 1 <= len(placed) <= 8
    polygons = [footprint(p.translation, p.heading, *DIMS[p.model][:2]) for p in placed]
    for i, p in enumerate(placed):
        assert 4.0 <= np.hypot(*p.translation) <= 45.0
        assert polygons[i][:, 0].min() >= 1.0  # wholly in front of the camera
        bearings = np.arctan2(polygons[i][:, 1], polygons[i][:, 0])
        assert bearings.min() <= HALF_FOV and bearings.max() >= -HALF_FOV
        for j in range(i):
            assert _separated(polygons[i], polygons[j], 0.29)
        # headings follow the traffic direction of the role (road direction psi): the jitter is
        # Gaussian with sigma <= 3 deg, so +-20 deg (6.7 sigma) bounds it; +-10 deg (3.3 sigma)
        # failed for one car in about a thousand (seed 3380: a parked car 10.1 deg off)
        along = np.cos(p.heading - street.psi)
        if p.role in ("parked_right", "ahead"):
            assert along > np.cos(np.deg2rad(20))
        else:
            assert along < -np.cos(np.deg2rad(20))


def test_roles_sit_in_their_strips():
    rng = np.random.default_rng(4)
    for _ in range(20):
        street = sample_street(rng)
        for p in place_vehicles(rng, street, DIMS, 8, HALF_FOV):
            # back to road coordinates: r = lateral offset from the ego lane centre
            c, s = np.cos(street.psi), np.sin(street.psi)
            x, y = p.translation
            r = -s * x + c * y + street.lateral_offset
            if p.role == "parked_right":
                assert street.kerb_right < r < -street.lane_width / 2
            elif p.role == "parked_left":
                assert 1.5 * street.lane_width < r < street.kerb_left
            elif p.role == "ahead":
                assert abs(r) < street.lane_width / 2
            else:
                assert street.lane_width / 2 < r < 1.5 * street.lane_width


def test_separation_test_detects_overlap():
    a = footprint((10.0, 0.0), 0.0, 4.0, 2.0)
    assert not _separated(a, footprint((12.0, 0.5), 0.3, 4.0, 2.0), 0.0)
    assert _separated(a, footprint((15.0, 0.0), 0.0, 4.0, 2.0), 0.3)
    assert not _separated(a, footprint((14.2, 0.0), 0.0, 4.0, 2.0), 0.3)
