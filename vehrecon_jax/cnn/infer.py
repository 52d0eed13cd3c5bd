"""Batched CNN inference for the detections of one stereo frame (paper, "Multi-branch CNN").

All detections of a frame are cropped from the left image by their left boxes and from the right
image by their right boxes (bilinear resize to the network's crop size,
:mod:`vehrecon_jax.cnn.crops`)
and run through the network as one batch (padded to a power of two, and in chunks of
:data:`CROP_BATCH` beyond it, so a frame with a different number of vehicles reuses a compiled
size). As in the paper, the keypoint and wireframe heatmaps
are taken from both crops, the viewpoint and type distributions from the left crop.

The result per detection is the CNN part of :class:`vehrecon_jax.energy.observation.Observation`:
heatmaps ``(2, C_A, h, w)`` / ``(2, 4, h, w)`` in crop coordinates together with the crop-to-image
map (``heatmap_boxes``: the box each image's heatmaps cover uniformly, plus the equivalent affine
matrices), the viewpoint distribution over the finest bins, the most likely viewpoint and the type
distribution. ``heatmap_size`` < crop size average-pools the heatmaps (the energies sample them at
``EnergyConfig.heatmap_size``).
"""

from __future__ import annotations

import dataclasses
from functools import lru_cache

import jax
import jax.numpy as jnp
import numpy as np

from vehrecon_jax.cnn.checkpoint import load_weights
from vehrecon_jax.cnn.crops import crop_affine, crop_and_resize
from vehrecon_jax.cnn.model import Architecture, MultiBranchCNN
from vehrecon_jax.cnn.test_time import TestTimeAugmentation, average_distributions, jittered_boxes
from vehrecon_jax.errors import InputError


@dataclasses.dataclass
class CNNPrediction:
    """CNN outputs for one detection (NumPy, float32).

    keypoint_heatmaps: (2, C_A, h, w) in [0, 1]; [0] left crop, [1] right crop.
    wireframe_heatmaps: (2, 4, h, w) in [0, 1]; front, back, left, right.
    heatmap_boxes: (2, 4) the image box each image's heatmaps cover (the detection boxes).
    crop_to_image: (2, 2, 3) affine maps heatmap pixel (x, y, 1) -> image (u, v).
    viewpoint_probs: (n_bins,) Pi_vartheta over the finest viewpoint bins (sums to 1).
    viewpoint_mode: most likely viewpoint, radians in [0, 2 pi).
    type_probs: (T,) Pi_T.
    """

    keypoint_heatmaps: np.ndarray
    wireframe_heatmaps: np.ndarray
    heatmap_boxes: np.ndarray
    crop_to_image: np.ndarray
    viewpoint_probs: np.ndarray
    viewpoint_mode: float
    type_probs: np.ndarray


# The largest batch the network is compiled for; more crops run in chunks of it.
CROP_BATCH = 64


@lru_cache(maxsize=8)
def _forward(arch: Architecture):
    model = MultiBranchCNN(arch)

    @jax.jit
    def run(variables, images):
        out = model.apply(variables, images, train=False)
        return out.heatmaps, out.viewpoint_probs, out.type_probs

    return run


def resample_matrix(source: int, target: int) -> np.ndarray:
    """(target, source) weights mapping a 1-D map of ``source`` pixels onto ``target`` pixels over
    the same interval: area averaging (overlap of the target pixel with each source pixel) when
    shrinking, linear interpolation at the target pixel centres when enlarging. Rows sum to 1."""
    if target <= source:
        edges = np.arange(target + 1) * (source / target)
        lo, hi = edges[:-1, None], edges[1:, None]
        j = np.arange(source)[None, :]
        overlap = np.clip(np.minimum(hi, j + 1) - np.maximum(lo, j), 0.0, None)
        return overlap / overlap.sum(axis=1, keepdims=True)
    centres = (np.arange(target) + 0.5) * (source / target) - 0.5
    centres = np.clip(centres, 0, source - 1)
    j0 = np.floor(centres).astype(int)
    j1 = np.minimum(j0 + 1, source - 1)
    w1 = centres - j0
    m = np.zeros((target, source))
    m[np.arange(target), j0] += 1 - w1
    m[np.arange(target), j1] += w1
    return m


def _pool(maps: np.ndarray, size: int) -> np.ndarray:
    """(N, S, S, C) -> (N, size, size, C) with :func:`resample_matrix` along both axes (block
    means when ``size`` divides S); the map keeps covering the same box."""
    s = maps.shape[1]
    if size == s:
        return maps
    m = resample_matrix(s, size).astype(np.float32)
    return np.einsum("ij,njkc,lk->nilc", m, maps, m, optimize=True)


class CNNPredictor:
    """A loaded network: ``predict(left, right, boxes_left, boxes_right)``."""

    def __init__(
        self, arch: Architecture, variables: dict, input_size: int, meta: dict | None = None
    ):
        self.arch, self.input_size = arch, int(input_size)
        self.variables = {"params": variables["params"], "batch_stats": variables["batch_stats"]}
        self.meta = meta or {}
        self._run = _forward(arch)

    @classmethod
    def from_weights(cls, path) -> CNNPredictor:
        arch, variables, meta = load_weights(path)
        return cls(arch, variables, int(meta.get("input_size", 224)), meta)

    @property
    def type_names(self) -> tuple[str, ...]:
        names = tuple(self.meta.get("type_names", ()))
        return names if self._type_order is None else self._type_order[0]

    _type_order = None  # (names, (T_out, T_cnn) selection matrix) set by with_type_order

    def with_type_order(self, type_names) -> CNNPredictor:
        """This network with its type distribution re-expressed over ``type_names`` (a shape
        model's types), matched by name: ``p'(t) = p(t) / sum_{u known} p(u)`` for the types the
        network knows, 0 for the others (e.g. a network trained without 'sports' used with the
        template shape model, which has them).

        Raises:
          InputError: the network records no type names, or shares none with ``type_names``.
        """
        own = tuple(self.meta.get("type_names", ()))
        target = tuple(type_names)
        if not own:
            raise InputError("CNN weights", "record no type names to match")
        if own == target:
            return self
        if not set(own) & set(target):
            raise InputError(
                "CNN weights", f"CNN types {own} share none with the shape model's {target}"
            )
        select = np.zeros((len(target), len(own)), np.float32)
        for j, name in enumerate(target):
            if name in own:
                select[j, own.index(name)] = 1.0
        other = self._copy()
        other._type_order = (target, select)
        return other

    test_time = TestTimeAugmentation()  # set by with_test_time; default: the own box only

    def with_test_time(self, augmentation: TestTimeAugmentation) -> CNNPredictor:
        """This network with its viewpoint and type distributions averaged over the crops of
        ``augmentation`` (:mod:`vehrecon_jax.cnn.test_time`); the heatmaps are unchanged."""
        other = self._copy()
        other.test_time = augmentation
        return other

    def _copy(self) -> CNNPredictor:
        other = CNNPredictor(self.arch, self.variables, self.input_size, self.meta)
        other._type_order, other.test_time = self._type_order, self.test_time
        return other

    def _types_out(self, type_probs: np.ndarray) -> np.ndarray:
        if self._type_order is None:
            return type_probs
        mapped = type_probs @ self._type_order[1].T
        return mapped / np.maximum(mapped.sum(axis=-1, keepdims=True), 1e-12)

    @property
    def needs_disparity(self) -> bool:
        """Whether the network takes the relative-depth channel (RGB + D, 4 input channels)."""
        return self.arch.input_channels == 4

    def run_crops(self, crops: np.ndarray):
        """(N, S, S, C) float crops in [0, 1] -> heatmaps (N,S,S,C_A+4), viewpoint, type probs.

        Batches are padded to a power of two up to :data:`CROP_BATCH` and run in chunks of it
        beyond, so that any number of crops reuses one of a few compiled sizes."""
        n = len(crops)
        if n > CROP_BATCH:
            parts = [self.run_crops(crops[i : i + CROP_BATCH]) for i in range(0, n, CROP_BATCH)]
            return tuple(np.concatenate(p) for p in zip(*parts, strict=True))
        padded = 1 << max(int(np.ceil(np.log2(max(n, 1)))), 0)
        batch = np.zeros(
            (padded, self.input_size, self.input_size, self.arch.input_channels), np.float32
        )
        batch[:n] = crops
        heat, vp, ty = self._run(self.variables, jnp.asarray(batch))
        return np.asarray(heat[:n]), np.asarray(vp[:n]), self._types_out(np.asarray(ty[:n]))

    def crops(self, image: np.ndarray, boxes) -> np.ndarray:
        image = np.asarray(image)
        if image.ndim != 3 or image.shape[2] != 3:
            raise InputError("cnn", f"expected an (H, W, 3) RGB image, got shape {image.shape}")
        scale = 255.0 if image.dtype == np.uint8 else 1.0
        return (
            np.stack(
                [
                    crop_and_resize(image.astype(np.float32), b, self.input_size) / scale
                    for b in boxes
                ]
            )
            if len(boxes)
            else np.zeros((0, self.input_size, self.input_size, 3), np.float32)
        )

    def input_crops(self, image, boxes, disparity=None, focal_baseline=None) -> np.ndarray:
        """(N, S, S, C) network inputs of ``boxes`` in ``image``: the RGB crops in [0, 1], and for
        a depth network (:attr:`needs_disparity`) the encoded relative depth ``(D + 1) / 2`` of
        ``disparity`` (H, W, NaN invalid) with ``focal_baseline`` = f b.

        Raises:
          InputError: a depth network without a disparity map.
        """
        rgb = self.crops(image, boxes)
        if not self.needs_disparity:
            return rgb
        if disparity is None or focal_baseline is None:
            raise InputError("cnn", "this network takes a depth channel: give the disparity map")
        from vehrecon_jax.cnn.depth_channel import depth_crops, network_input

        depth = depth_crops(disparity, boxes, self.input_size, focal_baseline)
        return np.concatenate([rgb, network_input(depth)[..., None]], -1)

    def predict(
        self,
        image_left,
        image_right,
        boxes_left,
        boxes_right,
        heatmap_size: int | None = None,
        disparity: np.ndarray | None = None,
        focal_baseline: float | None = None,
    ) -> list[CNNPrediction]:
        """Predictions for D detections; images (H, W, 3) RGB, uint8 or [0, 1]; boxes (D, 4).

        ``disparity`` (H, W) of the left image (NaN invalid) and ``focal_baseline`` (f b, pixel
        metres) are needed by a network with the depth channel (:attr:`needs_disparity`) and
        ignored otherwise.
        """
        boxes_left = np.asarray(boxes_left, dtype=np.float64).reshape(-1, 4)
        boxes_right = np.asarray(boxes_right, dtype=np.float64).reshape(-1, 4)
        if len(boxes_left) != len(boxes_right):
            raise InputError("cnn", "need one right box per left box")
        for box in np.concatenate([boxes_left, boxes_right]):
            if not (box[2] > box[0] and box[3] > box[1]):
                raise InputError("cnn", f"empty detection box {box}")
        d = len(boxes_left)
        if d == 0:
            return []
        left = self.input_crops(image_left, boxes_left, disparity, focal_baseline)
        right = self.crops(image_right, boxes_right)
        if self.needs_disparity:  # the left map's channel: the same surface, 0.54 m apart
            right = np.concatenate([right, left[..., 3:]], axis=-1)
        augmentation = self.test_time
        extra = np.zeros((0,) + left.shape[1:], np.float32)
        if augmentation.active:
            extra = self._test_time_crops(image_left, boxes_left, left, disparity, focal_baseline)
        heat, vp, ty = self.run_crops(np.concatenate([left, right, extra]))
        if augmentation.active:
            # (D, crops_per_box, ...): the own box, its jittered boxes, then the mirror images
            shape = (d, augmentation.crops_per_box - 1)
            vp = np.concatenate([vp[:d, None], vp[2 * d :].reshape(*shape, -1)], axis=1)
            ty = np.concatenate([ty[:d, None], ty[2 * d :].reshape(*shape, -1)], axis=1)
            vp, ty = average_distributions(vp, ty, augmentation)
        heat = heat[: 2 * d]
        size = heatmap_size or self.input_size
        heat = _pool(heat, size)
        heat = np.moveaxis(heat, -1, 1)  # (2D, C, h, w)
        c_a = self.arch.n_keypoints
        vp_modes = (np.argmax(vp, axis=-1) + 0.5) * (2 * np.pi / vp.shape[-1])
        out = []
        for i in range(d):
            boxes = np.stack([boxes_left[i], boxes_right[i]])
            pair = np.stack([heat[i], heat[d + i]])
            out.append(
                CNNPrediction(
                    keypoint_heatmaps=pair[:, :c_a].astype(np.float32),
                    wireframe_heatmaps=pair[:, c_a:].astype(np.float32),
                    heatmap_boxes=boxes,
                    crop_to_image=np.stack([crop_affine(b, size) for b in boxes]),
                    viewpoint_probs=vp[i].astype(np.float32),
                    viewpoint_mode=float(vp_modes[i]),
                    type_probs=ty[i].astype(np.float32),
                )
            )
        return out

    def _test_time_crops(self, image, boxes, own, disparity, focal_baseline) -> np.ndarray:
        """(D (crops_per_box - 1), S, S, C) the test-time crops other than ``own`` (the own
        boxes' crops, already cut), per detection: its jittered boxes, then the mirror images of
        all its boxes, the own box first (the layout :func:`average_distributions` reads)."""
        augmentation = self.test_time
        out = []
        for i, box in enumerate(boxes):
            crops = own[i : i + 1]
            if augmentation.boxes > 1:
                jittered = jittered_boxes(box, augmentation.boxes, augmentation.jitter)[1:]
                crops = np.concatenate(
                    [crops, self.input_crops(image, jittered, disparity, focal_baseline)]
                )
                out.append(crops[1:])
            if augmentation.mirror:
                out.append(crops[:, :, ::-1])
        return np.concatenate(out).astype(np.float32)
