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
outputs are the serial run's, and each worker process compiles once.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
import zlib
from pathlib import Path

import jax
from tqdm import tqdm

from vehrecon_jax.commands import SUMMARIES
from vehrecon_jax.config import (
    VARIANTS,
    Config,
    dumps_toml,
    energy_weights_overrides,
    load_config,
)
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import Frame, KittiDataset, format_label
from vehrecon_jax.energy.total import active_terms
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
    parser.add_argument("--config", type=Path, help="TOML config (defaults: the paper's values)")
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


def frame_key(seed: int, frame_id: str) -> jax.Array:
    """The PRNG key of one frame: the run's seed folded with a checksum of the frame id."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), zlib.crc32(frame_id.encode()) & 0x7FFFFFFF)


def resolve_config(args: argparse.Namespace) -> Config:
    overrides: dict = {}
    if args.variant:
        overrides.setdefault("energy", {})["variant"] = args.variant
        if args.variant == "full_refine":
            overrides.setdefault("smc", {})["refine"] = True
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


def frame_fingerprint(config: Config) -> str:
    """The settings fingerprint id recorded in every output of a run of ``config``."""
    from vehrecon_jax.runs.fingerprint import fingerprint_id, run_fingerprint

    return fingerprint_id(run_fingerprint(config))


def frame_outputs(out: Path, frame_id: str) -> tuple[Path, Path]:
    return out / "label_2" / f"{frame_id}.txt", out / "json" / f"{frame_id}.json"


def process_frame(reconstructor, frame: Frame, config: Config, out: Path, pictures: bool) -> dict:
    """Runs one frame and writes its outputs; returns its summary. Raises on bad input."""
    started = time.perf_counter()
    left, right = frame.load_stereo()
    calib = frame.load_calib()
    labels = frame.load_labels() if config.detect.source == "labels" else None
    detections_path = None
    if config.detect.source not in ("stereo", "labels"):
        source = Path(config.detect.source)
        detections_path = source / f"{frame.id}.json" if source.is_dir() else source
    result = reconstructor.reconstruct_frame(
        left,
        right,
        calib,
        key=frame_key(config.seed, frame.id),
        labels=labels,
        detections_path=detections_path,
        labels_source=frame.path("label_2", ".txt") if labels is not None else None,
    )
    timings = dict(result.timings, total_s=time.perf_counter() - started)
    provenance = {
        "variant": config.energy.variant,
        "energy_terms": list(active_terms(reconstructor.energy_config)),
        "shape_model": config.shape.asm_path or "default (package asset)",
        "cnn_weights": config.cnn.weights_path or None,
        "detector": config.detect.source,
        "seed": config.seed,
        "fingerprint": frame_fingerprint(config),
    }
    files = write_frame_outputs(reconstructor, result, frame, out, timings, provenance)
    if pictures:
        references = labels if labels is not None else _labels_for_pictures(frame)
        files += write_pictures(
            reconstructor, result, left, out / "pictures" / frame.id, references
        )
    return {"vehicles": len(result.estimates), "seconds": timings["total_s"], "files": files}


def write_frame_outputs(
    reconstructor, result, frame: Frame, out: Path, timings, provenance
) -> list[Path]:
    """label_2, json, vehicles (type distribution + keypoints in V) and meshes of one frame;
    returns the paths written.

    ``OUT/vehicles/<id>.json`` and ``OUT/mesh/<id>_<row>.ply`` (the fitted mesh in V) are what
    ``vehrecon evaluate`` reads for the type, keypoint and Velodyne-to-surface metrics.
    """
    import numpy as np
    import trimesh

    from vehrecon_jax.data.atomic import atomic_write_bytes

    label_path, json_path = frame_outputs(out, frame.id)
    atomic_write_text(label_path, "".join(format_label(e.label) + "\n" for e in result.estimates))
    document = {
        "frame": frame.id,
        "left_image": str(frame.left_path),
        **provenance,
        "ground_plane": {
            "normal": [float(v) for v in result.layout.ground.plane.normal],
            "offset_m": float(result.layout.ground.plane.offset),
        },
        "vehicles": [e.to_json() for e in result.estimates],
        "skipped_detections": [{"index": i, "reason": r} for i, r in result.skipped],
        "timings": timings,
    }
    atomic_write_text(json_path, json.dumps(document, indent=2) + "\n")
    extras = [
        {
            "row": row,
            "type_distribution": dict(
                zip(e.type_names, (float(p) for p in e.type_probs), strict=True)
            ),
            "keypoints_v": np.round(e.keypoints_v, 5).tolist(),
        }
        for row, e in enumerate(result.estimates)
    ]
    vehicles_path = out / "vehicles" / f"{frame.id}.json"
    atomic_write_text(vehicles_path, json.dumps(extras) + "\n")
    written = [label_path, json_path, vehicles_path]
    faces = np.asarray(reconstructor.model.faces)
    for row, estimate in enumerate(result.estimates):
        mesh = trimesh.Trimesh(estimate.keypoints_v, faces, process=False)
        written.append(out / "mesh" / f"{frame.id}_{row}.ply")
        atomic_write_bytes(written[-1], mesh.export(file_type="ply"))
    return written


def _labels_for_pictures(frame: Frame):
    """The frame's reference labels for its pictures, or None (no labels, or unreadable ones:
    the pictures then show no reference, and the run does not fail for a figure)."""
    if not frame.has_labels:
        return None
    try:
        return frame.load_labels()
    except InputError as exc:
        log.warning("pictures of %s without reference boxes: %s", frame.id, exc)
        return None


def write_pictures(reconstructor, result, left, prefix: Path, reference_labels=None) -> list[Path]:
    """Wireframes on the left image, a bird's-eye view (with the reference boxes of
    ``reference_labels`` when the frame has labels) and a 3D view of one frame; returns the
    paths written."""
    import numpy as np

    from vehrecon_jax import viz
    from vehrecon_jax.data.kitti import write_image

    model = reconstructor.model
    states = [e.state for e in result.estimates]
    height = float(result.layout.ground.plane.offset)
    names = [f"{i}" for i in range(len(states))]
    overlay = viz.draw_wireframes(
        left, result.rig, result.layout.frame, model, states, height, names
    )
    write_image(f"{prefix}_wireframes.png", overlay)
    cloud = result.layout.cloud.points
    ground_points = result.layout.frame.to_ground(np.asarray(cloud, np.float64))
    references = [
        viz.label_footprint_ground(label, result.rig, result.layout.frame)
        for label in (reference_labels or ())
        if label.type in ("Car", "Van", "Truck")
    ]
    viz.birds_eye(
        f"{prefix}_bev.png",
        ground_points,
        result.layout.free_space,
        [viz.vehicle_footprint(model, s) for s in states],
        reference_footprints=references,
        extent=(-20, 20, 0, 45),
        names=names,
    )
    vehicle_points = (
        np.concatenate([o.points[np.asarray(o.point_mask)] for o in result.observations])
        if result.observations
        else None
    )
    viz.view_3d(
        f"{prefix}_3d.png",
        vehicle_points,
        [(e.keypoints, np.asarray(model.faces)) for e in result.estimates],
        names=names,
    )
    return [Path(f"{prefix}_{name}.png") for name in ("wireframes", "bev", "3d")]


def reconstruct_frame_task(
    root: str | Path, frame_id: str, config: Config, out: str | Path, pictures: bool
) -> dict:
    """One frame, in whichever process runs it: reconstruct it and write its outputs.

    The Reconstructor comes from :func:`vehrecon_jax.pipeline.reconstructor_for` (one per config
    and process, so a process compiles once for a whole run). Returns ``{"frame", "ok": True,
    "vehicles", "seconds", "pid", "reconstructors"}`` (the last: how many Reconstructors this
    process holds, 1 for a run of one config), or ``{"frame", "ok": False, "problem"}`` for a
    frame whose input is bad; anything else raises.
    """
    import os

    from vehrecon_jax import pipeline
    from vehrecon_jax.runs.manifest import remove_frame_outputs, write_manifest

    reconstructor = pipeline.reconstructor_for(config)
    out = Path(out)
    remove_frame_outputs(out, frame_id)  # nothing of an earlier attempt may stand
    try:
        frame = KittiDataset(root).frame(frame_id)
        summary = process_frame(reconstructor, frame, config, out, pictures)
    except FRAME_FAILURES as exc:
        log.error("frame %s failed: %s", frame_id, exc)
        remove_frame_outputs(out, frame_id)
        return {"frame": frame_id, "ok": False, "problem": str(exc)}
    write_manifest(out, frame_id, summary.pop("files"), frame_fingerprint(config))
    return {
        "frame": frame_id,
        "ok": True,
        **summary,
        "pid": os.getpid(),
        "reconstructors": len(pipeline._DEFAULT_RECONSTRUCTORS),
    }


#: Exceptions that mean "this frame's input is bad": recorded in failures.json, the run goes on.
FRAME_FAILURES = (InputError, OSError, ValueError)


def _frame_results(args: argparse.Namespace, config: Config, dataset: KittiDataset, todo):
    """Yields each frame's task result: serially here, or from Dask workers."""
    if args.workers is None and args.scheduler is None:
        for frame_id in todo:
            yield reconstruct_frame_task(dataset.root, frame_id, config, args.out, args.pictures)
        return
    from vehrecon_jax.distributed import dask_client, reconstruct_frames_distributed

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {args.workers}")
    if not logging.getLogger("vehrecon_jax").isEnabledFor(logging.DEBUG):
        # the in-process scheduler's connection chatter, unless -v
        logging.getLogger("distributed").setLevel(logging.WARNING)
    frames_of_worker: dict[int, list[str]] = {}
    reconstructors_of_worker: dict[int, int] = {}
    with dask_client(args.workers, args.scheduler) as client:
        for result in reconstruct_frames_distributed(
            client, dataset.root, todo, config, args.out, args.pictures
        ):
            if result["ok"]:
                frames_of_worker.setdefault(result["pid"], []).append(result["frame"])
                reconstructors_of_worker[result["pid"]] = result["reconstructors"]
            yield result
    for pid, frames in sorted(frames_of_worker.items()):
        log.info(
            "worker process %d: %d frames (%s), %d Reconstructor(s) built",
            pid,
            len(frames),
            ",".join(sorted(frames)),
            reconstructors_of_worker[pid],
        )


def run(args: argparse.Namespace) -> int:
    from vehrecon_jax.runs import EXIT_FRAMES_FAILED, EXIT_OK
    from vehrecon_jax.runs.manifest import frame_done, frame_ids_option

    if args.workers is not None and args.workers < 1:
        raise InputError("--workers", f"must be at least 1, got {args.workers}")
    if args.allow_settings_change and not args.resume:
        raise InputError("--allow-settings-change", "only applies with --resume")
    config = resolve_config(args)
    dataset = KittiDataset(args.root)
    ids = frame_ids_option(args.frames) or dataset.frame_ids()
    if not ids:
        raise InputError(dataset.root, "no frames (image_2/*.png) to reconstruct")
    out: Path = args.out
    if out.exists() and not out.is_dir():
        raise InputError(out, "--out names an existing file; it must be a folder")
    out.mkdir(parents=True, exist_ok=True)
    fingerprint = _record_settings(out, config, args)
    todo = [i for i in ids if not (args.resume and frame_done(out, i, fingerprint)[0])]
    if len(todo) < len(ids):
        log.info("resuming: %d of %d frames already done", len(ids) - len(todo), len(ids))
    failures_path = out / "failures.json"
    recorded = {}
    if failures_path.is_file():
        try:
            recorded = json.loads(failures_path.read_text())
        except ValueError:
            recorded = {}
    # failures.json is the truth for the folder: a frame done (now or before) has no entry
    recorded = {k: v for k, v in recorded.items() if k not in ids or k in todo}
    failures, done, vehicles, seconds = {}, 0, 0, 0.0
    results = _frame_results(args, config, dataset, todo)
    for result in tqdm(results, total=len(todo), desc="frames", unit="frame", disable=None):
        if not result["ok"]:
            failures[result["frame"]] = result["problem"]
            recorded[result["frame"]] = result["problem"]
        else:
            done += 1
            vehicles += result["vehicles"]
            seconds += result["seconds"]
            recorded.pop(result["frame"], None)
        atomic_write_text(failures_path, json.dumps(recorded, indent=2, sort_keys=True) + "\n")
    if not todo:
        atomic_write_text(failures_path, json.dumps(recorded, indent=2, sort_keys=True) + "\n")
    failures = {frame_id: failures[frame_id] for frame_id in todo if frame_id in failures}
    print(
        f"{done} frames reconstructed ({vehicles} vehicles, {seconds:.1f} s), "
        f"{len(ids) - len(todo)} skipped as done, {len(failures)} failed -> {out}"
    )
    for frame_id, problem in failures.items():
        print(f"  failed {frame_id}: {problem}")
    if failures:
        print(
            f"exit status {EXIT_FRAMES_FAILED}: {len(failures)} of {len(ids)} frames failed "
            f"(listed in {failures_path})",
            file=sys.stderr,
        )
        return EXIT_FRAMES_FAILED
    return EXIT_OK


def _record_settings(out: Path, config: Config, args: argparse.Namespace) -> str:
    """Write OUT/config.toml and OUT/run.json (the settings fingerprint); with --resume, refuse
    a folder made with other settings unless --allow-settings-change. Returns the id."""
    from vehrecon_jax.runs.fingerprint import differences, fingerprint_id, run_fingerprint

    components = run_fingerprint(config)
    fingerprint = fingerprint_id(components)
    for name in ("config.toml", "run.json", "failures.json"):
        for stray in out.glob(f".{name}.*.tmp"):  # left by a killed run's atomic writes
            stray.unlink(missing_ok=True)
    run_path = out / "run.json"
    if run_path.is_file():
        try:
            previous = json.loads(run_path.read_text())
        except ValueError:
            previous = {}
        if previous.get("fingerprint") not in (None, fingerprint):
            changed = differences(previous.get("components", {}), components)
            detail = "; ".join(changed) or "fingerprint differs"
            if args.resume and not args.allow_settings_change:
                raise InputError(
                    out,
                    f"made with other settings ({detail}); resume with the same settings, "
                    "write to another --out, or add --allow-settings-change to redo its frames",
                )
            log.warning("%s was made with other settings (%s): its frames are redone", out, detail)
    header = f"# vehrecon run settings; fingerprint {fingerprint} (run.json lists what it covers)\n"
    atomic_write_text(out / "config.toml", header + dumps_toml(config))
    atomic_write_text(
        run_path,
        json.dumps({"fingerprint": fingerprint, "components": components}, indent=2) + "\n",
    )
    return fingerprint
