"""``vehrecon train-cnn``: render training and validation crops and train the multi-branch CNN.

Training crops are rendered from one set of template vehicles (``[cnn].train_template_seed``),
validation crops from a held-out set (``[cnn].val_template_seed``); see
:mod:`vehrecon_jax.cnn.training_data`. The rendered crops are cached in ``OUT/data`` and the
training state in ``OUT``, so an interrupted run continues with the same command. The weights
(``OUT/weights.msgpack`` last epoch, ``OUT/best/`` best validation loss) carry their configuration
in ``cnn.json``.

``--cad DIR --val-cad DIR2`` trains on crops of CAD meshes instead: the meshes of DIR (e.g. the
learning part of ``experiments/cad_split.py``) for training and those of DIR2 (the held-out part)
for validation, each registered to the shape topology and rendered like the template vehicles
(:func:`vehrecon_jax.cnn.training_data.cad_vehicles`; registrations cached in
``--registrations``, default ``OUT/cad_keypoints``). The type classes are the shape model's.

``--crops DIR --val-crops DIR2`` trains on crops cut from rendered street scenes of CAD meshes
(``vehrecon scene-crops``, :mod:`vehrecon_jax.cnn.scene_crops`): the domain the network is used
on (scene renderer, CAD triangles, KITTI-style silhouette boxes, truncation and occlusion). Both
folders must come from the learning part of the split (for DIR2 another seed, so validation
frames are not training frames): the validation loss picks the ``best/`` weights and drives the
learning-rate schedule, so a held-out folder there would select on the benchmark. Several
folders may follow each flag (e.g. CAD scene crops and template-vehicle scene crops); crops of a
type the network lacks (type -1) train everything but the type branch.

``--depth-channel`` (beyond the paper) trains a network on RGB and the crop's relative depth
from the frame's disparity map (:mod:`vehrecon_jax.cnn.depth_channel`), from scene crops rendered
with ``scene-crops --depth-channel``; ``--init-weights`` of an RGB network of the same
architecture starts it with zero weights on the new channel (the RGB network's outputs exactly).

``--kitti ROOT`` adds the labelled vehicles of a KITTI-layout root (``label_2``: Car, Van,
Truck) to the training crops (:mod:`vehrecon_jax.cnn.kitti_crops`): they train the viewpoint
branch (from alpha) and the type branch (Van -> van, Truck -> truck, Car -> any car type), not
the keypoint branch, which the rendered crops keep training. Validation stays on rendered crops.
``--kitti-repeat K`` counts each KITTI crop K times per epoch (a few real crops beside tens of
thousands of rendered ones).

Every epoch is checkpointed; the same command continues a stopped run (``--no-resume`` starts
afresh). ``OUT/learning_curve.png`` plots the history after each run.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
from pathlib import Path

import numpy as np

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.errors import InputError

log = logging.getLogger(__name__)


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "train-cnn",
        help=SUMMARIES["train-cnn"],
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--out", type=Path, required=True, help="output folder")
    parser.add_argument("--config", type=Path, help="TOML config ([cnn] section is used)")
    parser.add_argument("--width", choices=("narrow", "vgg19"), help="override [cnn].width")
    parser.add_argument("--input-size", type=int, help="crop size (multiple of 16)")
    parser.add_argument("--epochs", type=int, help="training epochs (default: [cnn] epochs, 30)")
    parser.add_argument(
        "--batch-size", type=int, help="crops per step (default: [cnn] batch_size, 50)"
    )
    parser.add_argument(
        "--learning-rate",
        type=float,
        help="Adam step size (default: [cnn] learning_rate, 1e-4, the paper's)",
    )
    parser.add_argument("--n-train", type=int, help="rendered training crops")
    parser.add_argument("--n-val", type=int, help="rendered validation crops")
    parser.add_argument(
        "--time-limit-min",
        type=float,
        help="stop before an epoch once the run's training time, summed over its resumes, "
        "passes this many minutes (a resumed run needs a limit above the time already spent)",
    )
    parser.add_argument(
        "--init-vgg19",
        type=Path,
        help="Keras .h5 or torchvision .pth VGG19 "
        "weights for the input branch (implies --width vgg19, frozen branch)",
    )
    parser.add_argument(
        "--init-weights",
        type=Path,
        help="start from these weights (same architecture, crop size and types), e.g. to "
        "fine-tune shipped weights on new crops",
    )
    parser.add_argument("--cad", type=Path, help="train on crops of the CAD meshes in this folder")
    parser.add_argument("--val-cad", type=Path, help="validate on the CAD meshes in this folder")
    parser.add_argument("--registrations", type=Path, help="CAD registration cache folder")
    parser.add_argument(
        "--crops",
        type=Path,
        nargs="+",
        help="train on the scene crops of these folders (vehrecon scene-crops), concatenated",
    )
    parser.add_argument(
        "--val-crops", type=Path, nargs="+", help="validate on the scene crops of these folders"
    )
    parser.add_argument(
        "--kitti", type=Path, help="also train viewpoint and type on this labelled KITTI root"
    )
    parser.add_argument(
        "--kitti-repeat", type=int, default=1, help="times each KITTI crop counts per epoch"
    )
    parser.add_argument(
        "--depth-channel",
        action="store_true",
        help="beyond the paper: RGB plus the relative-depth channel of the crops (scene crops "
        "rendered with scene-crops --depth-channel; [cnn] depth_channel)",
    )
    parser.add_argument("--no-resume", action="store_true", help="start afresh")
    parser.add_argument("--quiet", action="store_true", help="no progress bars")
    parser.set_defaults(run=run)


def _cnn_config(args):
    from vehrecon_jax.config import load_config

    overrides = {}
    for name, key in (
        ("width", "width"),
        ("input_size", "input_size"),
        ("epochs", "epochs"),
        ("batch_size", "batch_size"),
        ("learning_rate", "learning_rate"),
        ("n_train", "n_train"),
        ("n_val", "n_val"),
    ):
        value = getattr(args, name)
        if value is not None:
            overrides[key] = value
    if args.init_vgg19 is not None:
        overrides.update(width="vgg19", freeze_input_branch=True)
    if getattr(args, "depth_channel", False):
        overrides["depth_channel"] = True
    config = load_config(args.config, {"cnn": overrides} if overrides else None)
    return config


def run(args: argparse.Namespace) -> int:
    import jax

    from vehrecon_jax.cnn.augment import appearance_mirror
    from vehrecon_jax.cnn.model import architecture, init_variables
    from vehrecon_jax.cnn.train import Trainer, fit
    from vehrecon_jax.cnn.training_sets import (
        rendered_datasets,
        scene_crop_datasets,
        template_type_names,
    )
    from vehrecon_jax.cnn.training_sets import vehicle_sets as make_vehicle_sets
    from vehrecon_jax.cnn.weights_import import import_vgg19
    from vehrecon_jax.shape import load_shape_model_from_config
    from vehrecon_jax.shape import topology as topo

    config = _cnn_config(args)
    cfg = config.cnn
    shape = load_shape_model_from_config(config.shape)
    appearance = np.asarray(shape.appearance)
    templates = args.cad is None and args.crops is None and args.val_crops is None
    if templates and tuple(shape.type_names) != tuple(template_type_names()):
        raise InputError(
            args.config or "shape model",
            f"shape model types {shape.type_names} differ from the rendered "
            "template types; train-cnn renders template vehicles",
        )
    if not np.array_equal(appearance, topo.APPEARANCE):
        raise InputError(args.config or "shape model", "appearance keypoints differ from topology")
    mirror = appearance_mirror(appearance, topo.MIRROR)
    preprocessing = cfg.preprocessing
    variables = None
    arch = architecture(
        cfg.width,
        len(appearance),
        len(shape.type_names),
        cfg.viewpoint_levels,
        dropout_rate=cfg.dropout_rate,
        preprocessing=preprocessing,
        input_channels=4 if cfg.depth_channel else 3,
    )
    if cfg.depth_channel and (args.crops is None or args.kitti is not None):
        raise InputError(
            "--depth-channel",
            "needs --crops/--val-crops rendered with scene-crops --depth-channel (and no --kitti)",
        )
    if args.init_vgg19 is not None:
        variables = init_variables(arch, jax.random.key(cfg.seed), cfg.input_size)
        variables, preprocessing = import_vgg19(args.init_vgg19, variables)
        arch = dataclasses.replace(arch, preprocessing=preprocessing)
        cfg = dataclasses.replace(cfg, preprocessing=preprocessing)
    out = args.out
    out.mkdir(parents=True, exist_ok=True)
    if args.crops is not None or args.val_crops is not None:
        train, val, source = scene_crop_datasets(
            args.crops,
            args.val_crops,
            args.n_train,
            args.n_val,
            cfg,
            shape.type_names,
            args.cad,
            args.val_cad,
        )
        vehicle_sets = ((None, None, None, source["train"]), (None, None, None, source["val"]))
    else:
        cache = args.registrations or out / "cad_keypoints"
        vehicle_sets = make_vehicle_sets(cfg, shape.type_names, args.cad, args.val_cad, cache)
        train, val = rendered_datasets(cfg, out, not args.quiet, vehicle_sets)
    kitti_source = None
    if args.kitti is not None:
        from vehrecon_jax.cnn.kitti_crops import concatenate, kitti_crops, with_full_targets
        from vehrecon_jax.cnn.scene_crops import TRAINING_KEYS

        if args.kitti_repeat < 1:
            raise InputError("--kitti-repeat", f"must be >= 1, got {args.kitti_repeat}")
        real = kitti_crops(args.kitti, shape.type_names, cfg.input_size, progress=not args.quiet)
        keys = (*TRAINING_KEYS, "type_mask", "heatmap_weight")
        train = concatenate(
            [with_full_targets(train, len(shape.type_names))] + [real] * args.kitti_repeat, keys
        )
        kitti_source = (
            f"{len(real['images'])} labelled vehicles of {args.kitti} (x{args.kitti_repeat})"
        )
        log.info("training with %s", kitti_source)
    meta = {
        "type_names": list(shape.type_names),
        "keypoint_names": [shape.keypoint_names[i] for i in appearance],
        "cnn_config": dataclasses.asdict(cfg),
        "training_data": {
            "source": (
                "scene crops (vehrecon_jax.cnn.scene_crops)"
                if args.crops
                else "rendered "
                + ("CAD meshes" if args.cad else "template vehicles")
                + " (vehrecon_jax.cnn.training_data)"
            ),
            "n_train": int(len(train["images"])),
            "n_val": int(len(val["images"])),
            "train_vehicles": vehicle_sets[0][3],
            "kitti": kitti_source,
            "val_vehicles": vehicle_sets[1][3],
            "train_template_seed": None if not templates else cfg.train_template_seed,
            "val_template_seed": None if not templates else cfg.val_template_seed,
        },
        "init_vgg19": str(args.init_vgg19) if args.init_vgg19 else None,
    }
    if args.init_weights is not None:
        if args.init_vgg19 is not None:
            raise InputError("--init-weights", "give either --init-weights or --init-vgg19")
        from vehrecon_jax.cnn.checkpoint import load_weights
        from vehrecon_jax.cnn.model import with_input_channels

        init_arch, variables, init_meta = load_weights(args.init_weights)
        if dataclasses.replace(init_arch, input_channels=arch.input_channels) == arch:
            variables = with_input_channels(variables, init_arch, arch.input_channels)
            init_arch = arch
        if init_arch != arch or int(init_meta.get("input_size", 0)) != cfg.input_size:
            raise InputError(
                args.init_weights,
                f"architecture {init_arch} at {init_meta.get('input_size')} px differs from "
                f"this run's {arch} at {cfg.input_size} px",
            )
        if tuple(init_meta.get("type_names", ())) != tuple(shape.type_names):
            raise InputError(args.init_weights, "types differ from the shape model's")
        meta["init_weights"] = str(args.init_weights)
    trainer = Trainer(arch, cfg, mirror, cfg.input_size)
    limit = None if args.time_limit_min is None else 60.0 * args.time_limit_min
    result = fit(
        trainer,
        train,
        val,
        out,
        meta,
        resume=not args.no_resume,
        time_limit_s=limit,
        progress=not args.quiet,
        initial_variables=variables,
    )
    if result["history"]:
        from vehrecon_jax.cnn.figures import learning_curve

        learning_curve(result["history"], out / "learning_curve.png", title=out.name)
        last = result["history"][-1]
        print(
            f"epoch {last['epoch']}: val loss {last['val_loss']:.4f}, "
            f"PCK@0.1 {last['keypoint_pck_0_1']:.3f}, viewpoint@22.5 "
            f"{last['viewpoint_acc_22_5']:.3f}, type top-1 {last['type_top1']:.3f}"
        )
    print(f"weights: {out} (last), {out / 'best'} (best validation loss)")
    return 0
