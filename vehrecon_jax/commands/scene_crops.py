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
('sports' for a CAD-type network) is stored as -1 and trains no type loss. The work is
:func:`vehrecon_jax.cnn.scene_crop_dataset.render_scene_crops`.

    vehrecon scene-crops --cad /data/cad_split/learn --asm /data/asm_learn.npz \\
        --out /data/crops_train --frames 3000 --seed 0 --workers 2
"""

from __future__ import annotations

import argparse
from pathlib import Path

from vehrecon_jax.commands import (
    SUMMARIES,
    add_light_layout_argument,
    add_template_parts_argument,
)
from vehrecon_jax.errors import InputError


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
    add_light_layout_argument(parser)
    add_template_parts_argument(parser)
    parser.add_argument(
        "--box-jitter",
        type=float,
        default=0.0,
        help="cut a share of the crops at boxes around the label box, each edge moved by this "
        "fraction of the box's width or height times a normal draw, as a detector's box differs "
        "from the silhouette (default 0: every crop at its label box, the shipped networks' crops)",
    )
    parser.add_argument(
        "--box-jitter-probability",
        type=float,
        default=0.5,
        help="share of the crops cut at a jittered box, with --box-jitter > 0 (default 0.5)",
    )
    parser.add_argument(
        "--turn-around",
        action="store_true",
        help="turn every vehicle round in place (heading + 180 deg): the frames of the same seed "
        "without it, each vehicle seen from its other end (train on both folders for crop pairs "
        "that differ only in the end shown)",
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


def _type_names(args) -> tuple[str, ...]:
    from vehrecon_jax.config import load_config
    from vehrecon_jax.shape import load_shape_model_from_config

    overrides = {"shape": {"asm_path": str(args.asm)}} if args.asm else None
    config = load_config(args.config, overrides)
    return tuple(load_shape_model_from_config(config.shape).type_names)


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.cnn.scene_crop_dataset import check_request, render_scene_crops
    from vehrecon_jax.cnn.scene_crops import SceneCropSettings

    # checked before the shape model is loaded for the type names, as the command always did
    check_request(
        args.cad, args.templates, args.frames, args.workers, args.frames_per_shard, args.crop_size
    )
    try:
        settings = SceneCropSettings(
            crop_size=args.crop_size,
            randomise=not args.no_randomise,
            light_layout=args.light_layout,
            depth_channel=args.depth_channel,
            box_jitter=args.box_jitter,
            box_jitter_probability=args.box_jitter_probability,
            turn_around=args.turn_around,
            template_parts=args.template_parts,
        )
    except ValueError as exc:
        raise InputError("scene-crops", str(exc)) from None
    n_crops, n_shards, elapsed = render_scene_crops(
        args.out,
        list(args.cad),
        args.templates,
        _type_names(args),
        settings,
        seed=args.seed,
        frames=args.frames,
        frames_per_shard=args.frames_per_shard,
        workers=args.workers,
        registrations=args.registrations,
        resume=args.resume,
        progress=not args.quiet,
    )
    print(f"{n_crops} new crops in {n_shards} shards ({elapsed:.0f} s): {args.out}")
    return 0
