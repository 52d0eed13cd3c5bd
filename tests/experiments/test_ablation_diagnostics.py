"""experiments/ablation_diagnostics.py's signed errors and heading split on hand-computed cases."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from vehrecon_jax.data.kitti import Label

SCRIPT = Path(__file__).resolve().parents[2] / "experiments" / "ablation_diagnostics.py"


@pytest.fixture(scope="module")
def diagnostics():
    spec = importlib.util.spec_from_file_location("ablation_diagnostics", SCRIPT)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _car(x, z, hwl=(1.5, 1.8, 4.2)):
    return Label("Car", 0.0, 0, 0.0, (0, 0, 10, 10), hwl, (x, 1.6, z), 0.0, 1.0)


def test_signed_errors_split_along_and_across_the_viewing_ray(diagnostics):
    # Reference straight ahead at 10 m: 0.5 m farther and 0.2 m to the left.
    errors = diagnostics.signed_errors(_car(-0.2, 10.5, (1.4, 1.7, 4.7)), _car(0.0, 10.0))
    assert errors["longitudinal_m"] == pytest.approx(0.5)
    assert errors["lateral_m"] == pytest.approx(0.2)
    assert errors["length_m"] == pytest.approx(0.5)
    assert errors["width_m"] == pytest.approx(-0.1)
    assert errors["height_m"] == pytest.approx(-0.1)
    # On the 45-degree ray (3, 3): an error (1, 1) is all longitudinal, (1, -1) all lateral.
    along = diagnostics.signed_errors(_car(4.0, 4.0), _car(3.0, 3.0))
    assert along["longitudinal_m"] == pytest.approx(2**0.5) and along["lateral_m"] < 1e-12
    across = diagnostics.signed_errors(_car(4.0, 2.0), _car(3.0, 3.0))
    assert across["lateral_m"] == pytest.approx(2**0.5) and abs(across["longitudinal_m"]) < 1e-12


def test_heading_split_counts_every_error_once(diagnostics):
    split = diagnostics.heading_split([1.0, 4.9, 5.0, 30.0, 90.0, 170.0, 180.0, 120.0])
    assert split == pytest.approx([25.0, 12.5, 12.5, 12.5, 12.5, 25.0])
    assert sum(split) == pytest.approx(100.0)
