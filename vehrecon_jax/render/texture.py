"""Procedural solid textures: a function of the 3D surface point, so both stereo views agree.

A texture is the tri-planar blend
``T(p) = (w_z N_1(p_x, p_y) + w_x N_2(p_y, p_z) + w_y N_3(p_z, p_x)) / sqrt(w_x^2 + w_y^2 + w_z^2)``
with ``w = n^2`` (``n`` the unit surface normal in the object's frame), evaluated at the surface
point ``p`` in the object's own frame (in texels: divided by the material's texel size), with
``N_k`` tileable 2D noise images of zero mean and unit variance. Each plane sees the projection
along its normal (no streaks from the other two terms), the blend is defined for every
orientation and keeps unit variance, and, being a function of the surface point only, it is
identical in the left and right image -- which is what makes a rendered pair matchable.

Anti-aliasing (mip-mapping). A pixel integrates the surface over its footprint, about
``z / (f |n.v|)`` metres; sampling fine noise at a coarser footprint would alias, i.e. give
values that change with the exact sampling position and so differ between the two views, which no
real camera shows. Each tile is therefore pre-filtered into a pyramid (level k blurred by a
Gaussian of ``2^k / 2`` texels, wrap-around), and every pixel blends the two levels that bracket
``log2(footprint / texel)``.

The noise images are 1/f^beta noise (FFT of white noise, periodic by construction), cut off
below the Nyquist frequency.
"""

from __future__ import annotations

import functools

import cv2
import numpy as np

#: Texels per noise tile side.
TILE = 512
#: Pyramid levels (level k: footprint of 2^k texels).
LEVELS = 7


@functools.lru_cache(maxsize=32)
def noise_tile(seed: int, beta: float = 0.8, size: int = TILE) -> np.ndarray:
    """(size, size) float32 periodic noise, amplitude spectrum ~ 1/f^beta, zero mean, unit std."""
    rng = np.random.default_rng(seed)
    white = rng.standard_normal((size, size))
    fy = np.fft.fftfreq(size)[:, None]
    fx = np.fft.rfftfreq(size)[None, :]
    radius = np.sqrt(fx**2 + fy**2)
    radius[0, 0] = 1.0
    spectrum = np.fft.rfft2(white) / radius**beta
    spectrum[0, 0] = 0.0
    spectrum[radius > 0.35] = 0.0  # band-limited: no aliasing at the texel scale itself
    tile = np.fft.irfft2(spectrum, s=(size, size))
    tile = (tile - tile.mean()) / (tile.std() + 1e-12)
    return tile.astype(np.float32)


@functools.lru_cache(maxsize=32)
def noise_pyramid(seed: int) -> tuple[np.ndarray, ...]:
    """The tile and its pre-filtered versions, level k blurred by sigma = 2^k / 2 texels."""
    tile = noise_tile(seed)
    size = tile.shape[0]
    spectrum = np.fft.rfft2(tile)
    f2 = np.fft.fftfreq(size)[:, None] ** 2 + np.fft.rfftfreq(size)[None, :] ** 2
    levels = [tile]
    for k in range(1, LEVELS):
        sigma = 0.5 * 2.0**k  # periodic Gaussian blur, exact in the Fourier domain
        blurred = np.fft.irfft2(spectrum * np.exp(-2.0 * np.pi**2 * sigma**2 * f2), s=tile.shape)
        levels.append(blurred.astype(np.float32))
    return tuple(levels)


@functools.lru_cache(maxsize=32)
def noise_atlas(seed: int) -> np.ndarray:
    """The pyramid stacked vertically, each level with a one-texel wrap-around border, so that a
    single bilinear ``cv2.remap`` samples any level: level k occupies rows
    ``k (TILE + 2) .. k (TILE + 2) + TILE + 1``."""
    return np.concatenate([np.pad(level, 1, mode="wrap") for level in noise_pyramid(seed)], axis=0)


def solid_texture(
    points: np.ndarray,
    normals: np.ndarray,
    texel_m: np.ndarray,
    footprint_m: np.ndarray,
    seed: int = 0,
) -> np.ndarray:
    """``T(p)`` for points (H, W, 3) in their object frames.

    Args:
      points: (H, W, 3) surface points in their object frames, metres.
      normals: (H, W, 3) unit surface normals in the same frames.
      texel_m: (H, W) texel size of each pixel's material, metres.
      footprint_m: (H, W) pixel footprint on the surface, metres.
      seed: which noise tiles.
    Returns:
      (H, W) float32, about unit standard deviation where the texture is resolved and smoother
      (lower variance) where it is not.
    """
    texel = np.maximum(texel_m, 1e-6).astype(np.float32)
    q = points.astype(np.float32) / texel[..., None]
    level = np.clip(np.log2(np.maximum(footprint_m / texel, 1.0)), 0.0, LEVELS - 1.0)
    low = np.minimum(np.floor(level), LEVELS - 2).astype(np.float32)
    frac = (level - low).astype(np.float32)
    row_low = low * np.float32(TILE + 2) + np.float32(1.0)
    row_high = row_low + np.float32(TILE + 2)
    blend = normals.astype(np.float32) ** 2
    total = np.zeros(points.shape[:-1], dtype=np.float32)
    size = np.float32(TILE)
    for k, (a, b, c) in enumerate(((0, 1, 2), (1, 2, 0), (2, 0, 1))):
        weight = blend[..., c]
        atlas = noise_atlas(seed * 3 + k)
        u = np.mod(q[..., a] + np.float32(37.0 * k), size) + np.float32(1.0)
        v = np.mod(q[..., b] + np.float32(11.0 * k), size)
        lo = cv2.remap(
            atlas, u, v + row_low, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        hi = cv2.remap(
            atlas, u, v + row_high, interpolation=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE
        )
        total += weight * (lo + frac * (hi - lo))
    norm = np.sqrt(blend[..., 0] ** 2 + blend[..., 1] ** 2 + blend[..., 2] ** 2)
    return total / np.maximum(norm, np.float32(1e-6))
