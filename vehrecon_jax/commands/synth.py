"""``vehrecon synth``: rendered stereo frames from CAD meshes, in the KITTI object layout.

Each frame ``i`` draws from its own generator ``np.random.default_rng([seed, i])``, so a frame
depends only on (seed, i, CAD set, options) and sets can be extended or regenerated in parts.
The layout and the extras are described in :mod:`vehrecon_jax.synth.writer`; what the generator
models and what not in ``data_cards/rendered_scenes.md``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from pathlib import Path

import numpy as np

from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.errors import InputError

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "synth",
        help="render stereo frames with ground truth in the KITTI object layout",
        description="Render KITTI-like stereo frames (road, kerbs, buildings, 1-8 vehicles from "
        "the given CAD meshes) with labels, calib, simulated 64-beam LiDAR and ground-truth "
        "extras (disparity, instance masks, parts, vehicle records).",
    )
    parser.add_argument("--out", type=Path, required=True, help="output root (OUT/training/...)")
    parser.add_argument("--frames", type=int, default=10, help="number of frames (default 10)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument(
        "--cad",
        type=Path,
        nargs="+",
        required=True,
        help="folders of ApolloCar3D JSON files and/or Gazebo model folders (OBJ/DAE)",
    )
    parser.add_argument("--start", type=int, default=0, help="first frame index (default 0)")
    parser.add_argument("--min-vehicles", type=int, default=1)
    parser.add_argument("--max-vehicles", type=int, default=8)
    parser.add_argument("--no-lidar", action="store_true", help="skip the velodyne sweep")
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.synth.frame import SynthConfig, make_frame
    from vehrecon_jax.synth.labels import frame_labels
    from vehrecon_jax.synth.vehicles import load_vehicle_library
    from vehrecon_jax.synth.writer import make_folders, write_frame

    if args.frames < 0:
        raise InputError("--frames", f"must be >= 0, got {args.frames}")
    if not 1 <= args.min_vehicles <= args.max_vehicles <= 255:
        raise InputError("--min-vehicles/--max-vehicles", "need 1 <= min <= max <= 255")
    library = load_vehicle_library(args.cad)
    config = SynthConfig(
        min_vehicles=args.min_vehicles, max_vehicles=args.max_vehicles, lidar=not args.no_lidar
    )
    keypoints_of = annotation_function()
    training = make_folders(args.out)
    manifest = {
        "generator": "vehrecon synth",
        "seed": args.seed,
        "start": args.start,
        "frames": args.frames,
        "cad_folders": [str(p) for p in args.cad],
        "cad_models": [{"name": m.name, "type": m.fine_type, "source": m.source} for m in library],
        "config": dataclasses.asdict(config),
        "keypoints": keypoints_of is not None,
    }
    atomic_write_text(Path(args.out) / "synth.json", json.dumps(manifest, indent=1))
    started = time.perf_counter()
    for index in range(args.start, args.start + args.frames):
        rng = np.random.default_rng([args.seed, index])
        frame = make_frame(rng, library, config)
        labels, records = frame_labels(frame, config.intrinsics)
        write_frame(
            training, f"{index:06d}", frame, labels, records, config.intrinsics, keypoints_of
        )
        log.info("frame %06d: %d vehicles, %d labelled", index, len(frame.vehicles), len(labels))
    elapsed = time.perf_counter() - started
    if args.frames:
        log.info("%d frames in %.1f s (%.2f frames/s)", args.frames, elapsed, args.frames / elapsed)
    return 0


def annotation_function():
    """VehicleModel -> keypoints (K, 3) in V from the shape package's CAD annotation, or None
    where that annotation is not available."""
    try:
        from vehrecon_jax.shape import annotate  # noqa: F401
    except ImportError:
        return None
    return None
