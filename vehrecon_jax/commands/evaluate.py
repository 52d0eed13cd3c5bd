"""``vehrecon evaluate``: the paper's pose and shape metrics and the devkit's AP / AOS / OS for a
folder of KITTI-format predictions (see :mod:`vehrecon_jax.eval.kitti_results`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.errors import InputError
from vehrecon_jax.eval.kitti_results import DEFAULT_POSE_TYPES, MATCH_TYPES, evaluate_folder
from vehrecon_jax.eval.matching import DEFAULT_MATCH_IOU
from vehrecon_jax.eval.tables import markdown_report


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help="score KITTI-format predictions against reference labels",
        description="Reads PRED/label_2/<id>.txt (KITTI result rows with score) and the "
        "reference labels of the same frames under KITTI_ROOT; writes one JSON object per "
        "difficulty (easy, moderate, hard) with the paper's columns (t25, t50, t75, theta5, "
        "theta10, theta22_5, t75_theta5, median_t_m, mad_t_m, median_theta_deg, mad_theta_deg, "
        "lateral/longitudinal, distance bins, dimension errors, Velodyne RMSE) and the devkit's "
        "ap, aos, os (percent, 40 recall positions, cars, IoU 0.7), and prints Markdown tables.",
    )
    parser.add_argument("--pred", type=Path, required=True, help="prediction folder (label_2/)")
    parser.add_argument("--gt", type=Path, required=True, help="KITTI root with label_2/")
    parser.add_argument("--json", type=Path, required=True, help="output JSON file")
    parser.add_argument(
        "--match-iou",
        type=float,
        default=DEFAULT_MATCH_IOU,
        help="2D IoU a prediction needs with its reference for the pose "
        f"metrics (default {DEFAULT_MATCH_IOU})",
    )
    parser.add_argument(
        "--velodyne",
        action="store_true",
        help="also the Velodyne-to-surface RMSE (needs KITTI_ROOT/velodyne, "
        "calib with Tr_velo_to_cam and PRED/mesh/<id>_<row>.obj)",
    )
    parser.add_argument(
        "--box-margin",
        type=float,
        default=0.0,
        help="enlarge reference boxes by this many metres per side when "
        "selecting Velodyne points (default 0: inside the box, as the paper)",
    )
    parser.add_argument(
        "--pose-types",
        default=",".join(t.capitalize() for t in DEFAULT_POSE_TYPES),
        help="comma-separated reference types whose pose and shape are evaluated, "
        f"among {', '.join(t.capitalize() for t in MATCH_TYPES)} (default: Car, "
        "as KITTI; rendered benchmarks may add Van,Truck). AP/AOS/OS stay the "
        "devkit's Car evaluation.",
    )
    parser.add_argument(
        "--frames",
        help="comma-separated reference frame ids to evaluate (default: every label_2 file "
        "of --gt)",
    )
    parser.add_argument(
        "--refuse-missing",
        action="store_true",
        help="stop when a reference frame has no prediction file, as the KITTI devkit does "
        "(default: its cars count as misses and the frames are listed)",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    if not 0.0 < args.match_iou <= 1.0:
        raise InputError("--match-iou", f"must be in (0, 1], got {args.match_iou}")
    if args.box_margin < 0:
        raise InputError("--box-margin", f"must not be negative, got {args.box_margin}")
    pose_types = tuple(t.strip().lower() for t in args.pose_types.split(",") if t.strip())
    if not pose_types or not set(pose_types) <= set(MATCH_TYPES):
        raise InputError(
            "--pose-types",
            f"must list types among {', '.join(MATCH_TYPES)}; got {args.pose_types!r}",
        )
    frames = [f.strip() for f in args.frames.split(",") if f.strip()] if args.frames else None
    results = evaluate_folder(
        args.pred,
        args.gt,
        frames=frames,
        missing="refuse" if args.refuse_missing else "miss",
        match_iou=args.match_iou,
        velodyne=args.velodyne,
        box_margin_m=args.box_margin,
        pose_types=pose_types,
    )
    results["settings"]["pred"] = str(args.pred)
    results["settings"]["gt"] = str(args.gt)
    atomic_write_text(args.json, json.dumps(results, indent=2, allow_nan=False) + "\n")
    print(markdown_report(results), end="")
    absent = results["missing_predictions"]
    if absent:
        shown = ", ".join(absent[:10]) + (", ..." if len(absent) > 10 else "")
        print(
            f"warning: {len(absent)} reference frame(s) have no prediction file, their cars "
            f"count as misses: {shown}",
            file=sys.stderr,
        )
    return 0
