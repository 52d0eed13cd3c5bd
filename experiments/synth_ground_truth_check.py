"""Ground-truth exactness and format of ``vehrecon synth`` output on real CAD meshes.

    .venv/bin/python experiments/synth_ground_truth_check.py --frames 20 --seed 3

Writes ``--frames`` frames with ``vehrecon synth`` (ApolloCar3D + Gazebo meshes from
../shared/data/cad, no keypoints) into a temporary folder, then runs
:func:`vehrecon_jax.synth.check.check_dataset`: the KITTI reader loads every frame, every label
row has 15 fields, its box lies inside the image and equals its instance mask's bounding box,
alpha agrees with rotation_y and the location, and for every unoccluded, untruncated vehicle (of
at most ``--max-pixels`` mask pixels: the ray casting is slow) the CAD mesh ray cast (trimesh,
independent of the rasteriser) reproduces the instance mask (IoU).
Results go to docs/synth/ground_truth_check.json.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
from pathlib import Path

import numpy as np

from vehrecon_jax.cli import main as vehrecon
from vehrecon_jax.synth.check import check_dataset
from vehrecon_jax.synth.vehicles import load_vehicle_library

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VEHRECON_SHARED", ROOT / ".." / "shared"))


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--frames", type=int, default=20)
    parser.add_argument("--seed", type=int, default=3)
    parser.add_argument(
        "--max-pixels",
        type=int,
        default=15000,
        help="ray cast vehicles whose mask has at most this many pixels (trimesh's ray casting "
        "against 5000-face meshes costs about 1 s per 5000 rays here)",
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "docs" / "synth" / "ground_truth_check.json"
    )
    args = parser.parse_args()
    cad = [SHARED / "data" / "cad" / "apollocar3d", SHARED / "data" / "cad" / "gazebo"]
    with tempfile.TemporaryDirectory() as tmp:
        rc = vehrecon(
            [
                "synth",
                "--out",
                tmp,
                "--frames",
                str(args.frames),
                "--seed",
                str(args.seed),
                "--cad",
                *map(str, cad),
                "--no-keypoints",
            ]
        )
        if rc:
            return rc
        meshes = {m.name: (m.vertices, m.faces) for m in load_vehicle_library(cad)}
        report = check_dataset(tmp, meshes, iou_max_pixels=args.max_pixels)
    ious = np.array([iou for *_, iou in report.iou])
    result = {
        "command": "experiments/synth_ground_truth_check.py "
        f"--frames {args.frames} --seed {args.seed}",
        "frames": report.frames,
        "labels": report.labels,
        "format_problems": report.problems,
        "iou_vehicles_checked": len(ious),
        "iou_max_pixels": args.max_pixels,
        "iou_min": float(ious.min()) if len(ious) else None,
        "iou_median": float(np.median(ious)) if len(ious) else None,
        "iou_per_vehicle": [
            {"frame": f, "instance": i, "occluded_fraction": o, "iou": v}
            for f, i, o, v in report.iou
        ],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(
        f"{report.frames} frames, {report.labels} labels, {len(report.problems)} problems; "
        f"IoU over {len(ious)} unoccluded vehicles: min {result['iou_min']}, median "
        f"{result['iou_median']}"
    )
    return 0 if report.ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
