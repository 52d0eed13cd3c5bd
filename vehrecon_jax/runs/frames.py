"""One frame of a batch run, in whichever process runs it: reconstruct it, write its outputs
(label_2, JSON, vehicle records, meshes, pictures), then its manifest
(:mod:`vehrecon_jax.runs.manifest`).

``reconstruct_frame_task`` is what ``vehrecon reconstruct`` runs per frame, serially or on Dask
workers (:mod:`vehrecon_jax.distributed`); ``process_frame`` is the frame without the run's
bookkeeping (the demo uses it). Each frame's PRNG key (:func:`frame_key`) is derived from the
seed and the frame id, so results do not depend on which frames run, in which order, on which
worker, or whether the run was resumed.
"""

from __future__ import annotations

import json
import logging
import time
import zlib
from pathlib import Path

import jax

from vehrecon_jax.config import Config
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import Frame, KittiDataset, format_label
from vehrecon_jax.energy.total import active_terms
from vehrecon_jax.errors import InputError
from vehrecon_jax.runs.manifest import PICTURE_KINDS

log = logging.getLogger(__name__)


def frame_key(seed: int, frame_id: str) -> jax.Array:
    """The PRNG key of one frame: the run's seed folded with a checksum of the frame id."""
    return jax.random.fold_in(jax.random.PRNGKey(seed), zlib.crc32(frame_id.encode()) & 0x7FFFFFFF)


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
    inputs = [frame.left_path, frame.right_path, frame.calib_path]
    if labels is not None:
        inputs.append(frame.path("label_2", ".txt"))
    if detections_path is not None:
        inputs.append(detections_path)
    if pictures:
        references = labels if labels is not None else _labels_for_pictures(frame)
        if references is not None:  # the pictures draw the reference boxes
            inputs.append(frame.path("label_2", ".txt"))
        files += write_pictures(
            reconstructor, result, left, out / "pictures" / frame.id, references
        )
    return {
        "vehicles": len(result.estimates),
        "seconds": timings["total_s"],
        "files": files,
        "inputs": [p for p in inputs if Path(p).is_file()],
    }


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
    from vehrecon_jax.pipeline.frame import REJECTED_BY_VERIFIER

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
        "skipped_detections": [
            {
                "index": i,
                "reason": r,
                "box": list(result.detections[i].box),
                "score": result.detections[i].score,
                # dropped by [detect] appearance_verifier: the detector's output without it
                "rejected": r.startswith(REJECTED_BY_VERIFIER),
            }
            for i, r in result.skipped
        ],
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
    paths = {kind: Path(f"{prefix}_{kind}.png") for kind in PICTURE_KINDS}
    write_image(paths["wireframes"], overlay)
    cloud = result.layout.cloud.points
    ground_points = result.layout.frame.to_ground(np.asarray(cloud, np.float64))
    references = [
        viz.label_footprint_ground(label, result.rig, result.layout.frame)
        for label in (reference_labels or ())
        if label.type in ("Car", "Van", "Truck")
    ]
    viz.birds_eye(
        paths["bev"],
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
        paths["3d"],
        vehicle_points,
        [(e.keypoints, np.asarray(model.faces)) for e in result.estimates],
        names=names,
    )
    return list(paths.values())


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
    files, inputs = summary.pop("files"), summary.pop("inputs")
    write_manifest(out, frame_id, files, frame_fingerprint(config), inputs)
    return {
        "frame": frame_id,
        "ok": True,
        **summary,
        "pid": os.getpid(),
        "reconstructors": pipeline.reconstructor_count(),
    }


#: Exceptions that mean "this frame's input is bad": recorded in failures.json, the run goes on.
FRAME_FAILURES = (InputError, OSError, ValueError)
