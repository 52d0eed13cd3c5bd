"""Self-occlusion from the look-up tables, against views worked out by hand (issue 19)."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from vehrecon_jax.energy.visibility import visible_edges, visible_keypoints
from vehrecon_jax.shape import load_shape_model
from vehrecon_jax.state import VehicleState

MODEL = load_shape_model()
OBS = SimpleNamespace(camera_height=1.65)  # all the look-up reads of the observation
NAMES = list(MODEL.keypoint_names)


def _visible(t, heading) -> dict[str, bool]:
    state = VehicleState.create(t, heading, np.zeros(MODEL.n_components))
    return dict(zip(NAMES, np.asarray(visible_keypoints(state, OBS, MODEL)).tolist(), strict=True))


# (translation in G, heading, keypoints that must be seen, keypoints that must be hidden, why)
CASES = [
    (
        (12.0, 0.0),
        0.0,
        ["rear_face.belt.left", "rear_face.belt.right"],
        ["front_face.belt.left", "front_face.belt.right", "hood_front.top.left"],
        "straight ahead, driving away: its back faces us",
    ),
    (
        (12.0, 0.0),
        np.pi,
        ["front_face.belt.left", "front_face.belt.right"],
        ["rear_face.belt.left", "rear_face.belt.right"],
        "straight ahead, driving at us: its front faces us",
    ),
    (
        (12.0, 0.0),
        np.pi / 2,
        ["wheel.front.left", "wheel.back.left"],
        ["wheel.front.right", "wheel.back.right"],
        "straight ahead, heading left (+y_G): its left side (y_V = -x_G) faces us",
    ),
    (
        (8.0, 8.0),
        np.pi / 4,
        ["rear_face.belt.left", "rear_face.belt.right"],
        ["front_face.belt.left", "front_face.belt.right"],
        "front-left, driving straight away along the ray: its back",
    ),
    (
        (0.5, 10.0),
        0.0,
        ["wheel.front.right", "wheel.back.right"],
        ["wheel.front.left", "wheel.back.left"],
        "beside us on the left, heading +x_G: its right side",
    ),
]


@pytest.mark.parametrize(("t", "heading", "seen", "hidden", "why"), CASES)
def test_self_occlusion_of_views_worked_out_by_hand(t, heading, seen, hidden, why):
    visible = _visible(t, heading)
    assert all(visible[name] for name in seen), (why, {n: visible[n] for n in seen})
    assert not any(visible[name] for name in hidden), (why, {n: visible[n] for n in hidden})


def test_a_car_seen_from_one_side_hides_edges_of_the_other():
    state_left = VehicleState.create((12.0, 0.0), -np.pi / 2, np.zeros(MODEL.n_components))
    state_right = VehicleState.create((12.0, 0.0), np.pi / 2, np.zeros(MODEL.n_components))
    left = np.asarray(visible_edges(state_left, OBS, MODEL))
    right = np.asarray(visible_edges(state_right, OBS, MODEL))
    # turned by 180 deg the car shows the other side: not the same set of edges
    assert left.any() and right.any() and not np.array_equal(left, right)
