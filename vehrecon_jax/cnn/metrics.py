"""Validation figures of the multi-branch CNN.

- ``keypoint_pck_0_1``: PCK@0.1 over the visible appearance keypoints of the targets: a keypoint
  counts as correct when the argmax of its heatmap lies within ``0.1 max(w, h)`` of the true
  position, w x h the detection box in image pixels (distances measured in image pixels, so
  anisotropic resizing of the crop does not bias the figure).
- ``viewpoint_acc_22_5`` / ``viewpoint_acc_45``: fraction of crops whose most likely viewpoint
  (centre of the most probable fine bin) is within 22.5 / 45 degrees of the true azimuth.
- ``viewpoint_front_back``: fraction of crops whose most likely viewpoint is more than 157.5
  degrees from the true azimuth (front and back confused).
- ``type_top1/2/3``: the true type is among the 1/2/3 most probable types (over the crops of a
  known type; type -1, a type the network lacks, is not scored).
- ``n_crops``: number of crops evaluated.
"""

from __future__ import annotations

import numpy as np


def heatmap_peaks(heatmaps: np.ndarray) -> np.ndarray:
    """(N, C, 2) normalised (x, y) of each channel's maximum, heatmaps (N, S, S, C)."""
    n, h, w, c = heatmaps.shape
    flat = np.asarray(heatmaps).reshape(n, h * w, c).argmax(axis=1)  # (N, C)
    rows, cols = np.divmod(flat, w)
    return np.stack([(cols + 0.5) / w, (rows + 0.5) / h], axis=-1)


def pck_counts(peaks, keypoints, visible, box_wh, alpha: float = 0.1) -> tuple[int, int]:
    """(correct, total) over visible keypoints; all positions normalised to the box."""
    d = (np.asarray(peaks) - np.asarray(keypoints)) * np.asarray(box_wh)[:, None, :]
    dist = np.linalg.norm(d, axis=-1)
    limit = alpha * np.max(box_wh, axis=-1)[:, None]
    visible = np.asarray(visible, dtype=bool)
    return int(np.sum((dist <= limit) & visible)), int(np.sum(visible))


def angular_error(a, b) -> np.ndarray:
    """|a - b| wrapped to [0, pi]."""
    d = np.mod(np.asarray(a) - np.asarray(b) + np.pi, 2 * np.pi) - np.pi
    return np.abs(d)


def topk_hits(probs, labels, k: int) -> np.ndarray:
    """(N,) bool: label among the k most probable classes."""
    order = np.argsort(-np.asarray(probs), axis=-1)[:, :k]
    return np.any(order == np.asarray(labels)[:, None], axis=-1)


class Accumulator:
    """Sums the figures over batches; :meth:`result` gives the JSON dict."""

    def __init__(self):
        self.pck_correct = self.pck_total = 0
        self.vp22 = self.vp45 = self.front_back = 0
        self.top = [0, 0, 0]
        self.n = self.n_typed = 0

    def add(self, heatmaps, viewpoint_mode, type_probs, batch) -> None:
        n_kp = batch["keypoints"].shape[1]
        peaks = heatmap_peaks(np.asarray(heatmaps)[..., :n_kp])
        c, t = pck_counts(peaks, batch["keypoints"], batch["keypoint_visible"], batch["box_wh"])
        self.pck_correct += c
        self.pck_total += t
        err = angular_error(viewpoint_mode, batch["viewpoint"])
        self.vp22 += int(np.sum(err <= np.deg2rad(22.5)))
        self.vp45 += int(np.sum(err <= np.deg2rad(45.0)))
        self.front_back += int(np.sum(err > np.deg2rad(157.5)))
        typed = np.asarray(batch["type"]) >= 0  # -1: a type the network lacks, not scored
        for k in range(3):
            hits = topk_hits(np.asarray(type_probs)[typed], np.asarray(batch["type"])[typed], k + 1)
            self.top[k] += int(np.sum(hits))
        self.n += len(batch["viewpoint"])
        self.n_typed += int(np.sum(typed))

    def result(self) -> dict:
        n, n_typed = max(self.n, 1), max(self.n_typed, 1)
        return {
            "keypoint_pck_0_1": self.pck_correct / max(self.pck_total, 1),
            "viewpoint_acc_22_5": self.vp22 / n,
            "viewpoint_acc_45": self.vp45 / n,
            "viewpoint_front_back": self.front_back / n,
            "type_top1": self.top[0] / n_typed,
            "type_top2": self.top[1] / n_typed,
            "type_top3": self.top[2] / n_typed,
            "n_crops": self.n,
            "n_keypoints_visible": self.pck_total,
        }
