"""Reconstruct the real KITTI frames of ../shared and draw them (issue: pipeline pictures).

    .venv/bin/python experiments/kitti_overlays.py [--variant full] [--asm PATH]
        [--cnn-weights none|shipped|PATH] [--config FILE]

Writes ``docs/pipeline/kitti_<frame><suffix>_wireframes.png`` (fitted wireframes on the left
image; it holds KITTI pixels, so it is git-ignored and made here on demand),
``docs/pipeline/<frame><suffix>_bev.png`` and ``<frame><suffix>_3d.png`` (plots of our own points
and fits); the suffix is empty for the default run (the package's default config, as
``vehrecon reconstruct`` runs it: Full+refine with the shipped CNN) and ``_<variant>[_cnn]``
otherwise. For 000046 it prints the position and heading error of the
estimate nearest to the reference detection in ``ref_detection`` (another method's output, not
ground truth) and to the car's pose fitted to KITTI's ground-truth disparity ``disp_occ_0``
(:func:`gt_disparity_pose`; ``docs/pipeline/README.md`` explains why both are given).
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

from vehrecon_jax import viz
from vehrecon_jax.config import load_config
from vehrecon_jax.data.kitti import KittiDataset, read_disparity_png, read_labels, write_image
from vehrecon_jax.geometry.label_pose import label_pose_to_state
from vehrecon_jax.pipeline import reconstructor_for
from vehrecon_jax.runs.frames import frame_key
from vehrecon_jax.stereo.scene_layout import scene_layout_from_disparity

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("VEHRECON_SHARED", REPO / ".." / "shared")) / "data" / "kitti"
FRAMES = {"stereo2015_000046": "000046_10", "stereo_rcnn_demo": "000000"}


def gt_disparity_pose(root: Path, frame_id: str, frame, rig, box, config):
    """(t (2,), theta) in ``frame`` (a GroundFrame) of the car seen in ``box``, from the points
    of KITTI's ground-truth disparity: the principal axis of its side-panel points (0.25-1.0 m
    above the road) gives the heading, their extent along it the centre, the nearest 5 % across
    it the visible side, and the centre lies half the reference width (1.63 m) behind that
    side. The heading's sign is the one that points to the image right (the 000046 car drives
    right)."""
    disparity = read_disparity_png(root / "disp_occ_0" / f"{frame_id}.png")
    cloud = scene_layout_from_disparity(disparity, rig, config.stereo, config.scene).cloud
    u, v = cloud.pixels[:, 0], cloud.pixels[:, 1]
    inside = (u >= box[0]) & (u <= box[2]) & (v >= box[1]) & (v <= box[3])
    points = np.asarray(frame.to_ground(np.asarray(cloud.points[inside], float)))
    side = points[(points[:, 2] > 0.25) & (points[:, 2] < 1.0)]
    side = side[np.abs(side[:, 0] - np.median(side[:, 0])) < 3.0, :2]
    centre = side.mean(axis=0)
    axis = np.linalg.eigh(np.cov((side - centre).T))[1][:, 1]
    axis = -axis if axis[1] > 0 else axis  # to the image right = -y_G
    left = np.array([-axis[1], axis[0]])
    along, across = (side - centre) @ axis, (side - centre) @ left
    mid = np.mean(np.percentile(along, [0.5, 99.5]))
    t = centre + axis * mid + left * (np.percentile(across, 5) + 1.63 / 2)
    return t, float(np.arctan2(axis[1], axis[0]))


def pose_errors(t, theta, t_ref, theta_ref) -> tuple[float, float]:
    """(position error in m, heading error in degrees, in [0, 180])."""
    d_theta = abs((theta - theta_ref + np.pi) % (2 * np.pi) - np.pi)
    return float(np.linalg.norm(np.subtract(t, t_ref))), float(np.degrees(d_theta))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--variant", default=None, help="energy variant (default: the config's)")
    parser.add_argument("--asm", default=None, help="shape model (default: the config's)")
    parser.add_argument(
        "--cnn-weights", default=None, help="none | shipped | PATH (default: config's)"
    )
    parser.add_argument("--config", default=None, help="a TOML config (default: the defaults)")
    parser.add_argument("--out", type=Path, default=REPO / "docs" / "pipeline")
    parser.add_argument("--seed", type=int, default=0, help="the run's seed (frame keys follow it)")
    args = parser.parse_args()
    overrides: dict = {"seed": args.seed}
    if args.variant is not None:
        overrides["energy"] = {"variant": args.variant}
    if args.asm is not None:
        overrides["shape"] = {"asm_path": args.asm}
    if args.cnn_weights is not None:
        overrides["cnn"] = {"weights": args.cnn_weights}
    config = load_config(args.config, overrides=overrides)
    reconstructor = reconstructor_for(config)
    variant = config.energy.variant
    suffix = ""
    if args.variant is not None or args.cnn_weights is not None or args.asm or args.config:
        suffix = f"_{variant}" + ("_cnn" if config.cnn.enabled else "")
        suffix += "_" + Path(args.asm).stem if args.asm else ""
        suffix += "_" + Path(args.config).stem if args.config else ""
    print(
        f"variant {variant}, terms {reconstructor.energy_config.terms or 'of the variant'}, "
        f"sigma_disp {config.stereo.sigma_disparity_px} px, CNN {config.cnn.weights_path or 'none'}"
    )
    for folder, frame_id in FRAMES.items():
        frame = KittiDataset(SHARED / folder).frame(frame_id)
        left, right = frame.load_stereo()
        result = reconstructor.reconstruct_frame(
            left, right, frame.load_calib(), key=frame_key(config.seed, frame.id)
        )
        model, states = reconstructor.model, [e.state for e in result.estimates]
        height = float(result.layout.ground.plane.offset)
        overlay = viz.draw_wireframes(left, result.rig, result.layout.frame, model, states, height)
        write_image(args.out / f"kitti_{frame_id}{suffix}_wireframes.png", overlay)
        ground_points = result.layout.frame.to_ground(np.asarray(result.layout.cloud.points, float))
        footprints = [viz.vehicle_footprint(model, s) for s in states]
        viz.birds_eye(
            args.out / f"{frame_id}{suffix}_bev.png",
            ground_points,
            result.layout.free_space,
            footprints,
            title=f"KITTI {frame_id}: free space and fitted footprints ({variant})",
            extent=(-20, 20, 0, 45),
        )
        points = np.concatenate([o.points[np.asarray(o.point_mask)] for o in result.observations])
        viz.view_3d(
            args.out / f"{frame_id}{suffix}_3d.png",
            points,
            [(e.keypoints, np.asarray(model.faces)) for e in result.estimates],
        )
        print(f"{frame_id}: {len(result.estimates)} vehicles, timings {result.timings}")
        for estimate in sorted(result.estimates, key=lambda e: float(e.state.translation[0])):
            # G: x along the road ahead, y to the left; heading 0 = facing away along the road
            x, y = (float(v) for v in estimate.state.translation)
            print(
                f"  {x:5.1f} m ahead, {y:+5.1f} m left: heading "
                f"{np.degrees(float(estimate.state.heading)):+7.1f} deg, "
                f"box {np.round(estimate.label.bbox).astype(int).tolist()}"
            )
        if folder == "stereo2015_000046":
            (ref,) = read_labels(SHARED / folder / "ref_detection" / f"{frame_id}.txt")
            located = np.array([e.label.location for e in result.estimates])
            nearest = int(np.argmin(np.linalg.norm(located - np.array(ref.location), axis=1)))
            estimate = result.estimates[nearest]
            ground, rig = result.layout.frame, result.rig
            t, theta = np.asarray(estimate.state.translation, float), float(estimate.state.heading)
            t_ref, theta_ref = label_pose_to_state(ground, rig, ref.location, ref.rotation_y)
            t_gt, theta_gt = gt_disparity_pose(
                SHARED / folder, frame_id, ground, rig, ref.bbox, config
            )
            print(f"000046 estimate: {estimate.to_json()['label']}, terms {estimate.terms}")
            for name, (tt, th) in {
                "ref_detection": (t_ref, theta_ref),
                "ground-truth disparity fit": (t_gt, theta_gt),
            }.items():
                d_t, d_theta = pose_errors(t, theta, tt, th)
                print(
                    f"000046 vs {name}: position {d_t:.2f} m, heading {d_theta:.1f} deg "
                    f"(modulo 180: {min(d_theta, 180 - d_theta):.1f} deg)"
                )
            d_t, d_theta = pose_errors(t_ref, theta_ref, t_gt, theta_gt)
            print(f"ref_detection vs ground-truth disparity fit: {d_t:.2f} m, {d_theta:.1f} deg")


if __name__ == "__main__":
    main()
