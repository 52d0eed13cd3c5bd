"""Camera sensor model: radiance -> 8-bit image.

``I = quantise(255 (g B_sigma * (e L))^(1/gamma) + n)``: exposure ``e`` and a per-camera gain
``g`` (the two KITTI cameras differ slightly in brightness), a Gaussian point-spread ``B_sigma``
(optics; it also removes the rasteriser's aliasing, which a real lens never shows), display gamma
2.2 and additive Gaussian read noise ``n``. The noise is drawn independently per camera, so a
stereo matcher cannot match it.
"""

from __future__ import annotations

import cv2
import numpy as np


def expose(
    radiance: np.ndarray,
    rng: np.random.Generator,
    exposure: float = 1.0,
    gain: float = 1.0,
    blur_sigma_px: float = 0.6,
    noise_sigma: float = 1.5,
    gamma: float = 2.2,
) -> np.ndarray:
    """(H, W, 3) linear radiance -> (H, W, 3) uint8 RGB."""
    linear = np.clip(radiance * np.float32(exposure * gain), 0.0, 1.0).astype(np.float32)
    if blur_sigma_px > 0:
        linear = cv2.GaussianBlur(linear, (0, 0), blur_sigma_px)
    # gamma through a 4096-entry table (12-bit linear input, finer than the 8-bit output needs)
    table = (255.0 * np.linspace(0.0, 1.0, 4096) ** (1.0 / gamma)).astype(np.float32)
    encoded = table[np.round(linear * 4095.0).astype(np.int16)]
    encoded += np.float32(noise_sigma) * rng.standard_normal(encoded.shape, dtype=np.float32)
    return np.clip(np.round(encoded), 0, 255).astype(np.uint8)
