"""Shared fixtures: where ../shared is, and hypothesis settings sized for a 2-core CI machine."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from hypothesis import HealthCheck, settings

REPO = Path(__file__).resolve().parents[1]
# the commands' persistent compilation cache stays out of the user's ~/.cache during tests
os.environ.setdefault("VEHRECON_COMPILE_CACHE", "off")
SHARED = Path(os.environ.get("VEHRECON_SHARED", REPO / ".." / "shared")).resolve()
SHARED_DATA = SHARED / "data"

# "ci" (the default, what `make test` runs) draws the same examples on every run: a clean clone
# has no example database, and a random draw that finds an oracle's corner case (it happened:
# OpenCV's polygon intersection on a collinear triangle) would fail an unrelated change. "dev"
# draws new examples each run, more of them: HYPOTHESIS_PROFILE=dev make test.
settings.register_profile(
    "ci",
    deadline=None,
    max_examples=40,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow],
)
settings.register_profile(
    "dev", deadline=None, max_examples=100, suppress_health_check=[HealthCheck.too_slow]
)
settings.load_profile(os.environ.get("HYPOTHESIS_PROFILE", "ci"))


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """``../shared/data`` (or ``$VEHRECON_SHARED/data``); skips the test when it is absent."""
    if not SHARED_DATA.is_dir():
        pytest.skip(
            f"needs the shared data folder, not found at {SHARED_DATA} (set VEHRECON_SHARED)"
        )
    return SHARED_DATA


@pytest.fixture(scope="session")
def kitti_data(shared_data) -> Path:
    path = shared_data / "kitti"
    if not path.is_dir():
        pytest.skip(f"needs {path}")
    return path
