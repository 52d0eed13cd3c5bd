"""The configured detector on its own over a labelled KITTI-layout root (issue 17): recall by
difficulty, precision, duplicates and 2D AP (R40) at IoU 0.5 and 0.7
(:mod:`vehrecon_jax.eval.detector`), and its time per frame.

    python experiments/detector_eval.py --root ROOT [--frames N] [--config FILE] [--json F]

Each frame runs the scene layout (disparity, points, ground, free space; timed apart) and the
detector (``[detect] source``, default the stereo detector; its boxes corrected when ``[detect]
box_correction`` says so), nothing else; with ``[detect] appearance_verifier`` also the
vehicles' points and the CNN on their crops, which that verifier reads (timed apart). Choose
detector settings on the learning scenes; run the held-out benchmark once per setting.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vehrecon_jax.config import appearance_verifier_path, load_config
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.eval.detector import DetectorFrame, detector_report, detector_table
from vehrecon_jax.pipeline import stages


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, required=True, help="labelled KITTI-layout root")
    parser.add_argument("--frames", type=int, help="the first N frames (default: all)")
    parser.add_argument("--config", type=Path, help="TOML config ([stereo], [scene], [detect])")
    parser.add_argument("--json", type=Path, help="write the report here")
    args = parser.parse_args(argv)
    config = load_config(args.config)
    dataset = KittiDataset(args.root)
    frames = [f for f in dataset.frames() if f.has_labels][: args.frames]
    records, layout_s, detect_s, appearance_s = [], [], [], []
    appearance = None
    if appearance_verifier_path(config.detect) is not None:
        from vehrecon_jax.pipeline.cache import reconstructor_for

        appearance = reconstructor_for(config)
    for frame in tqdm(frames, desc="frames", unit="frame"):
        left, right = frame.load_stereo()
        rig = frame.load_calib().rig
        labels = frame.load_labels()
        started = time.perf_counter()
        layout = stages.frame_layout(left, right, rig, config)
        layout_s.append(time.perf_counter() - started)
        started = time.perf_counter()
        detections = stages.detect(layout, rig, config.detect, labels, image_shape=left.shape[:2])
        detect_s.append(time.perf_counter() - started)
        if appearance is not None:
            # the frame's own path: points, a one-crop CNN pass, the verifier
            started = time.perf_counter()
            detections = appearance.detector_output(left, right, rig, layout, detections)
            appearance_s.append(time.perf_counter() - started)
        else:
            detections = stages.correct_boxes(detections, left.shape[:2], config.detect)
        records.append(
            DetectorFrame(
                np.array([d.box for d in detections], dtype=np.float64).reshape(-1, 4),
                np.array([d.score for d in detections], dtype=np.float64),
                labels,
            )
        )
    report = detector_report(records)
    report.update(
        root=str(args.root),
        detector=config.detect.source,
        seconds_per_frame={
            "scene_layout_median": statistics.median(layout_s) if layout_s else None,
            "detection_median": statistics.median(detect_s) if detect_s else None,
            "detection_max": max(detect_s) if detect_s else None,
            # a one-crop CNN pass on the detections and the appearance verifier (points first)
            "appearance_median": statistics.median(appearance_s) if appearance_s else None,
            "appearance_max": max(appearance_s) if appearance_s else None,
        },
        command=" ".join(["python", "experiments/detector_eval.py", *sys.argv[1:]]),
    )
    print(detector_table(report))
    print(
        f"{report['frames']} frames, {report['detections']} detections, {report['vehicles']} "
        f"labelled vehicles; per frame: scene layout "
        f"{report['seconds_per_frame']['scene_layout_median']:.2f} s, detection "
        f"{report['seconds_per_frame']['detection_median']:.2f} s (median)"
        + (
            f", CNN and appearance verifier {statistics.median(appearance_s):.2f} s (median)"
            if appearance_s
            else ""
        )
    )
    if args.json:
        atomic_write_text(args.json, json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
