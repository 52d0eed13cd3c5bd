"""Calibrate the 3D likelihood's disparity uncertainty ``sigma_disp`` on rendered scenes.

The paper propagates ``sigma_disp = 1 px`` (ELAS on real KITTI frames) into every point's depth
uncertainty ``sigma_x``. This measures what the configured matcher achieves on the vehicles of a
root written by ``vehrecon synth`` (its ``disp_occ_0`` and ``instance_2`` are exact): the signed
error of the estimate on every vehicle pixel valid in both maps, pooled over the frames, and
``sigma_disp`` as the 68.27th percentile of its magnitude
(:func:`~vehrecon_jax.stereo.disparity_metrics.disparity_sigma_px`); also the per-vehicle median
error (the bias a car's points share), overall and by disparity range. Run it on the *learning*
scenes only: the value it writes configures the runs on the held-out benchmark.

    python experiments/disparity_noise.py --root /tmp/learn_scenes --frames 40 \\
        --json docs/stereo/disparity_noise_learning.json --toml /tmp/sigma_disp.toml
"""

from __future__ import annotations

import argparse
import json
import sys

import cv2
import numpy as np

from vehrecon_jax.config import load_config
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import KittiDataset, read_disparity_png
from vehrecon_jax.stereo.disparity import compute_disparity
from vehrecon_jax.stereo.disparity_metrics import disparity_sigma_px, vehicle_disparity_errors

#: Disparity ranges (pixels) of the per-vehicle report: far, middle, near.
DISPARITY_BINS_PX = ((0.0, 15.0), (15.0, 25.0), (25.0, 1000.0))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", required=True, help="root written by vehrecon synth")
    parser.add_argument("--frames", type=int, default=40, help="first N frames (default 40)")
    parser.add_argument("--config", help="TOML whose [stereo] section configures the matcher")
    parser.add_argument("--json", help="write the figures here")
    parser.add_argument("--toml", help="write '[stereo] sigma_disparity_px = ...' here")
    args = parser.parse_args(argv)
    config = load_config(args.config)
    dataset = KittiDataset(args.root)
    errors, bias, disparity, frames = [], [], [], []
    for frame in list(dataset.frames())[: args.frames]:
        left, right = frame.load_stereo()
        truth = read_disparity_png(frame.path("disp_occ_0", ".png"))
        instances = cv2.imread(str(frame.path("instance_2", ".png")), cv2.IMREAD_UNCHANGED)
        if instances is None:
            print(
                f"{frame.path('instance_2', '.png')}: missing (not a synth root?)", file=sys.stderr
            )
            return 2
        result = vehicle_disparity_errors(
            compute_disparity(left, right, config.stereo), truth, instances
        )
        errors.append(result.errors)
        bias.append(result.vehicle_bias)
        disparity.append(result.vehicle_disparity)
        frames.append(frame.id)
    pooled, bias, disparity = (
        np.concatenate(errors),
        np.concatenate(bias),
        np.concatenate(disparity),
    )
    sigma = disparity_sigma_px(pooled)
    report = {
        "root": str(args.root),
        "frames": len(frames),
        "vehicles": int(bias.size),
        "pixels": int(pooled.size),
        "matcher": config.stereo.matcher,
        "sigma_disparity_px": round(sigma, 3),
        "median_error_px": round(float(np.median(pooled)), 3),
        "abs_error_percentiles_px": {
            str(q): round(float(np.percentile(np.abs(pooled), q)), 3) for q in (50, 68.27, 90, 95)
        },
        "vehicle_bias_px": {
            "median": round(float(np.median(bias)), 3),
            "std": round(float(np.std(bias)), 3),
        },
        "by_disparity_px": [
            {
                "range": [lo, hi],
                "vehicles": int(np.sum(inside := (disparity >= lo) & (disparity < hi))),
                "bias_median": round(float(np.median(bias[inside])), 3) if inside.any() else None,
                "bias_std": round(float(np.std(bias[inside])), 3) if inside.any() else None,
            }
            for lo, hi in DISPARITY_BINS_PX
        ],
        "command": " ".join(["python", "experiments/disparity_noise.py", *sys.argv[1:]]),
    }
    text = json.dumps(report, indent=1)
    print(text)
    if args.json:
        atomic_write_text(args.json, text + "\n")
    if args.toml:
        atomic_write_text(
            args.toml,
            f"# {report['command']}\n# measured on {report['frames']} frames, {report['vehicles']}"
            f" vehicles of {args.root}\n[stereo]\nsigma_disparity_px = {sigma:.2f}\n",
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
