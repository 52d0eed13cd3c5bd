"""The training and validation sets of ``vehrecon train-cnn``: crops rendered from template
vehicles or CAD meshes (:mod:`vehrecon_jax.cnn.training_data`, cached as npz), or read from the
shards of scene crops (:mod:`vehrecon_jax.cnn.scene_crops`), each with a line of provenance for
the weights' ``cnn.json``."""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import numpy as np

from vehrecon_jax.errors import InputError

log = logging.getLogger(__name__)


def cached_dataset(path: Path, render, progress: bool) -> dict[str, np.ndarray]:
    """Loads ``path`` (npz) if present, else renders and stores it."""
    if path.is_file():
        with np.load(path) as data:
            return {k: data[k] for k in data.files}
    data = render(progress)
    from vehrecon_jax.data.atomic import atomic_open

    with atomic_open(path, "wb") as handle:
        np.savez(handle, **data)
    return data


def vehicle_sets(cfg, type_names, cad, val_cad, cache):
    """(train, val) vehicle sets ``(points, types, tag, description)``: templates or CAD."""
    from vehrecon_jax.cnn.training_data import cad_vehicles, template_vehicles

    if (cad is None) != (val_cad is None):
        raise InputError("--cad/--val-cad", "give both (training and held-out CAD meshes) or none")
    if cad is None:
        sets = []
        for seed in (cfg.train_template_seed, cfg.val_template_seed):
            points, types, _ = template_vehicles(seed)
            sets.append((points, types, f"t{seed}", f"template vehicles, seed {seed}"))
        return sets
    sets = []
    for folder in (cad, val_cad):
        points, types, ids = cad_vehicles(folder, type_names, cache)
        digest = hashlib.sha1("\n".join(ids).encode()).hexdigest()[:8]
        sets.append((points, types, f"cad{digest}", f"{len(ids)} CAD meshes of {folder}: {ids}"))
    return sets


def rendered_datasets(cfg, out: Path, progress: bool, sets=None):
    """Rendered (train, val) crops, cached in ``OUT/data``; template vehicles by default."""
    from vehrecon_jax.cnn.training_data import RenderSettings, render_dataset

    settings = RenderSettings(
        crop_size=cfg.input_size,
        keypoint_sigma=cfg.keypoint_sigma,
        wireframe_sigma=cfg.wireframe_sigma,
    )
    if sets is None:
        sets = vehicle_sets(cfg, None, None, None, None)
    (train_pts, train_types, train_tag, _), (val_pts, val_types, val_tag, _) = sets
    tag = f"s{cfg.input_size}"
    train = cached_dataset(
        out / "data" / f"train_{tag}_n{cfg.n_train}_{train_tag}.npz",
        lambda p: render_dataset(train_pts, train_types, cfg.n_train, cfg.seed, settings, p),
        progress,
    )
    val = cached_dataset(
        out / "data" / f"val_{tag}_n{cfg.n_val}_{val_tag}.npz",
        lambda p: render_dataset(val_pts, val_types, cfg.n_val, cfg.seed + 10_000, settings, p),
        progress,
    )
    return train, val


def scene_crop_datasets(crops, val_crops, n_train, n_val, cfg, type_names, cad=None, val_cad=None):
    """(train, val, provenance) from the ``crops`` / ``val_crops`` folders of scene crops (the
    first ``n_train`` / ``n_val`` crops; None: all); ``cad`` / ``val_cad`` must be None.

    Each side is the concatenation of its folders. Where some crop has the type -1 (a vehicle type
    the network lacks), both sides carry ``type_mask`` (:func:`~vehrecon_jax.cnn.scene_crops.
    type_masks`) and ``heatmap_weight`` 1, so such crops add no type loss.
    """
    from vehrecon_jax.cnn.scene_crops import (
        DEPTH_KEY,
        TRAINING_KEYS,
        UNKNOWN_TYPE,
        check_crop_folder,
        load_shards,
        read_manifest,
        type_masks,
    )

    if crops is None or val_crops is None:
        raise InputError("--crops/--val-crops", "give both (training and validation crops)")
    if cad is not None or val_cad is not None:
        raise InputError("--crops", "give either --crops/--val-crops or --cad/--val-cad")
    data, source, manifests = [], {}, {}
    for name, folders, limit in (
        ("train", crops, n_train),  # all crops unless --n-train / --n-val
        ("val", val_crops, n_val),
    ):
        parts, described = [], []
        for folder in folders:
            if not (folder / "manifest.json").is_file():
                raise InputError(folder, "no manifest.json: not written by `vehrecon scene-crops`")
            manifest = read_manifest(folder)
            manifests.setdefault(name, []).append(manifest)
            arrays = load_shards(folder)
            check_crop_folder(
                folder,
                manifest,
                arrays["images"],
                tuple(type_names),
                cfg.input_size,
                "the shape model's",
                " (render with --asm of this shape model)",
            )
            part = {k: arrays[k] for k in TRAINING_KEYS}
            if cfg.depth_channel:
                if DEPTH_KEY not in arrays:
                    raise InputError(
                        folder,
                        "crops have no depth channel: render with scene-crops --depth-channel",
                    )
                part["images"] = np.concatenate([part["images"], arrays[DEPTH_KEY][..., None]], -1)
            parts.append(part)
            templates = manifest.get("template_seed")
            described.append(
                f"{len(arrays['images'])} scene crops of {folder} (seed {manifest.get('seed')}, "
                f"{manifest.get('frames')} frames, meshes {manifest.get('cad_models')}"
                + (f", template vehicles of seed {templates}" if templates is not None else "")
                + ")"
            )
        arrays = {k: np.concatenate([p[k] for p in parts]) for k in TRAINING_KEYS}
        if limit is not None:
            arrays = {k: v[:limit] for k, v in arrays.items()}
        data.append(arrays)
        source[name] = "; ".join(described)
    if any(np.any(d["type"] == UNKNOWN_TYPE) for d in data):
        for d in data:
            d["type_mask"] = type_masks(d["type"], len(type_names))
            d["heatmap_weight"] = np.ones(len(d["type"]), np.float32)

    def meshes(side):
        return {m for manifest in manifests[side] for m in manifest["cad_models"]}

    def seeds(side):
        return {(m["seed"], m.get("template_seed")) for m in manifests[side]}

    if meshes("train") != meshes("val"):
        log.warning("training and validation crops come from different mesh sets")
    if seeds("train") & seeds("val"):
        raise InputError("--val-crops", "has the training crops' seed: the same frames")
    return data[0], data[1], source


def template_type_names() -> tuple[str, ...]:
    """The template vehicles' types (what rendered template crops are labelled with)."""
    from vehrecon_jax.shape.templates import TYPE_NAMES

    return TYPE_NAMES
