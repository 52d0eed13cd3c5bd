"""The CNN's viewpoint on the stereo detector's boxes, with and without test-time augmentation.

For every frame of a root written by ``vehrecon synth``, the package's default stereo detector
runs on the frame (SGBM, scene layout, detection, the pipeline's own left boxes), each detection
is matched to the labelled vehicle whose visible box it overlaps most (IoU >= 0.5; unmatched
detections are skipped), and the CNN's most likely viewpoint is compared with the true one
(:func:`~vehrecon_jax.geometry.viewpoint.viewpoint_azimuth_numpy` of the vehicle's true pose)
under each test-time setting of :mod:`vehrecon_jax.cnn.test_time` (boxes, jitter, mirror).
Reported per setting: the share within 22.5 deg, beyond 157.5 deg (front and back confused),
beyond 90 deg, and the median error. Unlike ``experiments/cnn_on_scenes.py`` (label boxes, the
network's own domain) this is the box the method gives the network.

Run on the learning part only when it chooses a setting (the default of ``[cnn] test_time_*``
was chosen so, docs/results.md Part 0f):

    python experiments/cnn_test_time.py --root /tmp/cw/learn_det --frames 200 \\
        --json docs/results/cnn_test_time_learning.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from vehrecon_jax.cnn.metrics import angular_error
from vehrecon_jax.cnn.test_time import TestTimeAugmentation
from vehrecon_jax.config import CNNConfig, Config
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.detect.detection import box_iou
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth_numpy
from vehrecon_jax.pipeline import reconstructor_for

# name -> (boxes, jitter, mirror)
SETTINGS = {
    "own box (paper)": (1, 0.1, False),
    "mirror": (1, 0.1, True),
    "8 boxes, jitter 0.1": (8, 0.1, False),
    "16 boxes, jitter 0.1": (16, 0.1, False),
    "8 boxes, jitter 0.1, mirror": (8, 0.1, True),
    "16 boxes, jitter 0.1, mirror": (16, 0.1, True),
    "16 boxes, jitter 0.05, mirror": (16, 0.05, True),
    "16 boxes, jitter 0.2, mirror": (16, 0.2, True),
}


def records(root: Path, frames: int, weights: str) -> list[dict]:
    # the package's default stereo detector and the named network without test-time crops
    config = Config(cnn=CNNConfig(weights=weights, test_time_boxes=1, test_time_mirror=False))
    reconstructor = reconstructor_for(config)
    predictors = {
        name: reconstructor.cnn.with_test_time(TestTimeAugmentation(*setting))
        for name, setting in SETTINGS.items()
    }
    dataset = KittiDataset(root)
    folder = root / "training" / "vehicles"
    if not folder.is_dir():
        raise SystemExit(f"{folder}: not found (a root written by `vehrecon synth`?)")
    ids = sorted(p.stem for p in folder.glob("*.json"))[:frames]
    out = []
    for n, frame_id in enumerate(ids):
        frame = dataset.frame(frame_id)
        left, right = frame.load_stereo()
        rig = frame.load_calib().rig
        layout = reconstructor.layout(left, right, rig)
        detections = reconstructor.detect(layout, rig, None, None, left.shape[:2])
        _, observations, _ = reconstructor.vehicle_points(layout, detections, left.shape[:2])
        vehicles = [
            v
            for v in json.loads((folder / f"{frame_id}.json").read_text())["vehicles"]
            if v["bbox_visible"] is not None
        ]
        if not observations or not vehicles:
            continue
        boxes_l = np.stack([o.left_box for o in observations])
        boxes_r = np.stack([o.right_box for o in observations])
        predictions = {
            name: p.predict(left, right, boxes_l, boxes_r, heatmap_size=8)
            for name, p in predictors.items()
        }
        for j, box in enumerate(boxes_l):
            overlaps = [box_iou(box, v["bbox_visible"]) for v in vehicles]
            if max(overlaps) < 0.5:
                continue
            vehicle = vehicles[int(np.argmax(overlaps))]
            t = np.asarray(vehicle["translation_g"], dtype=np.float64)
            truth = float(viewpoint_azimuth_numpy(t, float(vehicle["heading_g"])))
            record = {
                "frame": frame_id,
                "distance_m": float(np.hypot(t[0], t[1])),
                "box_width_px": float(box[2] - box[0]),
                "error_deg": {
                    name: float(np.degrees(angular_error(p[j].viewpoint_mode, truth)))
                    for name, p in predictions.items()
                },
            }
            out.append(record)
        print(f"frame {n + 1}/{len(ids)}: {len(out)} matched detections", flush=True)
    return out


def summary(rows: list[dict]) -> dict:
    table = {}
    for name in SETTINGS:
        e = np.array([r["error_deg"][name] for r in rows])
        table[name] = {
            "n": len(e),
            "within_22_5_pct": 100 * float(np.mean(e < 22.5)),
            "front_back_pct": 100 * float(np.mean(e > 157.5)),
            "beyond_90_pct": 100 * float(np.mean(e > 90)),
            "median_deg": float(np.median(e)),
        }
    return table


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, required=True, help="root written by vehrecon synth")
    parser.add_argument("--frames", type=int, default=200, help="the first N frames")
    parser.add_argument("--weights", default="shipped", help="CNN weights (default: shipped)")
    parser.add_argument("--json", type=Path, help="write the table and per-detection records")
    args = parser.parse_args(argv)
    rows = records(args.root, args.frames, args.weights)
    table = summary(rows)
    for name, row in table.items():
        print(
            f"{name:32s} n {row['n']}  within 22.5 {row['within_22_5_pct']:5.1f} %  front/back "
            f"{row['front_back_pct']:4.1f} %  > 90 {row['beyond_90_pct']:4.1f} %  "
            f"median {row['median_deg']:.1f} deg"
        )
    if args.json:
        command = " ".join(["python", "experiments/cnn_test_time.py", *(argv or sys.argv[1:])])
        payload = {"command": command, "settings": SETTINGS, "summary": table, "detections": rows}
        atomic_write_text(args.json, json.dumps(payload, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
