"""Test-time augmentation of the CNN's viewpoint and type branches (beyond the paper).

The network is trained on crops boxed at the rendered silhouette; at inference the box comes from
a detector (the stereo detector's box is the image extent of a point cluster: wider or narrower
than the car, cut by occluders). On such boxes the viewpoint's front/back decision can hinge on
a few pixels of box (issue 16: the partly hidden car at 33 m of ``stereo_rcnn_demo`` is "front"
on its detector box and "back" on most boxes a tenth of its size away). Averaging the network's
distributions over boxes around the detection, and over their mirror images, asks the network
the same question several times:

    Pi(vartheta) = 1 / (N (1 + f)) sum_{n=0}^{N-1} [ Pi_n(vartheta) + f Pi'_n(-vartheta) ]
    Pi(T)        = 1 / (N (1 + f)) sum_n [ Pi_n(T) + f Pi'_n(T) ]

with ``Pi_n`` the distributions on box ``n`` (``n = 0`` the detection's own box), ``Pi'_n`` those
on its horizontal mirror image and ``f`` = 1 with mirroring, 0 without. Mirroring the image turns a
car seen at viewpoint ``vartheta`` (:mod:`vehrecon_jax.geometry.viewpoint`: 0 front, pi/2 left
side) into a car seen at ``-vartheta``; cars are left-right symmetric, so the mirrored crop's
distribution read at ``-vartheta`` is a second opinion on the same car. On the finest bins
(``n_bins`` equal bins from 0), ``-vartheta`` of bin ``i`` lies in bin ``n_bins - 1 - i``.

The boxes: each edge of box ``n >= 1`` moves by ``jitter`` times the box's width (left, right
edges) or height (top, bottom) times a fixed standard-normal draw (seeded, the same for every
detection and run, so the same frame gives the same result). The heatmaps stay those of the
detection's own box: averaging them would need each map warped back to that box.
"""

from __future__ import annotations

import dataclasses

import numpy as np

# The draws of the edge offsets; fixed so that inference is deterministic without a key.
_OFFSET_SEED = 20261221


@dataclasses.dataclass(frozen=True)
class TestTimeAugmentation:
    """Which crops the viewpoint and type distributions are averaged over.

    boxes: N, the number of boxes (the detection's own box included); 1 = that box only.
    jitter: standard deviation of each edge's offset, a fraction of the box's width or height.
    mirror: also average over the horizontal mirror image of each box (viewpoint read mirrored).
    """

    __test__ = False  # not a pytest test class, despite the name

    boxes: int = 1
    jitter: float = 0.1
    mirror: bool = False

    def __post_init__(self):
        if int(self.boxes) != self.boxes or self.boxes < 1:
            raise ValueError(f"test-time boxes must be an integer >= 1, got {self.boxes}")
        if not np.isfinite(self.jitter) or self.jitter < 0:
            raise ValueError(f"test-time jitter must be finite and >= 0, got {self.jitter}")

    @classmethod
    def of_config(cls, cnn) -> TestTimeAugmentation:
        """The augmentation of a :class:`~vehrecon_jax.config.CNNConfig`'s ``test_time_*``."""
        return cls(cnn.test_time_boxes, cnn.test_time_jitter, cnn.test_time_mirror)

    @property
    def active(self) -> bool:
        """Whether any crop besides the detection's own box is run."""
        return self.boxes > 1 or self.mirror

    @property
    def crops_per_box(self) -> int:
        """Network inputs per detection: ``boxes`` times 2 with mirroring."""
        return self.boxes * (2 if self.mirror else 1)


def edge_offsets(boxes: int) -> np.ndarray:
    """(boxes, 4) standard-normal edge offsets (x0, y0, x1, y1); row 0 is zero (the own box)."""
    draws = np.random.default_rng(_OFFSET_SEED).standard_normal((max(boxes - 1, 0), 4))
    return np.concatenate([np.zeros((1, 4)), draws])[:boxes]


def jittered_boxes(box, boxes: int, jitter: float) -> np.ndarray:
    """(boxes, 4) boxes around ``box`` (x0, y0, x1, y1): :func:`edge_offsets` scaled by ``jitter``
    times the box's width and height (:func:`offset_boxes`)."""
    return offset_boxes(box, edge_offsets(boxes), jitter)


def offset_boxes(box, offsets, jitter: float) -> np.ndarray:
    """(N, 4) ``box`` (x0, y0, x1, y1) with its edges moved by ``offsets`` (N, 4) times ``jitter``
    times the box's width (x0, x1) or height (y0, y1). An offset that would turn a box inside out
    is shrunk so that every box keeps at least a quarter of the original width and height."""
    box = np.asarray(box, dtype=np.float64)
    width, height = box[2] - box[0], box[3] - box[1]
    scale = jitter * np.array([width, height, width, height])
    out = box + np.asarray(offsets, dtype=np.float64).reshape(-1, 4) * scale
    for lo, hi, size in ((0, 2, width), (1, 3, height)):
        thin = out[:, hi] - out[:, lo] < 0.25 * size
        centre = 0.5 * (out[thin, lo] + out[thin, hi])
        out[thin, lo], out[thin, hi] = centre - 0.125 * size, centre + 0.125 * size
    return out


def mirror_viewpoint(probs: np.ndarray) -> np.ndarray:
    """``Pi(-vartheta)`` over the finest bins (last axis): bin ``i`` <- bin ``n - 1 - i``."""
    return np.asarray(probs)[..., ::-1]


def average_distributions(
    viewpoint: np.ndarray, types: np.ndarray, augmentation: TestTimeAugmentation
) -> tuple[np.ndarray, np.ndarray]:
    """The averaged ``(D, n_bins)`` viewpoint and ``(D, T)`` type distributions.

    Args:
      viewpoint: (D, crops_per_box, n_bins) the network's distributions, per detection in the
        order of :func:`jittered_boxes` (the own box first): the ``boxes`` crops, then (with
        mirroring) their mirror images in the same order.
      types: (D, crops_per_box, T) likewise.
    """
    n = augmentation.boxes
    if viewpoint.shape[1] != augmentation.crops_per_box:
        raise ValueError(
            f"expected {augmentation.crops_per_box} crops per detection, got {viewpoint.shape[1]}"
        )
    vp = viewpoint[:, :n]
    if augmentation.mirror:
        vp = np.concatenate([vp, mirror_viewpoint(viewpoint[:, n:])], axis=1)
    vp = vp.mean(axis=1)
    ty = types.mean(axis=1)
    return vp / vp.sum(-1, keepdims=True), ty / np.maximum(ty.sum(-1, keepdims=True), 1e-12)
