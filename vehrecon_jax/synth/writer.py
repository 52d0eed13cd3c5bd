"""Writes rendered frames in the KITTI object layout, plus ground-truth extras in their own folders.

``OUT/training/``:

- ``image_2/ID.png``, ``image_3/ID.png``: left / right 8-bit RGB images.
- ``calib/ID.txt``: P0-P3, R0_rect, Tr_velo_to_cam, Tr_imu_to_velo (object-calib form).
- ``label_2/ID.txt``: one KITTI row per visible vehicle (see :mod:`vehrecon_jax.synth.labels`).
- ``velodyne/ID.bin``: the simulated sweep, float32 (N, 4), LiDAR frame.

Extras (not part of KITTI; names chosen not to clash with it):

- ``disp_occ_0/ID.png``: ground-truth disparity of the left image, KITTI stereo-2015 16-bit PNG
  (``d = value / 256``, 0 = no surface, i.e. sky); defined at every rendered pixel, occluded in the
  right view or not, as KITTI's ``disp_occ``.
- ``instance_2/ID.png``, ``instance_3/ID.png``: 8-bit instance ids (0 background, k = vehicle k)
  of the left and right view.
- ``parts_2/ID.png``: 8-bit part labels of the left view (0 none, 1 body, 2 window, 3 wheel,
  4 light).
- ``faces_2/ID.png``: 16-bit index + 1 of the visible face within its vehicle's mesh (0 elsewhere).
- ``planes/ID.txt``: the road plane in camera-0 coordinates, in the KITTI planes format.
- ``vehicles/ID.json``: per vehicle its instance id, label row (or null), CAD model name, source
  file and type, state (t, theta in G), label pose, visibility figures and, where the shape
  model's CAD annotation is available, its keypoints in V (``keypoints_v``) and in camera 0
  (``keypoints_cam0``), in the shape topology's keypoint order.

Every file is written atomically (temporary name + rename).
"""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.data.atomic import atomic_write_bytes, atomic_write_text
from vehrecon_jax.data.kitti import (
    write_calib,
    write_disparity_png,
    write_image,
    write_labels,
    write_velodyne,
)
from vehrecon_jax.render.rasterizer import Intrinsics
from vehrecon_jax.synth.frame import vehicle_vertices_in_camera

FOLDERS = (
    "image_2",
    "image_3",
    "calib",
    "label_2",
    "velodyne",
    "disp_occ_0",
    "instance_2",
    "instance_3",
    "parts_2",
    "faces_2",
    "planes",
    "vehicles",
)


def _write_png(path: Path, image: np.ndarray) -> None:
    ok, encoded = cv2.imencode(".png", image, [cv2.IMWRITE_PNG_COMPRESSION, 1])
    if not ok:
        raise RuntimeError(f"{path}: PNG encoding failed")
    atomic_write_bytes(path, encoded.tobytes())


def make_folders(root: Path) -> Path:
    training = Path(root) / "training"
    for name in FOLDERS:
        (training / name).mkdir(parents=True, exist_ok=True)
    return training


def write_frame(
    training: Path, frame_id: str, frame, labels, records, intrinsics: Intrinsics, keypoints_of=None
) -> None:
    """Writes one :class:`~vehrecon_jax.synth.frame.SynthFrame` with its labels.

    Args:
      keypoints_of: optional callable VehicleModel -> (K, 3) keypoints in V (or None).
    """
    write_image(training / "image_2" / f"{frame_id}.png", frame.left)
    write_image(training / "image_3" / f"{frame_id}.png", frame.right)
    write_calib(training / "calib" / f"{frame_id}.txt", frame.calib)
    write_labels(training / "label_2" / f"{frame_id}.txt", labels)
    if frame.velodyne is not None:
        write_velodyne(training / "velodyne" / f"{frame_id}.bin", frame.velodyne)
    depth = frame.view_left.depth
    disparity = np.where(np.isfinite(depth), intrinsics.fx * frame.rig.baseline / depth, 0.0)
    write_disparity_png(training / "disp_occ_0" / f"{frame_id}.png", disparity)
    if len(frame.vehicles) > 255:
        raise ValueError("at most 255 vehicles per frame fit the 8-bit instance images")
    _write_png(
        training / "instance_2" / f"{frame_id}.png", frame.view_left.instance.astype(np.uint8)
    )
    _write_png(
        training / "instance_3" / f"{frame_id}.png", frame.view_right.instance.astype(np.uint8)
    )
    _write_png(training / "parts_2" / f"{frame_id}.png", frame.view_left.part)
    # face index within its own vehicle mesh: packed face id minus the mesh's first face
    face = frame.view_left.face
    local_face = np.zeros(face.shape, dtype=np.uint16)
    inst = frame.view_left.instance
    first_face = vehicle_face_offsets(frame)
    for index in range(len(frame.vehicles)):
        mask = inst == index + 1
        local_face[mask] = (face[mask] - first_face[index] + 1).astype(np.uint16)
    _write_png(training / "faces_2" / f"{frame_id}.png", local_face)
    # planes: n . X_cam0 + d' = 0 with X_C = X_cam0 + offset => d' = d + n . offset
    normal = np.asarray(frame.plane.normal, dtype=np.float64)
    d_cam0 = float(frame.plane.offset + normal @ np.asarray(frame.rig.offset))
    atomic_write_text(
        training / "planes" / f"{frame_id}.txt",
        "# Matrix\nWIDTH 4\nHEIGHT 1\n" + " ".join(f"{v:.6e}" for v in (*normal, d_cam0)) + "\n",
    )
    vehicles = []
    for index, (vehicle, (vis, row, location, rotation_y, alpha)) in enumerate(
        zip(frame.vehicles, records, strict=True)
    ):
        length, width, height = vehicle.model.dimensions
        entry = {
            "instance": index + 1,
            "label_row": row,
            "cad_model": vehicle.model.name,
            "cad_source": vehicle.model.source,
            "type": vehicle.model.fine_type,
            "kitti_type": vehicle.model.kitti_type,
            "role": vehicle.placement.role,
            "translation_g": list(vehicle.placement.translation),
            "heading_g": vehicle.placement.heading,
            "dimensions_lwh": [length, width, height],
            "location_cam0": [float(x) for x in location],
            "rotation_y": rotation_y,
            "alpha": alpha,
            "paint_rgb_linear": list(vehicle.paint),
            "visible_pixels": vis.visible_pixels,
            "projected_pixels": vis.projected_pixels,
            "occluded_fraction": vis.occluded_fraction,
            "truncation": vis.truncation,
            "occlusion_level": vis.occlusion_level,
            "bbox_visible": list(vis.bbox) if vis.bbox else None,
        }
        keypoints = keypoints_of(vehicle.model) if keypoints_of is not None else None
        if keypoints is not None:
            keypoints = np.asarray(keypoints, dtype=float)
            entry["keypoints_v"] = keypoints.round(5).tolist()
            in_c = vehicle_vertices_in_camera(frame.ground, vehicle.placement, keypoints)
            entry["keypoints_cam0"] = (in_c - np.asarray(frame.rig.offset)).round(5).tolist()
        vehicles.append(entry)
    document = {
        "frame": frame_id,
        "ground_plane_c": {"normal": normal.tolist(), "offset": float(frame.plane.offset)},
        "ground_frame_c": {
            "rotation": np.asarray(frame.ground.rotation).tolist(),
            "origin": np.asarray(frame.ground.origin).tolist(),
        },
        "street": {k: float(v) for k, v in vars(frame.street).items()},
        "vehicles": vehicles,
    }
    atomic_write_text(training / "vehicles" / f"{frame_id}.json", json.dumps(document, indent=1))


def vehicle_face_offsets(frame) -> list[int]:
    """Index of each vehicle's first face in the packed scene (vehicles are the last meshes)."""
    total = len(frame.packed.faces)
    sizes = [len(v.model.faces) for v in frame.vehicles]
    start = total - sum(sizes)
    offsets = []
    for size in sizes:
        offsets.append(start)
        start += size
    return offsets
