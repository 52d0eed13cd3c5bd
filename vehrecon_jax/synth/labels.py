"""KITTI labels of a rendered frame, computed from the rendered visibility.

Per vehicle k (left view):

- 2D box: the bounding box of its visible instance mask, ``(min col, min row, max col, max row)``
  (pixel centres, as KITTI's integer-valued boxes).
- truncation: ``1 - area(H ∩ I) / area(H)``, H the convex hull of the mesh's projected vertices
  and I the image rectangle: the share of the projected vehicle outside the image.
- occlusion: ``o = 1 - |visible mask| / |full projection inside the image|`` (the full projection
  is the rasteriser's per-instance coverage ignoring other geometry); level 0 if ``o < 0.05``,
  1 if ``o < 0.4``, 2 if ``o < 0.8``, else 3 (KITTI: fully visible / partly / largely occluded /
  unknown).
- dimensions ``(h, w, l)`` of the mesh's box in V, location = the bottom centre in camera 0 and
  ``rotation_y``, ``alpha`` from the state by
  :func:`vehrecon_jax.geometry.label_pose.state_to_label_pose` (exact, consistent alpha).

A vehicle with fewer than ``min_pixels`` visible pixels gets no label row (it is still listed in
the frame's vehicle extras).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from vehrecon_jax.data.kitti import Label
from vehrecon_jax.geometry.label_pose import state_to_label_pose
from vehrecon_jax.render.rasterizer import project_points

OCCLUSION_THRESHOLDS = (0.05, 0.4, 0.8)


@dataclasses.dataclass(frozen=True)
class VehicleVisibility:
    visible_pixels: int
    projected_pixels: int  # full projection inside the image
    occluded_fraction: float
    truncation: float
    occlusion_level: int
    bbox: tuple[float, float, float, float] | None


def occlusion_level(occluded_fraction: float) -> int:
    return int(np.searchsorted(OCCLUSION_THRESHOLDS, occluded_fraction, side="right"))


def truncation_of(vertices_c: np.ndarray, intrinsics) -> float:
    """Share of the projected convex hull outside the image rectangle."""
    uv = project_points(vertices_c, intrinsics).astype(np.float32)
    hull = cv2.convexHull(uv.reshape(-1, 1, 2))
    area = float(cv2.contourArea(hull))
    if area <= 0:
        return 1.0
    w, h = intrinsics.width, intrinsics.height
    image = np.array(
        [[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]], dtype=np.float32
    ).reshape(-1, 1, 2)
    inside, _ = cv2.intersectConvexConvex(hull, image)
    share = 1.0 - inside / area
    # below 1e-4 is the float32 polygon clipping's rounding, not truncation
    return float(np.clip(share, 0.0, 1.0)) if share > 1e-4 else 0.0


def visibility(instance: np.ndarray, coverage: np.ndarray, index: int, vertices_c, intrinsics):
    """Visibility figures of vehicle ``index`` (0-based; instance id index + 1)."""
    mask = instance == index + 1
    visible = int(mask.sum())
    projected = int(coverage[index].sum())
    occluded = 1.0 - visible / projected if projected else 1.0
    bbox = None
    if visible:
        rows = np.flatnonzero(mask.any(axis=1))
        cols = np.flatnonzero(mask.any(axis=0))
        bbox = (float(cols[0]), float(rows[0]), float(cols[-1]), float(rows[-1]))
    return VehicleVisibility(
        visible,
        projected,
        float(occluded),
        truncation_of(vertices_c, intrinsics),
        occlusion_level(occluded),
        bbox,
    )


def frame_labels(frame, intrinsics, min_pixels: int = 20):
    """(labels, per-vehicle (visibility, label index or None)) of a :class:`SynthFrame`."""
    labels: list[Label] = []
    records = []
    for index, vehicle in enumerate(frame.vehicles):
        vis = visibility(
            frame.view_left.instance,
            frame.view_left.coverage,
            index,
            vehicle.vertices_c,
            intrinsics,
        )
        location, rotation_y, alpha = state_to_label_pose(
            frame.ground,
            frame.rig,
            np.asarray(vehicle.placement.translation),
            vehicle.placement.heading,
        )
        length, width, height = vehicle.model.dimensions
        row = None
        if vis.visible_pixels >= min_pixels and vis.bbox is not None:
            row = len(labels)
            labels.append(
                Label(
                    type=vehicle.model.kitti_type,
                    truncated=round(vis.truncation, 2),
                    occluded=vis.occlusion_level,
                    alpha=alpha,
                    bbox=vis.bbox,
                    dimensions=(height, width, length),
                    location=tuple(float(x) for x in location),
                    rotation_y=rotation_y,
                )
            )
        records.append((vis, row, location, rotation_y, alpha))
    return labels, records
