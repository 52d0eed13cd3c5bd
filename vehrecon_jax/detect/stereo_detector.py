"""A vehicle detector that needs no learned weights: ground removal and bird's-eye clustering.

The paper detects with a pretrained Mask R-CNN, which cannot be had on these machines; this
detector stands in for it (an external Mask R-CNN's output can still be read, see
:mod:`~vehrecon_jax.detect.detections_file`). It uses only the scene layout:

1. Object points: points of class OBJECT (:mod:`~vehrecon_jax.stereo.ground_plane`) whose height
   above the road lies in ``[min_object_height_m, max_object_height_m]`` -- above the wheels'
   contact region, below roofs of vans -- and nearer than ``max_depth_m``.
2. Bird's-eye occupancy: the points' G coordinates in cells of ``bev_cell_m``; a cell with at
   least ``min_cell_points`` points is occupied. Components (``scipy.ndimage.label``) are found
   on the occupancy dilated by one cell, which bridges the one-cell gaps that pixel sampling
   leaves in surfaces seen at grazing angles (a closing would erode such one-cell-wide lines
   away); each point takes the component of its own, undilated cell.
   Optionally (``structure_height_m`` finite; off by default) cells where at least
   ``structure_min_fraction`` of the object points (any height), and at least
   ``min_cell_points`` of them, lie higher than ``structure_height_m`` are structure -- walls,
   hedges, trunks, poles -- and are not occupied, so a car parked against a wall is not
   clustered with it (a wall so near that its top leaves the image still joins the car).
3. Splitting: vehicles parked in a row along a curb touch in the bird's-eye view once stereo
   noise smears their ends. A cluster longer than ``split_length_m`` is cut where the profile of
   its points along its main axis (0.2 m bins, 3-bin smoothing) has its deepest minimum, provided
   that minimum is below ``split_valley_ratio`` times the lower of the two peaks beside it and
   each part is at least ``min_length_m`` long; parts are split again (up to 3 levels).
   Optionally (``split_width_m`` finite) a cluster whose footprint is wider than that (two cars
   side by side) is cut the same way across, along whichever principal axis gives the more even
   cut, on the unsmoothed profile (the gap between them can be a single empty bin).
4. Vehicle-size test per cluster: the minimum-area rectangle of its cells (OpenCV
   ``minAreaRect``) must be ``min_length_m <= length <= max_length_m`` and
   ``width <= max_width_m``; the 95th percentile of the points' heights (the roof) must lie in
   ``[min_top_m, max_top_m]``; at least ``min_cluster_points`` points. Walls and hedges fail on
   length, poles and pedestrians on length and roof, trees on roof (canopies lie above the
   height band, trunks are thin).
   Finally the box must have a vehicle's size at the cluster's median depth Z: width
   ``(x2 - x1) Z / f_x >= min_box_width_m`` and height ``(y2 - y1) Z / f_y <= max_box_height_m``:
   poles and signs, smeared in depth into a car-long footprint, are thin and tall in the image,
   while a parked car seen along its side at a grazing angle is thin but low.
5. Mask and box: the pixels of every OBJECT point (any height up to the scene's
   ``object_max_height_m``) whose bird's-eye cell is one of the cluster's cells -- this brings
   back the wheels and lower body below the height band of step 1 -- closed and hole-filled in
   the image (stereo leaves holes in windows and textureless paint); with ``mask_top_margin_m``
   finite only points up to the cluster's top plus that margin (a canopy or wall above the car
   would stretch its box beyond a car's height); the box is the mask's
   extent, its bottom lowered to the image row where the cluster's footprint meets the road.

The score is ``1 - exp(-n / (4 min_cluster_points))`` of the cluster's point count ``n``: a
heuristic that ranks well-observed (near, large) vehicles first, not a calibrated probability.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy import ndimage

from vehrecon_jax.config import DetectConfig
from vehrecon_jax.detect.detection import Detection, mask_box
from vehrecon_jax.geometry.camera import StereoRig
from vehrecon_jax.stereo.ground_plane import OBJECT

DEFAULT_DETECT = DetectConfig()  # frozen, so a shared default is safe

#: What the detector records of each kept cluster (``Detection.features``, in this order): the
#: footprint's length and width [m], the points' height percentiles 5 / 50 / 95 above the road
#: [m], log10 of the point count, the median depth [m], the box's width and height at that depth
#: [m], and the fraction of the box's pixels in the mask.
CLUSTER_FEATURES = (
    "length_m",
    "width_m",
    "height_p05_m",
    "height_p50_m",
    "height_p95_m",
    "log10_points",
    "median_depth_m",
    "box_width_m",
    "box_height_m",
    "mask_fill",
)


def _footprint(cells: np.ndarray, cell_m: float) -> tuple[float, float]:
    """(length, width) of the minimum-area rectangle around the cells (each a full square)."""
    corners = np.concatenate([cells + offset for offset in ((0, 0), (0, 1), (1, 0), (1, 1))])
    (_, _), (a, b), _ = cv2.minAreaRect(corners.astype(np.float32))
    return max(a, b) * cell_m, min(a, b) * cell_m


def _axes(xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(main, minor) axis of the points' spread in the ground plane."""
    centred = xy - xy.mean(axis=0)
    _, vectors = np.linalg.eigh(centred.T @ centred)
    return vectors[:, -1], vectors[:, 0]


def _valley_cut(along: np.ndarray, members: np.ndarray, config: DetectConfig, smooth_bins: int):
    """The two parts of ``members`` either side of the deepest valley of their profile
    ``along`` one axis (0.2 m bins, a running mean of ``smooth_bins``), or None when no valley
    is deep enough (step 3 of the module doc)."""
    start, stop = along.min(), along.max()
    bin_m = 0.2
    n_bins = int(np.ceil((stop - start) / bin_m)) + 1
    profile = np.bincount(((along - start) / bin_m).astype(np.int64), minlength=n_bins)
    smooth = np.convolve(profile, np.ones(smooth_bins) / smooth_bins, mode="same")
    margin = int(np.ceil(config.min_length_m / bin_m))
    if n_bins <= 2 * margin:
        return None
    interior = np.arange(margin, n_bins - margin)
    cut = interior[np.argmin(smooth[interior])]
    peak = min(smooth[:cut].max(), smooth[cut + 1 :].max())
    if smooth[cut] >= config.split_valley_ratio * peak:
        return None
    position = start + (cut + 0.5) * bin_m
    return members[along < position], members[along >= position]


def _split_cluster(
    xy: np.ndarray, cell: np.ndarray, members: np.ndarray, config: DetectConfig, depth: int
):
    """Recursively cuts a too-long (or too-wide) cluster at its deepest valley (step 3);
    ``cell`` are the points' bird's-eye cells, on which step 4 measures the footprint too."""
    if depth == 0 or members.size < 2 * config.min_cluster_points:
        return [members]
    main, minor = _axes(xy[members])
    along = xy[members] @ main
    parts = None
    if along.max() - along.min() > config.split_length_m:
        parts = _valley_cut(along, members, config, smooth_bins=3)
    if (
        parts is None
        and np.isfinite(config.split_width_m)
        and _footprint(np.unique(cell[members], axis=0), config.bev_cell_m)[1]
        > config.split_width_m
    ):
        # wider than any car: two side by side. Their gap can be one empty bin (the bridging
        # joins gaps of up to two cells), which a running mean would fill, so this cut reads the
        # unsmoothed profile, along whichever axis cuts more evenly
        cuts = [_valley_cut(xy[members] @ axis, members, config, 1) for axis in (main, minor)]
        cuts = [c for c in cuts if c is not None]
        if cuts:
            parts = max(cuts, key=lambda c: min(c[0].size, c[1].size))
    if parts is None:
        return [members]
    return [piece for part in parts for piece in _split_cluster(xy, cell, part, config, depth - 1)]


def detect_vehicles(
    layout, rig: StereoRig, config: DetectConfig = DEFAULT_DETECT
) -> list[Detection]:
    """Vehicle detections of a frame from its scene layout
    (:class:`~vehrecon_jax.stereo.scene_layout.SceneLayout`).

    Returns:
      Detections sorted by decreasing score; an empty list when nothing of vehicle size is seen.
    """
    cloud, ground, frame = layout.cloud, layout.ground, layout.frame
    height = ground.height
    keep = (
        (ground.labels == OBJECT)
        & (height >= config.min_object_height_m)
        & (height <= config.max_object_height_m)
        & (cloud.points[:, 2] <= config.max_depth_m)
    )
    indices = np.flatnonzero(keep)
    if indices.size == 0:
        return []
    xy = frame.to_ground(cloud.points[indices].astype(np.float64))[:, :2]
    origin = xy.min(axis=0)
    cell = np.floor((xy - origin) / config.bev_cell_m).astype(np.int64)
    shape = tuple(cell.max(axis=0) + 1)
    counts = np.zeros(shape, dtype=np.int32)
    np.add.at(counts, (cell[:, 0], cell[:, 1]), 1)
    occupied = counts >= config.min_cell_points
    image_shape = cloud.image_shape
    # every object point (all heights) in the same bird's-eye grid, for the masks of step 5
    all_objects = np.flatnonzero(
        (ground.labels == OBJECT) & (cloud.points[:, 2] <= config.max_depth_m)
    )
    all_cell = np.floor(
        (frame.to_ground(cloud.points[all_objects].astype(np.float64))[:, :2] - origin)
        / config.bev_cell_m
    ).astype(np.int64)
    in_grid = np.all((all_cell >= 0) & (all_cell < np.array(shape)), axis=1)
    all_objects, all_cell = all_objects[in_grid], all_cell[in_grid]
    if np.isfinite(config.structure_height_m):
        # step 2a: cells reaching above any vehicle's roof are walls, trunks or poles
        high = height[all_objects] > config.structure_height_m
        structure = np.zeros(shape, dtype=np.int32)
        np.add.at(structure, (all_cell[high, 0], all_cell[high, 1]), 1)
        column = np.zeros(shape, dtype=np.int32)
        np.add.at(column, (all_cell[:, 0], all_cell[:, 1]), 1)
        occupied &= ~(
            (structure >= config.min_cell_points)
            & (structure >= config.structure_min_fraction * column)
        )
    bridged = ndimage.binary_dilation(occupied, structure=np.ones((3, 3), dtype=bool))
    components, n_components = ndimage.label(bridged, structure=np.ones((3, 3), dtype=bool))
    point_component = components[cell[:, 0], cell[:, 1]]
    point_component[~occupied[cell[:, 0], cell[:, 1]]] = 0  # points of sparse cells: noise
    clusters = []
    for label in range(1, n_components + 1):
        members = np.flatnonzero(point_component == label)
        if members.size >= config.min_cluster_points:
            clusters.extend(_split_cluster(xy, cell, members, config, depth=3))
    detections = []
    for members in clusters:
        if members.size < config.min_cluster_points:
            continue
        length, width = _footprint(np.unique(cell[members], axis=0), config.bev_cell_m)
        top = float(np.percentile(height[indices[members]], 95))
        if not (
            config.min_length_m <= length <= config.max_length_m and width <= config.max_width_m
        ):
            continue
        if not config.min_top_m <= top <= config.max_top_m:
            continue
        footprint = np.zeros(shape, dtype=bool)
        footprint[cell[members, 0], cell[members, 1]] = True
        mask_points = all_objects[footprint[all_cell[:, 0], all_cell[:, 1]]]
        if np.isfinite(config.mask_top_margin_m):
            # a canopy or wall above the cluster's cells is not part of the vehicle's mask
            mask_points = mask_points[height[mask_points] <= top + config.mask_top_margin_m]
        heights = np.percentile(height[indices[members]], [5, 50, 95])
        detection = _detection_of_cluster(
            cloud,
            frame,
            rig,
            indices[members],
            mask_points,
            image_shape,
            config,
            (length, width, *map(float, heights)),
        )
        if detection is not None:
            detections.append(detection)
    return sorted(detections, key=lambda det: -det.score)


def _detection_of_cluster(
    cloud, frame, rig, members, mask_points, image_shape, config, shape_features
) -> Detection | None:
    pixels = cloud.pixels[np.union1d(members, mask_points)]
    mask = np.zeros(image_shape, dtype=np.uint8)
    mask[pixels[:, 1], pixels[:, 0]] = 1
    # close gaps of the stereo holes, in proportion to the vehicle's size in the image
    median_depth = float(np.median(cloud.points[members, 2]))
    radius = int(np.clip(0.15 * rig.fx / max(median_depth, 1.0), 2, 15))
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, kernel)
    mask = ndimage.binary_fill_holes(mask.astype(bool))
    box = mask_box(mask)
    if box is None:
        return None
    # foot of the cluster on the road: project the points' ground feet, take a robust lowest row
    points_g = frame.to_ground(cloud.points[members].astype(np.float64))
    points_g[:, 2] = 0.0
    feet_c = frame.to_camera(points_g)
    # v = f_y Y / Z + c_y (geometry.camera.project, in NumPy: no jit compile per cluster size)
    feet_v = rig.fy * feet_c[:, 1] / np.maximum(feet_c[:, 2], 1e-6) + rig.cy
    bottom = min(float(np.percentile(feet_v, 98)), image_shape[0] - 1.0)
    x1, y1, x2, y2 = box
    box = (x1, y1, x2, max(y2, bottom))
    if box[3] - box[1] < config.min_box_height_px or box[2] <= box[0]:
        return None
    if (box[2] - box[0]) * median_depth / rig.fx < config.min_box_width_m:
        return None
    if (box[3] - box[1]) * median_depth / rig.fy > config.max_box_height_m:
        return None
    score = float(1.0 - np.exp(-members.size / (4.0 * config.min_cluster_points)))
    box_w, box_h = box[2] - box[0], box[3] - box[1]
    features = (
        *shape_features,
        float(np.log10(members.size)),
        median_depth,
        box_w * median_depth / rig.fx,
        box_h * median_depth / rig.fy,
        float(mask.sum()) / max((box_w + 1) * (box_h + 1), 1.0),
    )
    return Detection(
        box=box, mask=mask, score=score, label="Car", source="stereo", features=features
    )
