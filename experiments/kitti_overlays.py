"""Reconstruct the real KITTI frames of ../shared and draw them (issue: pipeline pictures).

    .venv/bin/python experiments/kitti_overlays.py [--variant base_s_p_o] [--asm PATH]

Writes ``docs/pipeline/kitti_<frame>_wireframes.png`` (fitted wireframes on the left image; it
holds KITTI pixels, so it is git-ignored and made here on demand), ``docs/pipeline/<frame>_bev.png``
and ``<frame>_3d.png`` (plots of our own points and fits), and prints, for 000046, the position and
heading error of the estimate nearest to the reference detection in ``ref_detection`` (another
method's output, not ground truth).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from vehrecon_jax import viz
from vehrecon_jax.commands.reconstruct import frame_key
from vehrecon_jax.config import load_config
from vehrecon_jax.data.kitti import KittiDataset, read_labels, write_image
from vehrecon_jax.pipeline import reconstructor_for

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VEHRECON_SHARED", REPO / ".." / "shared")) / "data" / "kitti"
FRAMES = {"stereo2015_000046": "000046_10", "stereo_rcnn_demo": "000000"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default="base_s_p_o")
    parser.add_argument("--asm", default="")
    parser.add_argument("--cnn-weights", default="")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "pipeline")
    args = parser.parse_args()
    config = load_config(
        overrides={
            "energy": {"variant": args.variant},
            "shape": {"asm_path": args.asm},
            "cnn": {"weights": args.cnn_weights},
        }
    )
    reconstructor = reconstructor_for(config)
    print(f"variant {args.variant}, terms {reconstructor.energy_config.terms or 'of the variant'}")
    for folder, frame_id in FRAMES.items():
        frame = KittiDataset(SHARED / folder).frame(frame_id)
        left, right = frame.load_stereo()
        result = reconstructor.reconstruct_frame(
            left, right, frame.load_calib(), key=frame_key(config.seed, frame.id)
        )
        model, states = reconstructor.model, [e.state for e in result.estimates]
        height = float(result.layout.ground.plane.offset)
        overlay = viz.draw_wireframes(left, result.rig, result.layout.frame, model, states, height)
        write_image(args.out / f"kitti_{frame_id}_wireframes.png", overlay)
        ground_points = result.layout.frame.to_ground(np.asarray(result.layout.cloud.points, float))
        footprints = [viz.vehicle_footprint(model, s) for s in states]
        viz.birds_eye(
            args.out / f"{frame_id}_bev.png",
            ground_points,
            result.layout.free_space,
            footprints,
            title=f"KITTI {frame_id}: free space and fitted footprints ({args.variant})",
            extent=(-20, 20, 0, 45),
        )
        points = np.concatenate([o.points[np.asarray(o.point_mask)] for o in result.observations])
        viz.view_3d(
            args.out / f"{frame_id}_3d.png",
            points,
            [(e.keypoints, np.asarray(model.faces)) for e in result.estimates],
        )
        print(f"{frame_id}: {len(result.estimates)} vehicles, timings {result.timings}")
        if folder == "stereo2015_000046":
            (ref,) = read_labels(SHARED / folder / "ref_detection" / f"{frame_id}.txt")
            located = np.array([e.label.location for e in result.estimates])
            nearest = int(np.argmin(np.linalg.norm(located - np.array(ref.location), axis=1)))
            estimate = result.estimates[nearest].label
            d_t = np.linalg.norm(np.subtract(estimate.location, ref.location)[[0, 2]])
            d_theta = np.degrees(
                abs((estimate.rotation_y - ref.rotation_y + np.pi) % (2 * np.pi) - np.pi)
            )
            print(
                f"000046 vs ref_detection: position {d_t:.2f} m, heading {d_theta:.1f} deg "
                f"(modulo 180: {min(d_theta, 180 - d_theta):.1f} deg)"
            )


if __name__ == "__main__":
    main()
