"""``vehrecon scene-crops``: CNN training crops cut from rendered street scenes of CAD meshes.

Renders frames with the benchmark's scene renderer from the CAD meshes of ``--cad`` (give the
learning part of ``experiments/cad_split.py``, never the held-out part), with the appearance
randomised, and cuts every labelled vehicle at its KITTI-style label box (visible silhouette,
truncated and occluded cars included); see :mod:`vehrecon_jax.cnn.scene_crops`. Output:

    OUT/manifest.json         settings, seed, meshes, type classes, shard list
    OUT/shard_00000.npz ...   crops of frames [k F, (k + 1) F), F = --frames-per-shard
    OUT/cad_keypoints/        registered keypoints of the meshes (unless --registrations)

Frame i depends only on (--seed, i, meshes, settings), so the data do not depend on
``--workers``; a stopped run continues with ``--resume`` (existing shards are kept, the settings
must match). ``vehrecon train-cnn --crops OUT`` trains on the shards. ``--templates SEED`` adds
the template vehicles of ``template_exemplars(SEED)`` to the meshes (alone, without ``--cad``, it
renders template vehicles only); their keypoints are their vertices, a type the network lacks
('sports' for a CAD-type network) is stored as -1 and trains no type loss.

    vehrecon scene-crops --cad /data/cad_split/learn --asm /data/asm_learn.npz \\
        --out /data/crops_train --frames 3000 --seed 0 --workers 2
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import logging
import time
from pathlib import Path

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.errors import InputError

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "scene-crops",
        help=SUMMARIES["scene-crops"],
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--cad", type=Path, nargs="+", default=[], help="CAD mesh folders")
    parser.add_argument(
        "--templates",
        type=int,
        metavar="SEED",
        help="also place the 36 template vehicles of template_exemplars(SEED) (the embedded "
        "default's procedural family; the demo uses seed 12345, the template shape model seed 0)",
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder of the shards")
    parser.add_argument("--frames", type=int, default=1000, help="frames to render (default 1000)")
    parser.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    parser.add_argument("--workers", type=int, default=1, help="parallel processes (default 1)")
    parser.add_argument(
        "--frames-per-shard", type=int, default=50, help="frames per shard file (default 50)"
    )
    parser.add_argument(
        "--asm",
        type=Path,
        help="shape model whose type list names the type classes (default: the configured one)",
    )
    parser.add_argument("--config", type=Path, help="TOML config (its [shape] section is used)")
    parser.add_argument("--crop-size", type=int, default=64, help="crop size S (default 64)")
    parser.add_argument(
        "--no-randomise", action="store_true", help="the benchmark's look, no randomisation"
    )
    parser.add_argument(
        "--depth-channel",
        action="store_true",
        help="also render the right view, match it (the pipeline's SGBM) and store each crop's "
        "relative-depth channel (for train-cnn --depth-channel)",
    )
    parser.add_argument("--registrations", type=Path, help="CAD registration cache folder")
    parser.add_argument("--resume", action="store_true", help="keep the shards already written")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


_JOB = None


class ShardJob:
    """Renders and writes one shard (all crops of its frames)."""

    def __init__(self, library, keypoints_of, type_names, settings, seed, out, frames_per_shard):
        self.library, self.keypoints_of, self.type_names = library, keypoints_of, type_names
        self.settings, self.seed, self.out = settings, seed, Path(out)
        self.frames_per_shard = frames_per_shard

    def __call__(self, task: tuple[int, int, int]) -> tuple[int, int]:
        from vehrecon_jax.cnn.scene_crops import frame_crops, shard_path, stack_crops, write_shard

        shard, first, last = task
        crops = []
        for index in range(first, last):
            crops += frame_crops(
                index, self.seed, self.library, self.keypoints_of, self.type_names, self.settings
            )
        arrays = stack_crops(crops, self.settings.crop_size, self.settings.depth_channel)
        write_shard(shard_path(self.out, shard), arrays)
        return shard, len(crops)


def vehicle_library(cad, template_seed):
    """The meshes of the CAD folders, then the template vehicles of ``template_seed`` (if any)."""
    from vehrecon_jax.synth.vehicles import load_vehicle_library, template_vehicle_library

    library = load_vehicle_library(cad) if cad else []
    if template_seed is not None:
        library += template_vehicle_library(template_seed)
    return library


def keypoints_function(cache):
    """VehicleModel -> keypoints: a template's vertices, a CAD mesh's registration (cached)."""
    from vehrecon_jax.synth.vehicles import registered_keypoints_function, template_keypoints

    registered = registered_keypoints_function(cache)

    def keypoints_of(model):
        if model.source == "" and model.name.startswith("template-"):
            return template_keypoints(model)
        if registered is None:
            raise InputError("--cad", "the CAD registration (shape annotation) is unavailable")
        return registered(model)

    return keypoints_of


def _init_worker(cad, template_seed, cache, type_names, settings, seed, out, frames_per_shard):
    global _JOB
    _JOB = ShardJob(
        vehicle_library(cad, template_seed),
        keypoints_function(cache),
        type_names,
        settings,
        seed,
        out,
        frames_per_shard,
    )


def _run_shard(task):
    return _JOB(task)


def _type_names(args) -> tuple[str, ...]:
    from vehrecon_jax.config import load_config
    from vehrecon_jax.shape import load_shape_model_from_config

    overrides = {"shape": {"asm_path": str(args.asm)}} if args.asm else None
    config = load_config(args.config, overrides)
    return tuple(load_shape_model_from_config(config.shape).type_names)


def run(args: argparse.Namespace) -> int:
    from tqdm import tqdm

    from vehrecon_jax.cnn.scene_crops import SceneCropSettings, shard_path
    from vehrecon_jax.data.atomic import atomic_write_text

    if not args.cad and args.templates is None:
        raise InputError("--cad", "give CAD mesh folders, --templates SEED, or both")
    if args.frames < 1:
        raise InputError("--frames", f"must be >= 1, got {args.frames}")
    if args.workers < 1:
        raise InputError("--workers", f"must be >= 1, got {args.workers}")
    if args.frames_per_shard < 1:
        raise InputError("--frames-per-shard", f"must be >= 1, got {args.frames_per_shard}")
    if args.crop_size < 16 or args.crop_size % 16:
        raise InputError("--crop-size", f"must be a multiple of 16, got {args.crop_size}")
    settings = SceneCropSettings(
        crop_size=args.crop_size,
        randomise=not args.no_randomise,
        depth_channel=args.depth_channel,
    )
    type_names = _type_names(args)
    library = vehicle_library(args.cad, args.templates)
    unknown = sorted({m.fine_type for m in library if m.source} - set(type_names))
    if unknown:
        raise InputError(args.cad[0], f"mesh types {unknown} are not among the types {type_names}")
    untyped = sorted({m.fine_type for m in library} - set(type_names))
    if untyped:
        log.info("template types %s are not network types: their crops get type -1", untyped)
    out = args.out
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    cache = args.registrations or out / "cad_keypoints"
    keypoints_of = keypoints_function(cache)
    for model in tqdm(library, desc="register meshes", disable=args.quiet, leave=False):
        keypoints_of(model)  # once here, so that workers only read the cache

    manifest = {
        "generator": "vehrecon scene-crops",
        "seed": args.seed,
        "frames": args.frames,
        "frames_per_shard": args.frames_per_shard,
        "settings": dataclasses.asdict(settings),
        "type_names": list(type_names),
        "cad_folders": [str(p) for p in args.cad],
        "template_seed": args.templates,
        "cad_models": sorted(m.name for m in library),
    }
    manifest_path = out / "manifest.json"
    if manifest_path.is_file():
        old = json.loads(manifest_path.read_text())
        keys = ("seed", "frames_per_shard", "settings", "type_names", "cad_models", "template_seed")
        # compared as JSON reads them back (tuples become lists)
        changed = [k for k in keys if old.get(k) != json.loads(json.dumps(manifest[k]))]
        if not args.resume:
            raise InputError(out, "holds a data set already: --resume to extend it, or a new --out")
        if changed:
            raise InputError(out, f"--resume with other settings than the data set's: {changed}")
    atomic_write_text(manifest_path, json.dumps(manifest, indent=1) + "\n")

    per = args.frames_per_shard
    tasks = [(k, k * per, min((k + 1) * per, args.frames)) for k in range(-(-args.frames // per))]
    todo = [t for t in tasks if not shard_path(out, t[0]).is_file()]
    log.info("%d shards, %d to render (%d frames each)", len(tasks), len(todo), per)
    started = time.perf_counter()
    global _JOB
    if args.workers == 1 or len(todo) < 2:
        _JOB = ShardJob(library, keypoints_of, type_names, settings, args.seed, out, per)
        results = map(_run_shard, todo)
        pool = None
    else:
        import multiprocessing

        pool = multiprocessing.get_context("spawn").Pool(
            args.workers,
            initializer=_init_worker,
            initargs=(
                list(args.cad),
                args.templates,
                cache,
                type_names,
                settings,
                args.seed,
                out,
                per,
            ),
        )
        results = pool.imap_unordered(_run_shard, todo)
    n_crops = 0
    bar = tqdm(total=len(todo), desc="render shards", unit="shard", disable=args.quiet)
    try:
        for _shard, n in results:
            n_crops += n
            bar.update(1)
            bar.set_postfix(crops=n_crops)
    finally:
        bar.close()
        if pool is not None:
            pool.close()
            pool.join()
    elapsed = time.perf_counter() - started
    log.info("%d crops in %d shards, %.0f s", n_crops, len(todo), elapsed)
    print(f"{n_crops} new crops in {len(todo)} shards ({elapsed:.0f} s): {out}")
    return 0
