"""``vehrecon detect``: vehicle boxes and masks of a stereo frame, written as a detections file."""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES, output_file
from vehrecon_jax.config import appearance_verifier_path, load_config
from vehrecon_jax.data.kitti import read_calib, read_labels, read_stereo_pair, write_image
from vehrecon_jax.detect.detections_file import read_detections, write_detections
from vehrecon_jax.detect.from_labels import detections_from_labels
from vehrecon_jax.detect.overlay import detections_overlay
from vehrecon_jax.errors import InputError
from vehrecon_jax.pipeline import stages
from vehrecon_jax.stereo.scene_layout import scene_layout

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "detect",
        help=SUMMARIES["detect"],
        description="Detect vehicles in the left image and write them in the detections format "
        "(docs/detections_format.md). Sources: 'stereo' (ground removal and bird's-eye "
        "clustering, then the learned verifiers the config turns on: [detect] verifier, "
        "appearance_verifier), 'labels' (KITTI label file given with --labels; masks = box "
        "pixels whose stereo point lies in the 3D box), or a detections file to re-read "
        "(validates and re-writes it).",
    )
    parser.add_argument("--left", type=Path, required=True, help="left (reference) image")
    parser.add_argument("--right", type=Path, required=True, help="right image")
    parser.add_argument("--calib", type=Path, required=True, help="KITTI calibration (P2, P3)")
    parser.add_argument(
        "--out", type=output_file(".json"), required=True, help="output detections JSON"
    )
    parser.add_argument("--source", help="stereo | labels | PATH (overrides [detect].source)")
    parser.add_argument("--labels", type=Path, help="KITTI label file, for --source labels")
    parser.add_argument(
        "--mask-format",
        choices=("rle", "png"),
        default="rle",
        help="how masks are stored: COCO run-length strings inside the JSON, or one PNG per "
        "detection beside it",
    )
    parser.add_argument(
        "--overlay",
        type=output_file(".png", ".jpg", ".jpeg"),
        help="also save the detections drawn on the image",
    )
    parser.add_argument("--config", type=Path, help="TOML config")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    config = load_config(args.config)
    source = args.source or config.detect.source
    if args.labels is not None and source != "labels":
        raise InputError("--labels", f"only read with --source labels (the source is {source!r})")
    left, right = read_stereo_pair(args.left, args.right)
    rig = read_calib(args.calib).rig
    image_shape = left.shape[:2]
    if source == "stereo":
        # the frame's own detector stage: the rules, then the verifiers the config turns on
        # ([detect] verifier on the clusters, appearance_verifier on the CNN's heatmaps), then
        # the box correction ([detect] box_correction)
        detect = dataclasses.replace(config.detect, source="stereo")
        config = dataclasses.replace(config, detect=detect)
        layout = stages.frame_layout(left, right, rig, config)
        detections = stages.detect(layout, rig, detect)
        if appearance_verifier_path(detect) is not None:
            from vehrecon_jax.pipeline.cache import reconstructor_for

            detections = reconstructor_for(config).detector_output(
                left, right, rig, layout, detections
            )
        else:
            detections = stages.correct_boxes(detections, image_shape, detect)
    elif source == "labels":
        if args.labels is None:
            raise InputError("--labels", "source 'labels' needs a KITTI label file (--labels FILE)")
        layout = scene_layout(left, right, rig, config.stereo, config.scene)
        detections = detections_from_labels(
            read_labels(args.labels), layout.cloud, rig, config.detect, source=str(args.labels)
        )
    else:
        detections = read_detections(source, image_shape)
    write_detections(
        args.out, detections, image_shape, image=str(args.left), mask_format=args.mask_format
    )
    print(f"{args.out}: {len(detections)} detections ({source})")
    if args.overlay:
        write_image(args.overlay, detections_overlay(left, detections))
    return 0
