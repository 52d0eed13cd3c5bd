"""Learned correction of the stereo detector's image boxes (box regression; issue 17).

The stereo detector's box is the extent of its mask, whose edges the matcher does not place where
the car's silhouette is: block matching carries the car's disparity a few pixels past its edge
onto the background (most on the left edge, where the background is hidden from the right
camera), and the box's bottom is the image row of the cluster's footprint, which stereo noise
spreads towards the camera. Measured on rendered learning scenes (docs/benchmarks.md, "The
detector on its own", fourth round): the boxes are 6-11 % wider than the label boxes, their left
edge 4-5 px too far left at every depth. The CNN, trained on label boxes, reads a car in a box
too wide as a larger car, and the keypoint and wireframe terms then pull it towards the camera:
with the label's 2D box in place of the detector's (and the detector's own mask), the moderate
cars beyond 30 m of the learning scenes were placed within 0.75 m for 50 % instead of 30 %.

The correction moves each edge ``k`` of the box (x1, y1, x2, y2) by ``delta_k(Z)`` pixels, with
``Z`` the cluster's median depth: a table of the median offsets ``label edge - detector edge``
over equally filled depth bins of the detections matched to a labelled vehicle (2D IoU >= 0.5) on
rendered scenes of the learning split only (``experiments/learn_box_correction.py``), linearly
interpolated between the bins' median depths and held constant beyond the first and last. A
table, not a formula: the left edge's offset is nearly constant in pixels (the matcher), the
bottom's falls from about 11 px at 7 m to 2 px at 35 m (the footprint's spread), and a line in
``1/Z`` or in the box height fitted both worse on the learning scenes' check frames (median IoU
0.88 against 0.90). The mask is left as it is: it selects the vehicle's stereo points, which lie
at the vehicle's depth also where the box is too wide.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.detect.detection import Detection
from vehrecon_jax.errors import InputError

#: Edges of a box, in the order of its coordinates.
EDGES = ("x1", "y1", "x2", "y2")
FORMAT = "vehrecon-box-correction"


@dataclasses.dataclass(frozen=True)
class BoxCorrection:
    """Attributes:
    depth_knots_m: (K,) increasing depths [m] of the table's rows.
    offsets_px: (K, 4) offsets of the edges (x1, y1, x2, y2) at those depths, pixels.
    provenance: where it was learned (data, rules, counts), for people.
    """

    depth_knots_m: tuple[float, ...]
    offsets_px: tuple[tuple[float, float, float, float], ...]
    provenance: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self):
        knots = np.asarray(self.depth_knots_m, np.float64)
        table = np.asarray(self.offsets_px, np.float64)
        if knots.ndim != 1 or len(knots) < 1 or table.shape != (len(knots), 4):
            raise ValueError("need K >= 1 depth knots and a (K, 4) offset table")
        if not (np.all(np.isfinite(knots)) and np.all(np.isfinite(table))):
            raise ValueError("depth knots and offsets must be finite")
        if np.any(np.diff(knots) <= 0):
            raise ValueError("depth knots must increase")

    def offsets(self, depth_m: float) -> np.ndarray:
        """``delta_k(Z)`` (4,) in pixels for a vehicle at ``depth_m``."""
        table = np.asarray(self.offsets_px, np.float64)
        return np.array([np.interp(depth_m, self.depth_knots_m, table[:, k]) for k in range(4)])


def correct_box(box, depth_m: float, correction: BoxCorrection, image_shape):
    """The corrected box, clipped to the image. An edge on the image's border (within a pixel)
    stays: the vehicle is cut off there, and the learned offsets are those of whole silhouettes.
    The original box when the correction would leave less than 2 px of width or height (it
    never empties a detection)."""
    height, width = image_shape
    box = np.asarray(box, np.float64)
    limit = np.array([width - 1.0, height - 1.0, width - 1.0, height - 1.0])
    on_border = np.array(
        [box[0] <= 1.0, box[1] <= 1.0, box[2] >= limit[2] - 1.0, box[3] >= limit[3] - 1.0]
    )
    moved = np.where(on_border, box, box + correction.offsets(depth_m))
    moved = np.clip(moved, 0.0, limit)
    if moved[2] - moved[0] < 2.0 or moved[3] - moved[1] < 2.0:
        return tuple(float(v) for v in box)
    return tuple(float(v) for v in moved)


def correct_detections(
    detections: Sequence[Detection],
    correction: BoxCorrection,
    image_shape,
    depth_index: int,
) -> list[Detection]:
    """Every stereo detection with its box corrected at its cluster's median depth
    (``features[depth_index]``); detections without cluster features are left alone."""
    out = []
    for detection in detections:
        if len(detection.features) <= depth_index:
            out.append(detection)
            continue
        depth = float(detection.features[depth_index])
        box = correct_box(detection.box, depth, correction, image_shape)
        out.append(dataclasses.replace(detection, box=box))
    return out


def fit_box_correction(
    detection_boxes: np.ndarray,
    label_boxes: np.ndarray,
    depths_m: np.ndarray,
    n_bins: int = 5,
    provenance: dict | None = None,
) -> BoxCorrection:
    """The table of median offsets (label - detection) per edge over ``n_bins`` depth bins of
    equal counts, at the bins' median depths.

    Raises:
      ValueError: fewer than 10 pairs per bin, or arrays of different lengths.
    """
    detection_boxes = np.asarray(detection_boxes, np.float64).reshape(-1, 4)
    label_boxes = np.asarray(label_boxes, np.float64).reshape(-1, 4)
    depths_m = np.asarray(depths_m, np.float64).reshape(-1)
    n = len(detection_boxes)
    if not (len(label_boxes) == n == len(depths_m)):
        raise ValueError("detection boxes, label boxes and depths differ in number")
    if n < 10 * n_bins:
        raise ValueError(f"need at least {10 * n_bins} matched pairs for {n_bins} bins, got {n}")
    order = np.argsort(depths_m, kind="stable")
    knots, table = [], []
    for members in np.array_split(order, n_bins):
        knots.append(float(np.median(depths_m[members])))
        table.append(np.median(label_boxes[members] - detection_boxes[members], axis=0))
    knots = np.asarray(knots)
    keep = np.concatenate([[True], np.diff(knots) > 0])  # equal medians: keep the first
    return BoxCorrection(
        tuple(float(v) for v in knots[keep]),
        tuple(tuple(float(v) for v in row) for row in np.asarray(table)[keep]),
        dict(provenance or {}),
    )


def write_box_correction(path: str | Path, correction: BoxCorrection) -> None:
    """Writes the correction as JSON, atomically."""
    document = {
        "format": FORMAT,
        "version": 1,
        "edges": list(EDGES),
        "depth_knots_m": list(correction.depth_knots_m),
        "offsets_px": [list(row) for row in correction.offsets_px],
        "provenance": correction.provenance,
    }
    atomic_write_text(Path(path), json.dumps(document, indent=1) + "\n")


def read_box_correction(path: str | Path) -> BoxCorrection:
    """Reads a file of :func:`write_box_correction`.

    Raises:
      InputError: missing file, other format, or a table that is not K increasing finite depths
        with K rows of 4 finite offsets.
    """
    path = Path(path)
    try:
        document = json.loads(path.read_text())
    except FileNotFoundError:
        raise InputError(path, "box correction file not found") from None
    except json.JSONDecodeError as exc:
        raise InputError(path, f"not JSON ({exc})") from None
    if not isinstance(document, dict) or document.get("format") != FORMAT:
        raise InputError(path, f"not a {FORMAT} file")
    try:
        return BoxCorrection(
            tuple(float(v) for v in document["depth_knots_m"]),
            tuple(tuple(float(v) for v in row) for row in document["offsets_px"]),
            dict(document.get("provenance") or {}),
        )
    except (KeyError, TypeError, ValueError) as exc:
        raise InputError(path, f"bad box correction table ({exc})") from None
