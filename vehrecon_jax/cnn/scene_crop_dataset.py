"""A data set of scene crops on disk (``vehrecon scene-crops``): shards of crops rendered from
street scenes of CAD meshes and template vehicles, a manifest, parallel workers, ``--resume``.

    OUT/manifest.json         settings, seed, meshes, type classes
    OUT/shard_00000.npz ...   crops of frames [k F, (k + 1) F), F = frames per shard
    OUT/cad_keypoints/        registered keypoints of the meshes (unless another cache is named)

Frame i depends only on (seed, i, meshes, settings) (:func:`~vehrecon_jax.cnn.scene_crops.
frame_crops`), so the data do not depend on the number of workers; a stopped run continues
with ``resume`` (existing shards are kept, the settings must match).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import time
from collections.abc import Sequence
from pathlib import Path

from vehrecon_jax.errors import InputError

log = logging.getLogger(__name__)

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


def vehicle_library(cad: Sequence[Path], template_seed: int | None, template_parts="geometric"):
    """The meshes of the CAD folders, then the template vehicles of ``template_seed`` (if any),
    their parts labelled by ``template_parts`` (:data:`vehrecon_jax.synth.TEMPLATE_PARTS`)."""
    from vehrecon_jax.synth.vehicles import load_vehicle_library, template_vehicle_library

    library = load_vehicle_library(cad) if cad else []
    if template_seed is not None:
        library += template_vehicle_library(template_seed, template_parts)
    return library


def keypoints_function(cache: Path):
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
        vehicle_library(cad, template_seed, settings.template_parts),
        keypoints_function(cache),
        type_names,
        settings,
        seed,
        out,
        frames_per_shard,
    )


def _run_shard(task):
    return _JOB(task)


def check_request(
    cad: Sequence[Path],
    template_seed: int | None,
    frames: int,
    workers: int,
    frames_per_shard: int,
    crop_size: int,
) -> None:
    """Raises InputError for a request :func:`render_scene_crops` cannot serve (no vehicles, a
    count below 1, a crop size that is not a multiple of 16), naming the command-line flag."""
    if not cad and template_seed is None:
        raise InputError("--cad", "give CAD mesh folders, --templates SEED, or both")
    for name, value in (
        ("--frames", frames),
        ("--workers", workers),
        ("--frames-per-shard", frames_per_shard),
    ):
        if value < 1:
            raise InputError(name, f"must be >= 1, got {value}")
    if crop_size < 16 or crop_size % 16:
        raise InputError("--crop-size", f"must be a multiple of 16, got {crop_size}")


def render_scene_crops(
    out: Path,
    cad: Sequence[Path],
    template_seed: int | None,
    type_names: tuple[str, ...],
    settings,
    seed: int,
    frames: int,
    frames_per_shard: int = 50,
    workers: int = 1,
    registrations: Path | None = None,
    resume: bool = False,
    progress: bool = True,
) -> tuple[int, int, float]:
    """Renders the shards of ``out`` that are missing; returns (crops written, shards written,
    seconds of rendering, after the meshes' registration).

    Args:
      out: the data set's folder (created).
      cad: CAD mesh folders (the learning part of the split); template_seed: also the template
        vehicles of ``template_exemplars(template_seed)``.
      type_names: the network's type classes (a CAD mesh of another type is an error; a
        template of another type is stored as type -1).
      settings: :class:`~vehrecon_jax.cnn.scene_crops.SceneCropSettings`.
      seed, frames, frames_per_shard: frames ``0 .. frames - 1`` of ``seed``, in shards.
      workers: processes (spawned; each loads the meshes once).
      registrations: the CAD registration cache (default ``out/cad_keypoints``).
      resume: keep the shards of an earlier run with the same settings.
    Raises:
      InputError: the request (:func:`check_request`), unknown mesh types, ``out`` not a
        folder, an existing data set without ``resume`` or with other settings.
    """
    from tqdm import tqdm

    from vehrecon_jax.cnn.scene_crops import shard_path
    from vehrecon_jax.data.atomic import atomic_write_text

    check_request(cad, template_seed, frames, workers, frames_per_shard, settings.crop_size)
    library = vehicle_library(cad, template_seed, settings.template_parts)
    unknown = sorted({m.fine_type for m in library if m.source} - set(type_names))
    if unknown:
        raise InputError(cad[0], f"mesh types {unknown} are not among the types {type_names}")
    untyped = sorted({m.fine_type for m in library} - set(type_names))
    if untyped:
        log.info("template types %s are not network types: their crops get type -1", untyped)
    if out.exists() and not out.is_dir():
        raise InputError(out, "exists and is not a folder")
    out.mkdir(parents=True, exist_ok=True)
    cache = registrations or out / "cad_keypoints"
    keypoints_of = keypoints_function(cache)
    for model in tqdm(library, desc="register meshes", disable=not progress, leave=False):
        keypoints_of(model)  # once here, so that workers only read the cache

    manifest = {
        "generator": "vehrecon scene-crops",
        "seed": seed,
        "frames": frames,
        "frames_per_shard": frames_per_shard,
        "settings": dataclasses.asdict(settings),
        "type_names": list(type_names),
        "cad_folders": [str(p) for p in cad],
        "template_seed": template_seed,
        "cad_models": sorted(m.name for m in library),
    }
    manifest_path = out / "manifest.json"
    if manifest_path.is_file():
        old = json.loads(manifest_path.read_text())
        if isinstance(old.get("settings"), dict):  # a setting added since: its default then
            defaults = json.loads(json.dumps(dataclasses.asdict(type(settings)())))
            old["settings"] = {**defaults, **old["settings"]}
        keys = ("seed", "frames_per_shard", "settings", "type_names", "cad_models", "template_seed")
        # compared as JSON reads them back (tuples become lists)
        changed = [k for k in keys if old.get(k) != json.loads(json.dumps(manifest[k]))]
        if not resume:
            raise InputError(out, "holds a data set already: --resume to extend it, or a new --out")
        if changed:
            raise InputError(out, f"--resume with other settings than the data set's: {changed}")
    atomic_write_text(manifest_path, json.dumps(manifest, indent=1) + "\n")

    per = frames_per_shard
    tasks = [(k, k * per, min((k + 1) * per, frames)) for k in range(-(-frames // per))]
    todo = [t for t in tasks if not shard_path(out, t[0]).is_file()]
    log.info("%d shards, %d to render (%d frames each)", len(tasks), len(todo), per)
    started = time.perf_counter()
    global _JOB
    if workers == 1 or len(todo) < 2:
        _JOB = ShardJob(library, keypoints_of, type_names, settings, seed, out, per)
        results = map(_run_shard, todo)
        pool = None
    else:
        import multiprocessing

        pool = multiprocessing.get_context("spawn").Pool(
            workers,
            initializer=_init_worker,
            initargs=(list(cad), template_seed, cache, type_names, settings, seed, out, per),
        )
        results = pool.imap_unordered(_run_shard, todo)
    n_crops = 0
    bar = tqdm(total=len(todo), desc="render shards", unit="shard", disable=not progress)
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
    return n_crops, len(todo), elapsed
