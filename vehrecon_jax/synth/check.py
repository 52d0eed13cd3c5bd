"""Checks of a rendered KITTI-layout folder, independent of the renderer that wrote it.

- Format: every frame loads with :class:`vehrecon_jax.data.kitti.KittiDataset` (images, calib,
  labels, velodyne); every label row has 15 fields, a known type, its box inside the image,
  ``alpha = rotation_y - atan2(x, z)`` (wrapped) to the file's two decimals, truncation in [0, 1]
  and occlusion in 0..3.
- Boxes: each label box equals the bounding box of its instance mask (``instance_2``).
- Exactness: each vehicle's CAD mesh, placed by the pose written in ``vehicles/ID.json`` (state in
  G and the ground frame in C) and seen through the calib's P2, is *ray cast* (trimesh, one ray
  through every pixel centre of the region) -- no code shared with the rasteriser -- and the
  silhouette is compared with the instance mask (IoU).
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.geometry.label_pose import alpha_from_rotation_y, wrap_angle_np

LABEL_TYPES = ("Car", "Van", "Truck")


@dataclasses.dataclass
class CheckReport:
    frames: int = 0
    labels: int = 0
    problems: list[str] = dataclasses.field(default_factory=list)
    iou: list[tuple[str, int, float, float]] = dataclasses.field(default_factory=list)
    # (frame, instance, occluded fraction, IoU)

    @property
    def ok(self) -> bool:
        return not self.problems


def ray_cast_silhouette(vertices_c, faces, calib, region) -> np.ndarray:
    """Boolean mask of pixel centres in ``region`` = (x1, y1, x2, y2) whose ray from the left
    camera centre hits the mesh (vertices in C)."""
    import trimesh

    rig = calib.rig
    x1, y1, x2, y2 = region
    cols, rows = np.meshgrid(np.arange(x1, x2 + 1), np.arange(y1, y2 + 1))
    directions = np.stack(
        [(cols - rig.cx) / rig.fx, (rows - rig.cy) / rig.fy, np.ones(cols.shape)], axis=-1
    ).reshape(-1, 3)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    mesh = trimesh.Trimesh(vertices_c, faces, process=False)
    hits = mesh.ray.intersects_any(np.zeros_like(directions), directions)
    return hits.reshape(cols.shape)


def vehicle_vertices(entry: dict, document: dict, vertices_v: np.ndarray) -> np.ndarray:
    """V -> C from the JSON record: ``X_C = R_GC (R_z(theta) X_V + t) + o``."""
    theta = entry["heading_g"]
    c, s = np.cos(theta), np.sin(theta)
    rz = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    x_g = vertices_v @ rz.T + np.array([*entry["translation_g"], 0.0])
    rotation = np.asarray(document["ground_frame_c"]["rotation"])
    origin = np.asarray(document["ground_frame_c"]["origin"])
    return x_g @ rotation.T + origin


def check_dataset(
    root: str | Path,
    meshes: dict[str, tuple[np.ndarray, np.ndarray]] | None = None,
    iou_max_occlusion: float = 0.0,
    iou_max_pixels: int = 40000,
) -> CheckReport:
    """Runs the checks; ``meshes`` maps CAD model names to (vertices in V, faces) for the
    exactness check (skipped when None). IoU is computed for vehicles whose occluded fraction is
    at most ``iou_max_occlusion``, not truncated, and whose mask has at most ``iou_max_pixels``
    pixels (ray casting cost)."""
    dataset = KittiDataset(root)
    report = CheckReport()
    for frame in dataset.frames():
        report.frames += 1
        left, right = frame.load_stereo()
        calib = frame.load_calib()
        labels = frame.load_labels()
        if frame.has_velodyne:
            velodyne = frame.load_velodyne()
            if velodyne.shape[0] == 0:
                report.problems.append(f"{frame.id}: empty velodyne sweep")
        height, width = left.shape[:2]
        raw = (frame.root / "label_2" / f"{frame.id}.txt").read_text().splitlines()
        instance = cv2.imread(str(frame.path("instance_2", ".png")), cv2.IMREAD_UNCHANGED)
        document = json.loads(frame.path("vehicles", ".json").read_text())
        for number, (line, label) in enumerate(zip(raw, labels, strict=True)):
            report.labels += 1
            where = f"{frame.id}:{number + 1}"
            if len(line.split()) != 15:
                report.problems.append(f"{where}: {len(line.split())} fields")
            if label.type not in LABEL_TYPES:
                report.problems.append(f"{where}: type {label.type}")
            x1, y1, x2, y2 = label.bbox
            if not (0 <= x1 <= x2 <= width - 1 and 0 <= y1 <= y2 <= height - 1):
                report.problems.append(f"{where}: box {label.bbox} outside {width}x{height}")
            alpha = float(alpha_from_rotation_y(label.rotation_y, np.array(label.location)))
            if abs(float(wrap_angle_np(alpha - label.alpha))) > 0.011:
                report.problems.append(f"{where}: alpha {label.alpha} but expected {alpha:.3f}")
            if not 0 <= label.truncated <= 1 or label.occluded not in (0, 1, 2, 3):
                report.problems.append(f"{where}: truncation/occlusion out of range")
        for entry in document["vehicles"]:
            mask = instance == entry["instance"]
            row = entry["label_row"]
            if row is None:
                continue
            rows, cols = np.flatnonzero(mask.any(axis=1)), np.flatnonzero(mask.any(axis=0))
            box = (cols[0], rows[0], cols[-1], rows[-1])
            if not np.allclose(box, labels[row].bbox, atol=0.006):
                report.problems.append(f"{frame.id}: label {row} box {labels[row].bbox} != {box}")
            # the label's location is the vehicle's bottom centre, in camera 0
            rotation = np.asarray(document["ground_frame_c"]["rotation"])
            origin = np.asarray(document["ground_frame_c"]["origin"])
            bottom = rotation @ np.array([*entry["translation_g"], 0.0]) + origin
            if not np.allclose(bottom - calib.rig.offset, labels[row].location, atol=0.006):
                report.problems.append(f"{frame.id}: label {row} location != vehicle pose")
            if meshes is None or entry["cad_model"] not in meshes:
                continue
            if entry["occluded_fraction"] > iou_max_occlusion or entry["truncation"] > 0:
                continue
            if mask.sum() > iou_max_pixels:
                continue
            vertices_v, faces = meshes[entry["cad_model"]]
            vertices_c = vehicle_vertices(entry, document, vertices_v)
            region = (
                max(box[0] - 3, 0),
                max(box[1] - 3, 0),
                min(box[2] + 3, width - 1),
                min(box[3] + 3, height - 1),
            )
            cast = ray_cast_silhouette(vertices_c, faces, calib, region)
            ours = mask[region[1] : region[3] + 1, region[0] : region[2] + 1]
            iou = float((cast & ours).sum() / max((cast | ours).sum(), 1))
            report.iou.append((frame.id, entry["instance"], entry["occluded_fraction"], iou))
    return report
