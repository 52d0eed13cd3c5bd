"""``vehrecon reconstruct``: the method over the frames of a KITTI-layout root.

Writes, per frame, ``OUT/label_2/<id>.txt`` (KITTI label_2 rows with score),
``OUT/json/<id>.json`` (full state, type distribution, energy per term, timings, seed and
settings fingerprint), ``OUT/vehicles/<id>.json``, ``OUT/mesh/<id>_<row>.ply`` (and pictures with
``--pictures``), each atomically, and last ``OUT/manifest/<id>.json`` listing them with their
hashes (:mod:`vehrecon_jax.runs.manifest`): a frame is done only when its manifest checks out, so
``--resume`` after a kill at any moment redoes exactly the unfinished frames. ``OUT/run.json``
holds the run's settings fingerprint (:mod:`vehrecon_jax.runs.fingerprint`: config, seed, shape
model, CNN weights, code version); ``--resume`` with other settings refuses
(``--allow-settings-change`` overrides: frames of the old settings are then redone). A frame that
fails (unreadable image, bad calib, ...) is logged with its file and the problem, its outputs are
removed, it is recorded in ``OUT/failures.json``, and the run goes on; the exit status is then 3
(0: every frame done, 2: usage or input error). Each frame's PRNG key is derived from the seed
and the frame id, so results do not depend on which frames run, in which order, on which worker,
or whether the run was resumed.

``--workers N`` spreads the frames over a local Dask cluster of N worker processes and
``--scheduler ADDRESS`` over an existing Dask cluster (:mod:`vehrecon_jax.distributed`); the
outputs are the serial run's, and each worker process compiles once. The run itself is
:func:`vehrecon_jax.runs.batch.reconstruct_dataset`; this module parses the arguments.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.config import VARIANTS, Config, energy_weights_overrides, load_config
from vehrecon_jax.errors import InputError

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "reconstruct",
        help=SUMMARIES["reconstruct"],
        description="Fit the shape model to every detected vehicle of each frame and write KITTI "
        "label_2 files and JSON states. Frame ids are the stems of image_2/*.png. A frame is "
        "done when OUT/manifest/<id>.json (written last) lists its files; --resume redoes the "
        "others. Exit status: 0 every frame done, 3 some frames failed (OUT/failures.json), "
        "2 usage or input error.",
    )
    parser.add_argument("--root", type=Path, required=True, help="KITTI root (DIR or DIR/training)")
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--frames", help="comma-separated frame ids (default: all)")
    parser.add_argument("--variant", choices=VARIANTS, help="energy variant (default: config's)")
    parser.add_argument(
        "--detector",
        help="stereo | labels | FILE or DIR of detection files (DIR/<id>.json); default: config's",
    )
    parser.add_argument("--config", type=Path, help="TOML config (defaults: see `vehrecon config`)")
    parser.add_argument(
        "--cnn-weights",
        help='CNN weights folder, "shipped" (the package\'s) or "none" (overrides [cnn].weights)',
    )
    parser.add_argument("--asm", help="shape model asset (overrides [shape].asm_path)")
    parser.add_argument(
        "--energy-weights",
        type=Path,
        help="TOML of [energy] w_* weights (e.g. experiments/configs/learned_weights.toml, the "
        "output of `vehrecon learn-weights`) over the config's",
    )
    parser.add_argument("--seed", type=int, help="PRNG seed (overrides the config's)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="skip frames whose manifest checks out (same settings, every file present and "
        "unchanged); refuses when OUT was made with other settings",
    )
    parser.add_argument(
        "--allow-settings-change",
        action="store_true",
        help="with --resume, go on although OUT was made with other settings (the frames made "
        "with them are redone)",
    )
    parser.add_argument("--pictures", action="store_true", help="also write overlays (PNG)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="run the frames on a local Dask cluster of N worker processes (default: serial, "
        "in this process)",
    )
    where.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        help="run the frames on the Dask cluster of this scheduler (e.g. tcp://host:8786); "
        "ROOT, OUT and the config's paths must be the same files on every worker",
    )
    parser.set_defaults(run=run)


def resolve_config(args: argparse.Namespace) -> Config:
    overrides: dict = {}
    if args.variant:
        overrides.setdefault("energy", {})["variant"] = args.variant  # Config adds its refine
    if args.detector:
        overrides.setdefault("detect", {})["source"] = args.detector
    if args.cnn_weights is not None:
        overrides.setdefault("cnn", {})["weights"] = args.cnn_weights
    if args.asm is not None:
        overrides.setdefault("shape", {})["asm_path"] = args.asm
    if args.seed is not None:
        overrides["seed"] = args.seed
    if getattr(args, "energy_weights", None) is not None:
        overrides.setdefault("energy", {}).update(
            energy_weights_overrides(args.energy_weights)["energy"]
        )
    return load_config(args.config, overrides)


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.runs import EXIT_FRAMES_FAILED, EXIT_OK
    from vehrecon_jax.runs.batch import reconstruct_dataset
    from vehrecon_jax.runs.manifest import frame_ids_option

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {args.workers}")
    if args.allow_settings_change and not args.resume:
        raise InputError("--allow-settings-change", "only applies with --resume")
    summary = reconstruct_dataset(
        args.root,
        args.out,
        resolve_config(args),
        frame_ids=frame_ids_option(args.frames),
        resume=args.resume,
        allow_settings_change=args.allow_settings_change,
        pictures=args.pictures,
        workers=args.workers,
        scheduler=args.scheduler,
    )
    failures = summary.failures
    print(
        f"{summary.done} frames reconstructed ({summary.vehicles} vehicles, "
        f"{summary.seconds:.1f} s), {summary.skipped} skipped as done, {len(failures)} failed "
        f"-> {args.out}"
    )
    for frame_id, problem in failures.items():
        print(f"  failed {frame_id}: {problem}")
    if failures:
        print(
            f"exit status {EXIT_FRAMES_FAILED}: {len(failures)} of {len(summary.frames)} frames "
            f"failed (listed in {summary.failures_path})",
            file=sys.stderr,
        )
        return EXIT_FRAMES_FAILED
    return EXIT_OK
