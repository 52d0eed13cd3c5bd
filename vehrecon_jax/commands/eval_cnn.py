"""``vehrecon eval-cnn``: validation figures of trained CNN weights on rendered held-out crops.

Renders ``--n-val`` crops of the held-out template vehicle set the weights were validated on
(``val_template_seed`` in their ``cnn.json``, or ``--template-seed``) at the weights' crop
size, runs the network and reports (:mod:`vehrecon_jax.cnn.metrics`) ``keypoint_pck_0_1``,
``viewpoint_acc_22_5``, ``viewpoint_acc_45``, ``type_top1``, ``type_top2``, ``type_top3`` and
``n_crops``; printed and written to ``--json``.

``--cad DIR`` renders the crops from CAD meshes instead (ApolloCar3D JSON, Gazebo folders, plain
OBJ with sidecars; e.g. the held-out part of ``experiments/cad_split.py``): each mesh is
registered to the shape topology (:func:`vehrecon_jax.shape.annotate.annotate_mesh`, some
seconds per mesh, cached as JSON in ``--registrations``, the cache layout of ``vehrecon synth``)
and the registered vehicle is rendered exactly as the training crops are (the topology surface
with its parts, not the CAD triangles), so the figures measure how the network generalises to
unseen vehicle *shapes*. Types are matched by name to the weights' types.

``--crops DIR [DIR ...]`` renders nothing and evaluates the weights on scene-crop folders
written by ``vehrecon scene-crops`` (e.g. the validation crops of a training run, or crops of
another renderer setting): one entry of figures per folder, keyed by the folder, in ``--json``.
The folders' type list must be the weights' (the shape model they were rendered with).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from vehrecon_jax.commands import SUMMARIES, output_file
from vehrecon_jax.errors import InputError


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "eval-cnn",
        help=SUMMARIES["eval-cnn"],
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--weights", type=Path, required=True, help="weights folder (cnn.json)")
    parser.add_argument("--json", type=output_file(".json"), required=True, help="output JSON file")
    parser.add_argument("--n-val", type=int, help="crops to render (default: as in training)")
    parser.add_argument("--template-seed", type=int, help="template vehicle set to render")
    parser.add_argument("--seed", type=int, default=10_000, help="rendering seed")
    parser.add_argument("--cad", type=Path, help="render crops of the CAD meshes in this folder")
    parser.add_argument(
        "--crops",
        type=Path,
        nargs="+",
        help="evaluate on these scene-crop folders (vehrecon scene-crops) instead of rendering",
    )
    parser.add_argument(
        "--registrations",
        type=Path,
        help="cache folder of the CAD registrations (default: cad_keypoints/ beside --json)",
    )
    parser.add_argument("--batch-size", type=int, default=32, help="crops per forward pass")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=run)


def evaluate_predictor(predictor, data: dict, batch_size: int) -> dict:
    """Figures of :class:`~vehrecon_jax.cnn.metrics.Accumulator` over a rendered data set."""
    from vehrecon_jax.cnn.metrics import Accumulator

    acc = Accumulator()
    n = len(data["images"])
    for start in range(0, n, batch_size):
        raw = {k: v[start : start + batch_size] for k, v in data.items()}
        heat, vp, types = predictor.run_crops(raw["images"].astype(np.float32) / 255.0)
        mode = (np.argmax(vp, axis=-1) + 0.5) * (2 * np.pi / vp.shape[-1])
        acc.add(heat, mode, types, raw)
    return acc.result()


def evaluate_crop_folder(predictor, folder: Path, batch_size: int) -> dict:
    """Figures of the predictor on one ``vehrecon scene-crops`` folder (all its crops)."""
    from vehrecon_jax.cnn.scene_crops import (
        TRAINING_KEYS,
        check_crop_folder,
        load_shards,
        read_manifest,
    )

    arrays = load_shards(folder)  # names the folder when it is no crop folder
    manifest = read_manifest(folder)
    check_crop_folder(
        folder,
        manifest,
        arrays["images"],
        tuple(predictor.type_names) or None,  # weights without a type list: any crop types
        predictor.input_size,
        "the weights'",
    )
    figures = evaluate_predictor(predictor, {k: arrays[k] for k in TRAINING_KEYS}, batch_size)
    figures["light_layout"] = manifest.get("settings", {}).get("light_layout")
    return figures


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.cnn.infer import CNNPredictor
    from vehrecon_jax.cnn.training_data import (
        RenderSettings,
        cad_vehicles,
        render_dataset,
        template_vehicles,
    )
    from vehrecon_jax.data.atomic import atomic_write_text

    predictor = CNNPredictor.from_weights(args.weights)
    if predictor.needs_disparity:
        raise InputError(
            args.weights,
            "takes a depth channel, which the crop renderer has no stereo for: evaluate it on "
            "scenes (experiments/cnn_on_scenes.py)",
        )
    if args.crops is not None:
        if args.cad is not None:
            raise InputError("--crops", "give either --crops or --cad")
        figures = {
            str(folder): evaluate_crop_folder(predictor, folder, args.batch_size)
            for folder in args.crops
        }
        figures = {"weights": str(args.weights), "folders": figures}
        text = json.dumps(figures, indent=2, sort_keys=True)
        print(text)
        atomic_write_text(args.json, text + "\n")
        return 0
    cfg = predictor.meta.get("cnn_config", {})
    n_val = args.n_val if args.n_val is not None else int(cfg.get("n_val", 300))
    if n_val <= 0:
        raise InputError("--n-val", f"must be positive, got {n_val}")
    seed = (
        args.template_seed
        if args.template_seed is not None
        else int(cfg.get("val_template_seed", 1))
    )
    settings = RenderSettings(
        crop_size=predictor.input_size,
        keypoint_sigma=float(cfg.get("keypoint_sigma", 0.02)),
        wireframe_sigma=float(cfg.get("wireframe_sigma", 0.012)),
    )
    if args.cad is not None:
        cache = args.registrations or Path(args.json).resolve().parent / "cad_keypoints"
        points, types, model_ids = cad_vehicles(args.cad, predictor.type_names, cache)
        source = {"cad": str(args.cad), "cad_models": model_ids}
    else:
        points, types, names = template_vehicles(seed)
        if predictor.type_names and tuple(predictor.type_names) != tuple(names):
            raise InputError(
                args.weights, f"weights' types {predictor.type_names} differ from {names}"
            )
        source = {"template_seed": seed}
    data = render_dataset(points, types, n_val, args.seed, settings, progress=not args.quiet)
    figures = evaluate_predictor(predictor, data, args.batch_size)
    figures.update(weights=str(args.weights), render_seed=args.seed, **source)
    text = json.dumps(figures, indent=2, sort_keys=True)
    print(text)
    atomic_write_text(args.json, text + "\n")
    return 0
