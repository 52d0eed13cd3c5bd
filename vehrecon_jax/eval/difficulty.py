"""KITTI difficulty levels (Geiger et al.; devkit ``evaluate_object_3d_offline.cpp``).

A ground-truth object belongs to a level when all three hold:

========  ====================  ==================  ===================
level     box height (px) >=    occlusion <=        truncation <=
========  ====================  ==================  ===================
easy      40                    0 (fully visible)   0.15
moderate  25                    1 (partly)          0.30
hard      25                    2 (largely)         0.50
========  ====================  ==================  ===================

The levels are cumulative (every easy object is moderate and hard), as in the devkit, which
*ignores* an object outside the level (neither a miss nor a hit) rather than dropping it. The box
height is ``y2 - y1`` of the 2D box in pixels; the devkit compares it as a double for ground
truth and truncates it to an integer for detections (:func:`detection_height_px`).
"""

from __future__ import annotations

from typing import NamedTuple


class DifficultyLimits(NamedTuple):
    min_height_px: float
    max_occlusion: int
    max_truncation: float


#: The levels in the devkit's order.
DIFFICULTIES = ("easy", "moderate", "hard")

LIMITS = {
    "easy": DifficultyLimits(40.0, 0, 0.15),
    "moderate": DifficultyLimits(25.0, 1, 0.30),
    "hard": DifficultyLimits(25.0, 2, 0.50),
}


def limits(difficulty: str) -> DifficultyLimits:
    try:
        return LIMITS[difficulty]
    except KeyError:
        raise ValueError(
            f"difficulty must be one of {', '.join(DIFFICULTIES)}; got {difficulty!r}"
        ) from None


def box_height_px(bbox) -> float:
    """``y2 - y1`` of a box ``(x1, y1, x2, y2)``."""
    return float(bbox[3]) - float(bbox[1])


def detection_height_px(bbox) -> int:
    """The devkit's height of a *detection* box: ``int32_t height = fabs(y1 - y2)`` (truncated)."""
    return int(abs(float(bbox[1]) - float(bbox[3])))


def exceeds_level(truncated: float, occluded: int, bbox, difficulty: str) -> bool:
    """True when a ground-truth object is too occluded, truncated or small for ``difficulty``
    (the devkit's ``ignore`` flag: ``occlusion > max || truncation > max || height < min``).
    """
    lim = limits(difficulty)
    return (
        occluded > lim.max_occlusion
        or truncated > lim.max_truncation
        or box_height_px(bbox) < lim.min_height_px
    )


def within_level(truncated: float, occluded: int, bbox, difficulty: str) -> bool:
    """True when the object counts at ``difficulty`` (the negation of :func:`exceeds_level`)."""
    return not exceeds_level(truncated, occluded, bbox, difficulty)


def easiest_level(truncated: float, occluded: int, bbox) -> str | None:
    """The easiest level the object belongs to, or None when it is not even hard."""
    for difficulty in DIFFICULTIES:
        if within_level(truncated, occluded, bbox, difficulty):
            return difficulty
    return None
