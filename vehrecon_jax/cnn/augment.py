"""Training-time augmentations of the paper ("Parameter setting and training"), jittable.

A batch is a dict of arrays (see :mod:`vehrecon_jax.cnn.training_data`):

- ``images`` (B, S, S, 3) RGB in [0, 1];
- ``wireframe`` (B, S, S, 4) side maps in [0, 1] (front, back, left, right);
- ``keypoints`` (B, C_A, 2) appearance keypoints in normalised crop coordinates ``(x, y)`` in
  [0, 1] (0 = left/top box edge, 1 = right/bottom edge), ``keypoint_visible`` (B, C_A) bool;
- ``viewpoint`` (B,) azimuth vartheta in radians; ``type`` (B,) int.

Augmentations:

- **Horizontal flip** (per sample with probability 1/2). A mirrored crop shows the mirror image
  of the vehicle (``y_V -> -y_V``): keypoint ``c`` moves to ``x -> 1 - x`` and takes the name of
  its mirror keypoint (left <-> right, via the topology's symmetry, :func:`appearance_mirror`), the
  left and right wireframe maps swap, front and back stay, and the viewpoint azimuth (measured
  from x_V towards y_V) becomes ``-vartheta`` mod 2 pi. The type is unchanged. The map is an
  involution: flipping twice is the identity.
- **Occluding clip**: a vertical strip of ``f`` times the box width, ``f ~ U(0, 0.2)``, at the left
  or the right edge is painted over with a random uniform colour, simulating an occluder. The
  targets inside the strip are removed (wireframe maps zeroed, keypoints there marked invisible),
  because the keypoint branch is meant to respond to what is seen.
- **Gamma**: ``I -> I^g`` with ``g ~ U(0.1, 2.0)`` per sample.

A crop with the relative-depth channel (``images`` (B, S, S, 4), :mod:`vehrecon_jax.cnn.
depth_channel`) flips with its image; the occluding strip sets it to 0 (encoded: ``D = -1``,
something in front); gamma leaves it alone.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

#: Wireframe side channel of each side after a horizontal flip: front, back, left<->right.
SIDE_FLIP = np.array([0, 1, 3, 2], dtype=np.int32)


def appearance_mirror(appearance: np.ndarray, mirror: np.ndarray) -> np.ndarray:
    """(C_A,) for each appearance channel the channel of its mirror keypoint.

    ``appearance``: (C_A,) keypoint indices of K_A; ``mirror``: (K,) the topology's symmetry
    (``shape.topology.MIRROR``). Raises ValueError when K_A is not closed under mirroring.
    """
    appearance = np.asarray(appearance)
    position = {int(k): c for c, k in enumerate(appearance)}
    try:
        return np.array([position[int(mirror[k])] for k in appearance], dtype=np.int32)
    except KeyError as exc:
        raise ValueError(f"appearance set is not mirror-symmetric (keypoint {exc})") from None


def flip_batch(batch: dict, do_flip: jnp.ndarray, keypoint_mirror: jnp.ndarray) -> dict:
    """Horizontally flips the samples where ``do_flip`` (B,) is True; others pass unchanged."""
    out = dict(batch)
    f4 = do_flip[:, None, None, None]
    out["images"] = jnp.where(f4, batch["images"][:, :, ::-1], batch["images"])
    flipped_wire = batch["wireframe"][:, :, ::-1][..., SIDE_FLIP]
    out["wireframe"] = jnp.where(f4, flipped_wire, batch["wireframe"])
    kp = batch["keypoints"][:, keypoint_mirror]
    kp = kp.at[..., 0].set(1.0 - kp[..., 0])
    out["keypoints"] = jnp.where(do_flip[:, None, None], kp, batch["keypoints"])
    vis = batch["keypoint_visible"][:, keypoint_mirror]
    out["keypoint_visible"] = jnp.where(do_flip[:, None], vis, batch["keypoint_visible"])
    out["viewpoint"] = jnp.where(
        do_flip, jnp.mod(-batch["viewpoint"], 2 * jnp.pi), batch["viewpoint"]
    )
    return out


def occlude_batch(batch: dict, fraction, from_left, colour) -> dict:
    """Paints a strip of ``fraction`` (B,) of the width at the left (``from_left``) or right."""
    out = dict(batch)
    size = batch["images"].shape[2]
    centres = (jnp.arange(size) + 0.5) / size  # normalised x of pixel columns
    strip = jnp.where(
        from_left[:, None], centres[None] < fraction[:, None], centres[None] > 1 - fraction[:, None]
    )  # (B, S)
    s4 = strip[:, None, :, None]
    out["images"] = jnp.where(s4, colour[:, None, None, :], batch["images"])
    out["wireframe"] = jnp.where(s4, 0.0, batch["wireframe"])
    x = batch["keypoints"][..., 0]
    hidden = jnp.where(from_left[:, None], x < fraction[:, None], x > 1 - fraction[:, None])
    out["keypoint_visible"] = batch["keypoint_visible"] & ~hidden
    return out


def gamma_batch(batch: dict, gamma) -> dict:
    """``I -> I^gamma`` on the RGB channels; a depth channel passes unchanged."""
    out = dict(batch)
    images = batch["images"]
    rgb = jnp.clip(images[..., :3], 0.0, 1.0) ** gamma[:, None, None, None]
    out["images"] = jnp.concatenate([rgb, images[..., 3:]], axis=-1)
    return out


def augment_batch(
    batch: dict,
    key: jax.Array,
    keypoint_mirror: jnp.ndarray,
    max_occlusion: float = 0.2,
    gamma_range: tuple[float, float] = (0.1, 2.0),
) -> dict:
    """All three augmentations with fresh random draws from ``key``."""
    b, channels = batch["images"].shape[0], batch["images"].shape[-1]
    k_flip, k_frac, k_side, k_col, k_gamma = jax.random.split(key, 5)
    colour = jax.random.uniform(k_col, (b, 3))
    if channels > 3:  # the occluder is in front: relative depth -1, encoded 0
        colour = jnp.concatenate([colour, jnp.zeros((b, channels - 3))], axis=-1)
    batch = flip_batch(batch, jax.random.bernoulli(k_flip, 0.5, (b,)), keypoint_mirror)
    batch = occlude_batch(
        batch,
        jax.random.uniform(k_frac, (b,), maxval=max_occlusion),
        jax.random.bernoulli(k_side, 0.5, (b,)),
        colour,
    )
    gamma = jax.random.uniform(k_gamma, (b,), minval=gamma_range[0], maxval=gamma_range[1])
    return gamma_batch(batch, gamma)
