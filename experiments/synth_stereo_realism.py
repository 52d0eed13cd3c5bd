"""Stereo realism of rendered frames: SGBM D1 on rendered frames vs on the real KITTI frame 000046,
and the side-by-side figure docs/synth/rendered_vs_real.png.

    .venv/bin/python experiments/synth_stereo_realism.py --frames 20 --seed 7

Renders ``--frames`` frames (ApolloCar3D + Gazebo meshes from ../shared/data/cad) with
``vehrecon_jax.synth``, runs the project's matcher (vehrecon_jax.stereo.disparity, default
StereoConfig: SGBM 3-way, 128 disparities, block 5) on each, scores D1 against the rendered
ground-truth disparity with vehrecon_jax.stereo.disparity_metrics.d1_error (the KITTI 2015
definition: error > 3 px and > 5 %) on all rendered pixels and on the "KITTI-like support"
(surfaces the Velodyne's vertical field of view reaches, closer than 80 m: where KITTI's own
projected-LiDAR ground truth can exist at all), does the same on KITTI stereo 2015 frame
000046 against its
disp_occ ground truth, and writes the figures and docs/synth/stereo_realism.json.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.data.kitti import read_disparity_png, read_stereo_pair
from vehrecon_jax.stereo.disparity import compute_disparity
from vehrecon_jax.stereo.disparity_metrics import d1_error
from vehrecon_jax.synth.frame import SynthConfig, make_frame
from vehrecon_jax.synth.vehicles import load_vehicle_library

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VEHRECON_SHARED", ROOT / ".." / "shared"))


def colour_disparity(disparity: np.ndarray, max_disparity: float = 128.0) -> np.ndarray:
    """NaN/0 -> black; else a jet colour map (RGB)."""
    valid = np.isfinite(disparity) & (disparity > 0)
    scaled = np.clip(np.where(valid, disparity, 0) / max_disparity * 255, 0, 255).astype(np.uint8)
    coloured = cv2.cvtColor(cv2.applyColorMap(scaled, cv2.COLORMAP_JET), cv2.COLOR_BGR2RGB)
    coloured[~valid] = 0
    return coloured


def label(image: np.ndarray, text: str) -> np.ndarray:
    out = image.copy()
    cv2.putText(out, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(out, text, (8, 24), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
    return out


def kitti_like_support(frame, max_depth: float = 80.0) -> np.ndarray:
    """Pixels where KITTI 2015 has ground truth at all: surfaces inside the Velodyne's vertical
    field of view (+2.0 to -24.9 degrees from its origin) and closer than ``max_depth`` (KITTI's
    disp_occ is projected LiDAR; on 000046 its smallest disparity is 4.87 px, i.e. 79 m)."""
    from vehrecon_jax.synth.lidar import ELEVATIONS_DEG, R_VELO_TO_CAM, T_VELO_TO_CAM

    points_c = frame.view_left.points.reshape(-1, 3).astype(np.float64)
    points_velo = (points_c - np.asarray(frame.rig.offset) - T_VELO_TO_CAM) @ R_VELO_TO_CAM
    elevation = np.degrees(
        np.arctan2(points_velo[:, 2], np.hypot(points_velo[:, 0], points_velo[:, 1]))
    )
    depth = frame.view_left.depth.reshape(-1)
    inside = (elevation <= ELEVATIONS_DEG.max()) & (elevation >= ELEVATIONS_DEG.min())
    return (inside & np.isfinite(depth) & (depth <= max_depth)).reshape(frame.view_left.depth.shape)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--seed", type=int, default=7)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "synth")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    cad = [SHARED / "data" / "cad" / "apollocar3d", SHARED / "data" / "cad" / "gazebo"]
    library = load_vehicle_library(cad)
    config = SynthConfig(lidar=False)

    real_root = SHARED / "data" / "kitti" / "stereo2015_000046"
    left, right = read_stereo_pair(
        real_root / "image_2" / "000046_10.png", real_root / "image_3" / "000046_10.png"
    )
    real_gt = read_disparity_png(real_root / "disp_occ_0" / "000046_10.png")
    real_score = d1_error(compute_disparity(left, right), real_gt)

    rows = []
    first = None
    started = time.perf_counter()
    for index in range(args.frames):
        frame = make_frame(np.random.default_rng([args.seed, index]), library, config)
        depth = frame.view_left.depth
        gt = np.where(np.isfinite(depth), config.focal * frame.rig.baseline / depth, 0.0)
        estimate = compute_disparity(frame.left, frame.right)
        score = d1_error(estimate, gt)
        support = kitti_like_support(frame)
        score_support = d1_error(estimate, np.where(support, gt, 0.0))
        rows.append(
            {
                "frame": index,
                "vehicles": len(frame.vehicles),
                **score._asdict(),
                "kitti_support": score_support._asdict(),
                "kitti_support_share": float(support.mean()),
            }
        )
        print(
            f"frame {index:2d}: {len(frame.vehicles)} vehicles, all pixels: D1-all "
            f"{score.d1_all:.2f} %, D1-valid {score.d1_valid:.2f} %, density "
            f"{score.density:.1f} %; KITTI-like support: D1-all {score_support.d1_all:.2f} %",
            flush=True,
        )
        if first is None:
            first = (frame.left, estimate, gt)
    seconds = time.perf_counter() - started

    # the real multi-car frame (no ground truth) for the side-by-side picture
    demo = SHARED / "data" / "kitti" / "stereo_rcnn_demo"
    demo_left, demo_right = read_stereo_pair(
        demo / "image_2" / "000000.png", demo / "image_3" / "000000.png"
    )
    demo_disp = compute_disparity(demo_left, demo_right)
    rendered_left, rendered_est, rendered_gt = first
    width = rendered_left.shape[1]

    def fit(image):
        return cv2.resize(image, (width, int(round(image.shape[0] * width / image.shape[1]))))

    panel = np.concatenate(
        [
            np.concatenate(
                [
                    label(rendered_left, "rendered (vehrecon synth)"),
                    label(fit(demo_left), "real KITTI (stereo_rcnn_demo)"),
                ],
                axis=1,
            ),
            np.concatenate(
                [
                    label(colour_disparity(rendered_est), "SGBM on rendered"),
                    label(fit(colour_disparity(demo_disp)), "SGBM on real"),
                ],
                axis=1,
            ),
            np.concatenate(
                [
                    label(colour_disparity(rendered_gt), "rendered ground truth"),
                    label(
                        fit(cv2.dilate(colour_disparity(real_gt), np.ones((3, 3), np.uint8))),
                        "real KITTI 000046 ground truth (projected LiDAR)",
                    ),
                ],
                axis=1,
            ),
        ],
        axis=0,
    )
    half = cv2.resize(
        panel, (panel.shape[1] // 2, panel.shape[0] // 2), interpolation=cv2.INTER_AREA
    )
    cv2.imwrite(str(args.out / "rendered_vs_real.png"), cv2.cvtColor(half, cv2.COLOR_RGB2BGR))
    # one full-resolution crop, so the texture and edges can be judged at the pixel level
    crop = np.concatenate([rendered_left[100:300, 300:900], fit(demo_left)[100:300, 300:900]], 1)
    cv2.imwrite(str(args.out / "rendered_vs_real_crop.png"), cv2.cvtColor(crop, cv2.COLOR_RGB2BGR))

    d1 = np.array([r["d1_all"] for r in rows])
    d1_support = np.array([r["kitti_support"]["d1_all"] for r in rows])
    summary = {
        "command": f"experiments/synth_stereo_realism.py --frames {args.frames} --seed {args.seed}",
        "matcher": "vehrecon_jax.stereo.disparity.compute_disparity, default StereoConfig",
        "real_000046": real_score._asdict(),
        "rendered_d1_all_mean": float(d1.mean()),
        "rendered_d1_all_median": float(np.median(d1)),
        "rendered_d1_all_pooled_note": "mean over frames of per-frame D1-all",
        "ratio_rendered_to_real": float(d1.mean() / real_score.d1_all),
        "rendered_kitti_support_d1_all_mean": float(d1_support.mean()),
        "rendered_kitti_support_d1_all_median": float(np.median(d1_support)),
        "ratio_kitti_support_to_real": float(d1_support.mean() / real_score.d1_all),
        "frames": rows,
        "render_and_match_seconds": seconds,
    }
    (args.out / "stereo_realism.json").write_text(json.dumps(summary, indent=1))
    print(f"real 000046: D1-all {real_score.d1_all:.2f} %, D1-valid {real_score.d1_valid:.2f} %")
    print(
        f"rendered: mean D1-all {d1.mean():.2f} % (median {np.median(d1):.2f} %), "
        f"ratio {d1.mean() / real_score.d1_all:.2f}"
    )
    print(
        f"rendered, KITTI-like support: mean D1-all {d1_support.mean():.2f} % (median "
        f"{np.median(d1_support):.2f} %), ratio {d1_support.mean() / real_score.d1_all:.2f}"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
