"""Pictures of one rendered frame and its ground truth, for docs/synth/.

    .venv/bin/python experiments/synth_pictures.py --seed 7 --frame 4

Writes docs/synth/frame_overview.png: left and right image; left image with the label boxes
(colour = occlusion level 0 green, 1 yellow, 2 orange, 3 red) and the ground-truth keypoints of
the shape package's CAD annotation (if available); instance ids; part labels; ground-truth
disparity; the simulated Velodyne sweep projected into the left image (colour = depth).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2
import numpy as np
import trimesh

from vehrecon_jax.synth.frame import SynthConfig, make_frame
from vehrecon_jax.synth.labels import frame_labels
from vehrecon_jax.synth.vehicles import load_vehicle_library

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VEHRECON_SHARED", ROOT / ".." / "shared"))
LEVEL_COLOURS = ((0, 200, 0), (230, 220, 0), (255, 140, 0), (230, 0, 0))


def jet(values, valid, vmax):
    scaled = np.clip(np.where(valid, values, 0) / vmax * 255, 0, 255).astype(np.uint8)
    out = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_JET), cv2.COLOR_BGR2RGB)
    out[~valid] = 0
    return out


def caption(image, text):
    out = np.ascontiguousarray(image)
    cv2.putText(out, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 4, cv2.LINE_AA)
    cv2.putText(out, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--frame", type=int, default=4)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "synth" / "frame_overview.png")
    args = parser.parse_args()
    library = load_vehicle_library(
        [SHARED / "data" / "cad" / "apollocar3d", SHARED / "data" / "cad" / "gazebo"]
    )
    config = SynthConfig()
    frame = make_frame(np.random.default_rng([args.seed, args.frame]), library, config)
    labels, records = frame_labels(frame, config.intrinsics)
    rig = frame.rig

    boxes = frame.left.copy()
    for label in labels:
        x1, y1, x2, y2 = (int(round(v)) for v in label.bbox)
        cv2.rectangle(boxes, (x1, y1), (x2, y2), LEVEL_COLOURS[label.occluded], 2)
    try:
        from vehrecon_jax.shape.annotate import annotate_mesh
    except ImportError:
        annotate_mesh = None
    if annotate_mesh is not None:
        for vehicle in frame.vehicles:
            mesh = trimesh.Trimesh(vehicle.model.vertices, vehicle.model.faces, process=False)
            keypoints = annotate_mesh(mesh, vehicle.model.fine_type, vehicle.model.name).keypoints
            from vehrecon_jax.synth.frame import vehicle_vertices_in_camera

            in_c = vehicle_vertices_in_camera(frame.ground, vehicle.placement, keypoints)
            u = rig.fx * in_c[:, 0] / in_c[:, 2] + rig.cx
            v = rig.fy * in_c[:, 1] / in_c[:, 2] + rig.cy
            # visible: the rendered depth at the pixel is not in front of the keypoint
            for x, y, z in zip(u, v, in_c[:, 2], strict=True):
                col, row = int(round(x)), int(round(y))
                if 0 <= col < config.width and 0 <= row < config.height:
                    seen = frame.view_left.depth[row, col] > z - 0.15
                    cv2.circle(boxes, (col, row), 2, (255, 0, 255) if seen else (90, 0, 90), -1)

    rng = np.random.default_rng(0)
    palette = rng.integers(60, 255, size=(256, 3)).astype(np.uint8)
    palette[0] = 0
    instance = palette[frame.view_left.instance]
    parts = np.array(
        [[0, 0, 0], [200, 200, 200], [40, 90, 255], [255, 60, 60], [255, 230, 0]], np.uint8
    )[frame.view_left.part]
    depth = frame.view_left.depth
    disparity = jet(
        config.focal * rig.baseline / np.where(np.isfinite(depth), depth, 1.0),
        np.isfinite(depth),
        96.0,
    )
    lidar = (frame.left // 3).astype(np.uint8)
    cam = frame.calib.velodyne_to_cam0(frame.velodyne) + rig.offset
    front = cam[:, 2] > 1.0
    cam = cam[front]
    u = np.round(rig.fx * cam[:, 0] / cam[:, 2] + rig.cx).astype(int)
    v = np.round(rig.fy * cam[:, 1] / cam[:, 2] + rig.cy).astype(int)
    inside = (u >= 0) & (u < config.width) & (v >= 0) & (v < config.height)
    colours = jet(cam[inside, 2][None, :], np.ones((1, inside.sum()), bool), 45.0)[0]
    lidar[v[inside], u[inside]] = colours

    panel = np.concatenate(
        [
            np.concatenate(
                [caption(frame.left, "left (image_2)"), caption(frame.right, "right (image_3)")],
                axis=1,
            ),
            np.concatenate(
                [
                    caption(boxes, "label_2 boxes (occlusion level) + GT keypoints"),
                    caption(instance, "instance_2"),
                ],
                axis=1,
            ),
            np.concatenate(
                [
                    caption(parts, "parts_2: body/window/wheel/light"),
                    caption(disparity, "disp_occ_0 (ground truth)"),
                ],
                axis=1,
            ),
            np.concatenate(
                [
                    caption(lidar, "velodyne sweep in image_2 (colour = depth)"),
                    np.zeros_like(frame.left),
                ],
                axis=1,
            ),
        ],
        axis=0,
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    small = cv2.resize(
        panel, (panel.shape[1] // 2 * 2 // 2, panel.shape[0] // 2), interpolation=cv2.INTER_AREA
    )
    cv2.imwrite(str(args.out), cv2.cvtColor(small, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.out} ({len(frame.vehicles)} vehicles, {len(labels)} labels)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
