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

from vehrecon_jax.commands import SUMMARIES, add_light_layout_argument
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.errors import InputError
from vehrecon_jax.synth.frame_job import FrameJob
from vehrecon_jax.synth.vehicles import registered_keypoints_function as annotation_function

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "synth",
        help=SUMMARIES["synth"],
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
    parser.add_argument(
        "--min-vehicles", type=int, default=1, help="fewest vehicles placed in a frame"
    )
    parser.add_argument(
        "--max-vehicles", type=int, default=8, help="most vehicles placed in a frame"
    )
    parser.add_argument("--no-lidar", action="store_true", help="skip the velodyne sweep")
    add_light_layout_argument(parser)
    parser.add_argument(
        "--workers",
        type=int,
        default=1,
        help="frames rendered in parallel by this many processes (default 1); frames do not "
        "depend on it",
    )
    parser.add_argument(
        "--no-keypoints",
        action="store_true",
        help="skip the ground-truth keypoints (CAD annotation by template registration, a few "
        "seconds per CAD model on first use, cached in OUT/cad_keypoints/)",
    )
    parser.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.synth.frame import SynthConfig
    from vehrecon_jax.synth.vehicles import load_vehicle_library
    from vehrecon_jax.synth.writer import make_folders

    if args.frames < 0:
        raise InputError("--frames", f"must be >= 0, got {args.frames}")
    if not 1 <= args.min_vehicles <= args.max_vehicles <= 255:
        raise InputError("--min-vehicles/--max-vehicles", "need 1 <= min <= max <= 255")
    library = load_vehicle_library(args.cad)
    config = SynthConfig(
        min_vehicles=args.min_vehicles,
        max_vehicles=args.max_vehicles,
        lidar=not args.no_lidar,
        light_layout=args.light_layout,
    )
    keypoints_of = None if args.no_keypoints else annotation_function(args.out / "cad_keypoints")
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
    if keypoints_of is not None:
        from vehrecon_jax.shape.topology import KEYPOINT_NAMES

        manifest["keypoint_names"] = list(KEYPOINT_NAMES)
    atomic_write_text(Path(args.out) / "synth.json", json.dumps(manifest, indent=1))
    if args.workers < 1:
        raise InputError("--workers", f"must be >= 1, got {args.workers}")
    started = time.perf_counter()
    global _JOB
    _JOB = FrameJob(library, config, training, args.seed, keypoints_of)
    indices = range(args.start, args.start + args.frames)
    if args.workers == 1 or args.frames < 2:
        results = map(_run_frame, indices)
    else:
        import multiprocessing

        # spawn (not fork: JAX may already run threads here): each worker loads the CAD
        # library once in its initializer, then receives only frame indices
        pool = multiprocessing.get_context("spawn").Pool(
            args.workers,
            initializer=_init_worker,
            initargs=(
                list(args.cad),
                config,
                training,
                args.seed,
                keypoints_of is not None,
                args.out / "cad_keypoints",
            ),
        )
        results = pool.imap(_run_frame, indices)
    try:
        for index, n_vehicles, n_labels in results:
            log.info("frame %06d: %d vehicles, %d labelled", index, n_vehicles, n_labels)
    finally:
        if args.workers > 1 and args.frames >= 2:
            pool.close()
            pool.join()
    elapsed = time.perf_counter() - started
    if args.frames:
        log.info("%d frames in %.1f s (%.2f frames/s)", args.frames, elapsed, args.frames / elapsed)
    return 0


_JOB = None


def _init_worker(cad, config, training, seed, keypoints, cache_dir) -> None:
    from vehrecon_jax.synth.vehicles import load_vehicle_library

    global _JOB
    keypoints_of = annotation_function(cache_dir) if keypoints else None
    _JOB = FrameJob(load_vehicle_library(cad), config, training, seed, keypoints_of)


def _run_frame(index: int) -> tuple[int, int, int]:
    return _JOB(index)
