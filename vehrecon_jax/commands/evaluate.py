"""``vehrecon evaluate``: the KITTI devkit's detection block (bbox / bev / 3d AP and AOS, R11 and
R40) and the paper's pose and shape tables for a folder of KITTI-format predictions (see
:mod:`vehrecon_jax.eval.kitti_results` and :mod:`vehrecon_jax.eval.devkit_block`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES, output_file
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.errors import InputError
from vehrecon_jax.eval.devkit_block import devkit_text, few_objects_warnings
from vehrecon_jax.eval.kitti_results import (
    DEFAULT_POSE_TYPES,
    MATCH_TYPES,
    evaluate_folder,
    read_split,
)
from vehrecon_jax.eval.matching import DEFAULT_MATCH_IOU
from vehrecon_jax.eval.tables import markdown_report
from vehrecon_jax.runs.manifest import frame_ids_option


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "evaluate",
        help=SUMMARIES["evaluate"],
        description="Reads PRED/label_2/<id>.txt (KITTI result rows with score) and the "
        "reference labels of the same frames under GT_ROOT. Prints the KITTI devkit's detection "
        "block (Car AP for bbox, bev and 3d, and AOS; R11 and R40; overlaps 0.7/0.7/0.7 and "
        "0.7/0.5/0.5; easy, moderate, hard), then the paper's tables as Markdown (t25, t50, "
        "t75, theta5, theta10, theta22.5, t75+theta5, median and MAD of the position and "
        "heading errors, lateral/longitudinal, distance bins, dimension errors, Velodyne RMSE). "
        "With --json, writes all of it as one JSON object per difficulty plus 'devkit'.",
    )
    parser.add_argument("--pred", type=Path, required=True, help="prediction folder (label_2/)")
    parser.add_argument(
        "--gt",
        type=Path,
        required=True,
        metavar="GT_ROOT",
        help="reference root: a KITTI-layout folder with label_2/ (or training/label_2/)",
    )
    parser.add_argument(
        "--json", type=output_file(".json"), help="also write every figure to this JSON file"
    )
    parser.add_argument(
        "--split",
        type=Path,
        help="evaluate only the frame ids listed in this file, one per line (KITTI's "
        "ImageSets/val.txt layout)",
    )
    parser.add_argument(
        "--plots",
        type=Path,
        metavar="DIR",
        help="write error figures here: heading-error histogram, cumulative position and "
        "heading error curves and errors by distance (moderate cars), one curve per "
        "prediction folder (--pred and each --compare)",
    )
    parser.add_argument(
        "--compare",
        action="append",
        default=[],
        metavar="NAME=PRED",
        help="another prediction folder drawn beside --pred in the --plots figures "
        "(repeatable), e.g. --compare base=runs/base",
    )
    parser.add_argument(
        "--name",
        default="pred",
        help="the name of --pred in the --plots legends",
    )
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
    if args.frames and args.split:
        raise InputError("--split", "give either --frames or --split, not both")
    frames = frame_ids_option(args.frames)
    if args.split:
        frames = read_split(args.split)
    compare = [_named_folder(text) for text in args.compare]
    if compare and not args.plots:
        raise InputError("--compare", "only used by the --plots figures; add --plots DIR")
    settings = dict(
        frames=frames,
        missing="refuse" if args.refuse_missing else "miss",
        match_iou=args.match_iou,
        velodyne=args.velodyne,
        box_margin_m=args.box_margin,
        pose_types=pose_types,
        per_vehicle=bool(args.plots),
    )
    results = evaluate_folder(args.pred, args.gt, **settings)
    results["settings"]["pred"] = str(args.pred)
    results["settings"]["gt"] = str(args.gt)
    if args.split:
        results["settings"]["split"] = str(args.split)
    from vehrecon_jax.eval.detector import detector_report, detector_table, run_detector_frames

    detector_frames = run_detector_frames(args.pred, args.gt, frames)
    if detector_frames is not None:
        results["detector"] = detector_report(detector_frames)
    if args.json:
        atomic_write_text(args.json, json.dumps(results, indent=2, allow_nan=False) + "\n")
    print(devkit_text(results["devkit"]))
    print(markdown_report(results), end="")
    if detector_frames is not None:
        print("\n### The detector's boxes, before fitting (IoU with the labelled vehicles)\n")
        print(detector_table(results["detector"]))
    for line in few_objects_warnings(results["devkit"]):
        print(f"warning: {line}", file=sys.stderr)
    if args.plots:
        runs = {args.name: results["vehicles"]}
        for name, folder in compare:
            if name in runs:
                raise InputError("--compare", f"the name {name!r} is given twice")
            runs[name] = evaluate_folder(folder, args.gt, **settings)["vehicles"]
        from vehrecon_jax.eval.figures import error_figures

        for path in error_figures(args.plots, runs):
            print(f"wrote {path}")
    absent = results["missing_predictions"]
    if absent:
        shown = ", ".join(absent[:10]) + (", ..." if len(absent) > 10 else "")
        print(
            f"warning: {len(absent)} reference frame(s) have no prediction file, their cars "
            f"count as misses: {shown}",
            file=sys.stderr,
        )
    return 0


def _named_folder(text: str) -> tuple[str, Path]:
    name, sep, folder = text.partition("=")
    if not sep or not name.strip() or not folder.strip():
        raise InputError("--compare", f"expected NAME=PRED, got {text!r}")
    return name.strip(), Path(folder.strip())
