"""Qualitative figure of the CNN (like the paper's): keypoint and wireframe heatmaps on crops.

Usage::

    .venv/bin/python experiments/cnn_qualitative.py [--weights DIR] [--out docs/cnn]

Writes

- ``OUT/rendered_heatmaps.png``: held-out rendered crops (template set ``val_template_seed``);
  rows: crop, target (keypoint blobs green, wireframe maps red), prediction (same colours), with
  the true and the predicted viewpoint and type printed below;
- ``OUT/kitti_heatmaps.png``: the vehicles the stereo detector finds in
  ``../shared/data/kitti/stereo_rcnn_demo`` (left crops), prediction overlays. Contains KITTI
  pixels, so it is git-ignored and made on demand (the data licence allows no copies here).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.cnn.infer import CNNPredictor
from vehrecon_jax.cnn.targets import keypoint_heatmaps
from vehrecon_jax.cnn.training_data import RenderSettings, render_dataset, template_vehicles

REPO = Path(__file__).resolve().parents[1]
DEFAULT_WEIGHTS = REPO / "vehrecon_jax" / "assets" / "cnn_narrow"
SHARED = Path(os.environ.get("VEHRECON_SHARED", REPO / ".." / "shared"))


def overlay(crop: np.ndarray, keypoints: np.ndarray, wireframe: np.ndarray) -> np.ndarray:
    """crop (S, S, 3) uint8; keypoints (S, S) and wireframe (S, S) maps in [0, 1]."""
    base = crop.astype(np.float32) * 0.55
    base[..., 1] = np.maximum(base[..., 1], 255 * np.clip(keypoints, 0, 1))
    base[..., 0] = np.maximum(base[..., 0], 255 * np.clip(wireframe, 0, 1))
    return np.clip(base, 0, 255).astype(np.uint8)


def label(tile: np.ndarray, text: str, scale: int) -> np.ndarray:
    strip = np.full((14 * scale // 2, tile.shape[1], 3), 255, np.uint8)
    cv2.putText(
        strip,
        text,
        (2, 10 * scale // 2),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.3 * scale / 2,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    return np.concatenate([tile, strip], axis=0)


def rendered_figure(predictor: CNNPredictor, n: int, seed: int) -> np.ndarray:
    cfg = predictor.meta.get("cnn_config", {})
    size = predictor.input_size
    settings = RenderSettings(
        crop_size=size,
        keypoint_sigma=cfg.get("keypoint_sigma", 0.02),
        wireframe_sigma=cfg.get("wireframe_sigma", 0.012),
    )
    points, types, names = template_vehicles(int(cfg.get("val_template_seed", 1)))
    data = render_dataset(points, types, n, seed, settings, progress=False)
    heat, vp, ty = predictor.run_crops(data["images"].astype(np.float32) / 255)
    c_a = predictor.arch.n_keypoints
    blobs = np.asarray(
        keypoint_heatmaps(
            data["keypoints"], data["keypoint_visible"], size, settings.keypoint_sigma * size
        )
    )
    columns = []
    for i in range(n):
        crop = data["images"][i]
        target = overlay(crop, blobs[i].max(-1), data["wireframe"][i].max(-1) / 255.0)
        pred = overlay(crop, heat[i, ..., :c_a].max(-1), heat[i, ..., c_a:].max(-1))
        col = np.concatenate([crop, target, pred], axis=0)
        col = cv2.resize(col, (2 * size, 6 * size), interpolation=cv2.INTER_NEAREST)
        vp_true = np.rad2deg(data["viewpoint"][i])
        vp_pred = (np.argmax(vp[i]) + 0.5) * 360 / vp.shape[-1]
        col = label(col, f"vp {vp_true:.0f}/{vp_pred:.0f}", 4)
        col = label(col, f"{names[data['type'][i]]}/{names[int(np.argmax(ty[i]))]}", 4)
        columns.append(col)
        columns.append(np.full((col.shape[0], 4, 3), 255, np.uint8))
    return np.concatenate(columns, axis=1)


def kitti_figure(predictor: CNNPredictor) -> np.ndarray | None:
    root = SHARED / "data" / "kitti" / "stereo_rcnn_demo"
    if not root.is_dir():
        print(f"skipping the KITTI figure: {root} not found")
        return None
    from vehrecon_jax.data.kitti import read_calib, read_stereo_pair
    from vehrecon_jax.pipeline import Reconstructor

    left, right = read_stereo_pair(root / "image_2" / "000000.png", root / "image_3" / "000000.png")
    rig = read_calib(root / "calib" / "000000.txt").rig
    rec = Reconstructor()
    layout = rec.layout(left, right, rig)
    detections = rec.detect(layout, rig, image_shape=left.shape[:2])
    _, stereo_obs, _ = rec.vehicle_points(layout, detections, left.shape[:2])
    if not stereo_obs:
        print("no vehicles detected")
        return None
    boxes_l = np.stack([o.left_box for o in stereo_obs])
    boxes_r = np.stack([o.right_box for o in stereo_obs])
    preds = predictor.predict(left, right, boxes_l, boxes_r)
    size = predictor.input_size
    names = predictor.type_names
    columns = []
    for box, p in zip(boxes_l, preds, strict=True):
        crop = predictor.crops(left, [box])[0]
        crop8 = np.round(crop * 255).astype(np.uint8)
        pred = overlay(crop8, p.keypoint_heatmaps[0].max(0), p.wireframe_heatmaps[0].max(0))
        col = np.concatenate([crop8, pred], axis=0)
        col = cv2.resize(col, (2 * size, 4 * size), interpolation=cv2.INTER_NEAREST)
        col = label(col, f"vp {np.rad2deg(p.viewpoint_mode):.0f}", 4)
        col = label(col, names[int(np.argmax(p.type_probs))] if names else "", 4)
        columns.append(col)
        columns.append(np.full((col.shape[0], 4, 3), 255, np.uint8))
    return np.concatenate(columns, axis=1)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--weights", type=Path, default=DEFAULT_WEIGHTS)
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "cnn")
    parser.add_argument("--n", type=int, default=8)
    parser.add_argument("--seed", type=int, default=20_000)
    args = parser.parse_args()
    predictor = CNNPredictor.from_weights(args.weights)
    args.out.mkdir(parents=True, exist_ok=True)
    figure = rendered_figure(predictor, args.n, args.seed)
    cv2.imwrite(str(args.out / "rendered_heatmaps.png"), cv2.cvtColor(figure, cv2.COLOR_RGB2BGR))
    print(f"wrote {args.out / 'rendered_heatmaps.png'}")
    real = kitti_figure(predictor)
    if real is not None:
        cv2.imwrite(str(args.out / "kitti_heatmaps.png"), cv2.cvtColor(real, cv2.COLOR_RGB2BGR))
        print(f"wrote {args.out / 'kitti_heatmaps.png'} (not for committing: KITTI pixels)")


if __name__ == "__main__":
    main()
