"""Learns the stereo detector's box correction (``[detect] box_correction``,
:mod:`vehrecon_jax.detect.box_correction`) on rendered scenes of the learning split only.

    python experiments/learn_box_correction.py --root LEARN_ROOT --out FILE \\
        [--check-root OTHER_LEARN_ROOT] [--held-out split.json] [--config FILE] [--frames N] \\
        [--report FILE]

Runs the scene layout and the configured stereo detector (its rules and cluster verifier; any
``box_correction`` of the config is switched off) on every labelled frame, pairs each labelled
vehicle of ``[detect] label_types`` with the detection of largest 2D IoU (>= 0.5, each detection
used once), fits the table of median edge offsets over depth bins and reports the matched pairs' IoU
with the label box before and after, by distance, on ``--root`` and on ``--check-root``
(other learning frames, not in the fit). Never run it on the held-out benchmark: ``--held-out``
(the ``split.json`` of ``experiments/cad_split.py``) refuses scenes that show a held-out mesh.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vehrecon_jax.config import load_config
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.detect.box_correction import (
    EDGES,
    correct_box,
    fit_box_correction,
    write_box_correction,
)
from vehrecon_jax.detect.detection import box_iou
from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES
from vehrecon_jax.pipeline import stages
from vehrecon_jax.runs.term_weights import check_split, scene_models

DISTANCE_BINS_M = ((0.0, 15.0), (15.0, 25.0), (25.0, 35.0), (35.0, 80.0))


def matched_pairs(root: Path, config, frames: int | None = None) -> dict:
    """(detection box, label box, median depth, f_x, label depth, image shape) of every matched
    vehicle."""
    wanted = {name.lower() for name in config.detect.label_types}
    depth_index = CLUSTER_FEATURES.index("median_depth_m")
    rows = {"detection": [], "label": [], "depth": [], "fx": [], "label_depth": [], "shape": []}
    labelled = [f for f in KittiDataset(root).frames() if f.has_labels][:frames]
    for frame in tqdm(labelled, desc=f"frames of {root}", unit="frame"):
        left, right = frame.load_stereo()
        rig = frame.load_calib().rig
        labels = [label for label in frame.load_labels() if label.type.lower() in wanted]
        layout = stages.frame_layout(left, right, rig, config)
        detections = stages.detect(layout, rig, config.detect, image_shape=left.shape[:2])
        pairs = sorted(
            (
                (box_iou(d.box, label.bbox), i, j)
                for i, d in enumerate(detections)
                for j, label in enumerate(labels)
            ),
            reverse=True,
        )
        used_d, used_l = set(), set()
        for iou, i, j in pairs:
            if iou < 0.5:
                break
            if i in used_d or j in used_l:
                continue
            used_d.add(i)
            used_l.add(j)
            rows["detection"].append(detections[i].box)
            rows["label"].append(labels[j].bbox)
            rows["depth"].append(detections[i].features[depth_index])
            rows["fx"].append(float(rig.fx))
            rows["label_depth"].append(float(labels[j].location[2]))
            rows["shape"].append(left.shape[:2])
    return {key: np.asarray(value, np.float64) for key, value in rows.items()}


def iou_report(pairs: dict, correction=None) -> dict:
    """Median IoU of the matched pairs with their labels (corrected boxes when given), by the
    label's distance, and the median edge offsets (label - box) in pixels. The boxes are
    corrected in their own frame's image, as the pipeline does (an edge on the border stays)."""
    boxes = pairs["detection"]
    if correction is not None:
        boxes = np.array(
            [
                correct_box(b, z, correction, tuple(shape))
                for b, z, shape in zip(boxes, pairs["depth"], pairs["shape"], strict=True)
            ]
        )
    ious = np.array([box_iou(b, g) for b, g in zip(boxes, pairs["label"], strict=True)])
    offsets = pairs["label"] - boxes
    out = {"n": int(len(ious)), "median_iou": float(np.median(ious)), "by_distance": []}
    for low, high in DISTANCE_BINS_M:
        inside = (pairs["label_depth"] >= low) & (pairs["label_depth"] < high)
        if not inside.any():
            continue
        out["by_distance"].append(
            {
                "bin_m": [low, high],
                "n": int(inside.sum()),
                "median_iou": float(np.median(ious[inside])),
                "iou_at_least_0.7": float(np.mean(ious[inside] >= 0.7)),
                "median_offset_px": dict(
                    zip(EDGES, np.median(offsets[inside], axis=0).tolist(), strict=True)
                ),
            }
        )
    return out


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, required=True, help="learning scenes to fit on")
    parser.add_argument("--check-root", type=Path, help="other learning scenes, to check on")
    parser.add_argument("--config", type=Path, help="TOML config (the detector's rules)")
    parser.add_argument("--frames", type=int, help="the first N labelled frames of --root")
    parser.add_argument("--out", type=Path, required=True, help="the correction file")
    parser.add_argument("--report", type=Path, help="report JSON (default: OUT.report.json)")
    parser.add_argument("--held-out", type=Path, help="split.json: refuse held-out meshes")
    args = parser.parse_args(argv)
    if args.held_out is not None:
        for root in (args.root, args.check_root):
            if root is not None:
                check_split(root, args.held_out)
    config = load_config(args.config)
    config = dataclasses.replace(
        config, detect=dataclasses.replace(config.detect, box_correction="")
    )
    fit_pairs = matched_pairs(args.root, config, args.frames)
    provenance = {
        "made_by": "experiments/learn_box_correction.py",
        "root": str(args.root),
        "frames": args.frames,
        "config": str(args.config) if args.config else "package default",
        "detect": dataclasses.asdict(config.detect),
        "pairs": int(len(fit_pairs["depth"])),
        "meshes": sorted({m for names in scene_models(args.root).values() for m in names}),
        "check_root": str(args.check_root) if args.check_root else None,
        "check_meshes": sorted(
            {m for names in scene_models(args.check_root).values() for m in names}
        )
        if args.check_root
        else [],
        "held_out_checked": str(args.held_out) if args.held_out else None,
    }
    correction = fit_box_correction(
        fit_pairs["detection"], fit_pairs["label"], fit_pairs["depth"], provenance=provenance
    )
    report = {
        "correction": {
            "depth_knots_m": correction.depth_knots_m,
            "offsets_px": correction.offsets_px,
        },
        "fit": {"before": iou_report(fit_pairs), "after": iou_report(fit_pairs, correction)},
    }
    if args.check_root:
        check_pairs = matched_pairs(args.check_root, config)
        report["check"] = {
            "root": str(args.check_root),
            "before": iou_report(check_pairs),
            "after": iou_report(check_pairs, correction),
        }
    write_box_correction(args.out, correction)
    report_path = args.report or args.out.with_name(args.out.name + ".report.json")
    atomic_write_text(report_path, json.dumps(report, indent=1) + "\n")
    for name in ("fit", "check"):
        if name in report:
            before, after = report[name]["before"], report[name]["after"]
            print(
                f"{name}: {before['n']} pairs, median IoU {before['median_iou']:.3f} -> "
                f"{after['median_iou']:.3f}; by distance: "
                + ", ".join(
                    f"{b['bin_m'][0]:.0f}-{b['bin_m'][1]:.0f} m {b['median_iou']:.3f} -> "
                    f"{a['median_iou']:.3f}"
                    for b, a in zip(before["by_distance"], after["by_distance"], strict=True)
                )
            )
    for depth, row in zip(correction.depth_knots_m, correction.offsets_px, strict=True):
        print(f"Z {depth:5.1f} m: offsets x1 y1 x2 y2 {np.round(row, 2).tolist()} px")
    return 0


if __name__ == "__main__":
    sys.exit(main())
