"""Drawing detections on the left image (for people: checks and figures)."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from vehrecon_jax.detect.detection import Detection

_COLOURS = [
    (230, 25, 75),
    (60, 180, 75),
    (255, 225, 25),
    (0, 130, 200),
    (245, 130, 48),
    (145, 30, 180),
    (70, 240, 240),
    (240, 50, 230),
    (210, 245, 60),
    (250, 190, 212),
]


def detections_overlay(
    image_rgb: np.ndarray, detections: Sequence[Detection], alpha: float = 0.45
) -> np.ndarray:
    """The image with each detection's mask tinted, its box drawn and its index and score."""
    out = np.asarray(image_rgb, dtype=np.float32).copy()
    for index, detection in enumerate(detections):
        colour = np.array(_COLOURS[index % len(_COLOURS)], dtype=np.float32)
        if detection.mask is not None and detection.mask.shape == out.shape[:2]:
            out[detection.mask] = (1 - alpha) * out[detection.mask] + alpha * colour
    out = np.clip(out, 0, 255).astype(np.uint8)
    for index, detection in enumerate(detections):
        colour = tuple(int(c) for c in _COLOURS[index % len(_COLOURS)])
        x1, y1, x2, y2 = (int(round(v)) for v in detection.box)
        cv2.rectangle(out, (x1, y1), (x2, y2), colour, 2)
        cv2.putText(
            out,
            f"{index} {detection.score:.2f}",
            (x1 + 2, max(y1 - 4, 10)),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.5,
            colour,
            1,
            cv2.LINE_AA,
        )
    return out
