"""``vehrecon disparity``: dense disparity of a rectified pair in the KITTI format."""

from __future__ import annotations

import argparse
import dataclasses
import time
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES, output_file
from vehrecon_jax.config import load_config
from vehrecon_jax.data.kitti import read_disparity_png, read_stereo_pair, write_disparity_png
from vehrecon_jax.stereo.disparity import compute_disparity
from vehrecon_jax.stereo.disparity_metrics import d1_error


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "disparity",
        help=SUMMARIES["disparity"],
        description="Match a rectified pair (left image = reference) and write the disparity as a "
        "KITTI 16-bit PNG (value = disparity x 256, 0 = invalid). With --ground-truth, also print "
        "the KITTI D1 error and the density.",
    )
    parser.add_argument("--left", type=Path, required=True, help="left (reference) image")
    parser.add_argument("--right", type=Path, required=True, help="right image")
    parser.add_argument(
        "--out", type=output_file(".png"), required=True, help="output disparity PNG"
    )
    parser.add_argument("--matcher", choices=("sgbm", "elas"), help="overrides [stereo].matcher")
    parser.add_argument("--config", type=Path, help="TOML config ([stereo] section)")
    parser.add_argument("--ground-truth", type=Path, help="KITTI disparity PNG to score against")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    stereo = load_config(args.config).stereo
    if args.matcher:
        stereo = dataclasses.replace(stereo, matcher=args.matcher)
    left, right = read_stereo_pair(args.left, args.right)
    start = time.perf_counter()
    disparity = compute_disparity(left, right, stereo)
    seconds = time.perf_counter() - start
    write_disparity_png(args.out, disparity)
    print(
        f"{args.out}: {stereo.matcher} disparity of {left.shape[1]}x{left.shape[0]} "
        f"in {seconds:.3f} s"
    )
    if args.ground_truth:
        score = d1_error(disparity, read_disparity_png(args.ground_truth))
        print(
            f"D1-all {score.d1_all:.2f} % (background-interpolated), D1 on valid "
            f"{score.d1_valid:.2f} %, density {score.density:.1f} %, "
            f"mean |error| {score.mean_abs_error_px:.3f} px"
        )
    return 0
