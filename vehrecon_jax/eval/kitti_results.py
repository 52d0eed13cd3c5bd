"""Evaluate a folder of KITTI-format predictions against a KITTI-layout ground-truth root.

Inputs
    ``PRED/label_2/<id>.txt``: one row per predicted vehicle in the KITTI result format (16
    fields, the last the score). Every frame with a prediction file is evaluated (an empty file
    means "no vehicle found"), as the devkit evaluates the frames it finds results for.
    ``GT/label_2/<id>.txt`` (or ``GT/training/label_2``): the reference labels. Optional:

    - ``GT/calib/<id>.txt``: the rig (the left camera centre for the viewing rays, and the depth
      sigma of the distance bins; without it the camera-0 origin is used and sigma is None);
    - ``GT/velodyne/<id>.bin`` and ``PRED/mesh/<id>_<row>.{obj,ply,off,stl}``, the fitted mesh
      of prediction row ``row`` (0-based) in its vehicle frame V (x forward, y left, z up,
      origin at the bottom centre): the Velodyne RMSE (``velodyne=True``);
    - ``GT/vehicles/<id>.json`` (written by ``vehrecon synth``: entries with ``label_row``,
      ``type`` and ``keypoints_v``) and ``PRED/vehicles/<id>.json`` (entries with ``row``, or
      listed in label-row order, carrying ``type_distribution`` {type name: probability} and
      ``keypoints_v`` (K, 3) in V): type top-1/2/3 accuracy and the keypoint RMSE. Type names
      are compared case-insensitively; keypoints correspond by index.

Which vehicles count
    AP / AOS / OS: the devkit's rules for class *Car* (:mod:`vehrecon_jax.eval.detection`).
    Pose and shape metrics: per frame, predictions of the vehicle types Car, Van and Truck are
    matched one-to-one to references of those types by 2D IoU
    (:func:`vehrecon_jax.eval.matching.match_by_iou`, IoU >= ``match_iou``); at each difficulty,
    the pairs whose reference is of an evaluated type (``pose_types``, by default Car only, as
    KITTI) and within the level are evaluated. A prediction on a van is thus absorbed by the
    van instead of being matched to a neighbouring car, and vans are ignored by default as the
    devkit ignores them. ``recall`` is the percentage of the level's references of the evaluated
    types that have a partner, ``n`` the number of evaluated pairs, and every percentage of the
    pose table is taken over those ``n`` pairs.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import trimesh

from vehrecon_jax.data.kitti import Calibration, Label, read_calib, read_labels, read_velodyne
from vehrecon_jax.errors import InputError
from vehrecon_jax.eval.detection import FrameObjects
from vehrecon_jax.eval.devkit_block import devkit_evaluation
from vehrecon_jax.eval.difficulty import DIFFICULTIES, within_level
from vehrecon_jax.eval.matching import DEFAULT_MATCH_IOU, match_by_iou
from vehrecon_jax.eval.pose import (
    DEFAULT_UP,
    distance_bin_summary,
    heading_errors_deg,
    lateral_longitudinal_summary,
    pose_summary,
    position_errors,
)
from vehrecon_jax.eval.shape import (
    dimension_errors,
    keypoint_rms,
    keypoint_rmse,
    rmse_summary,
    velodyne_surface_rmse,
)
from vehrecon_jax.eval.vehicle_type import reference_rank
from vehrecon_jax.geometry.camera import SIGMA_DISPARITY_PX
from vehrecon_jax.runs.manifest import check_frame_id

#: Vehicle types that take part in the pose matching (case-insensitive).
MATCH_TYPES = ("car", "van", "truck")
#: Reference types whose pose is evaluated by default (KITTI's class).
DEFAULT_POSE_TYPES = ("car",)
MESH_SUFFIXES = (".obj", ".ply", ".off", ".stl")


@dataclasses.dataclass(frozen=True)
class FramePair:
    """One frame's predictions and references (files already read)."""

    frame_id: str
    predictions: list[Label]
    references: list[Label]
    calib: Calibration | None
    velodyne_path: Path | None
    mesh_dir: Path | None
    prediction_extras: dict = dataclasses.field(default_factory=dict)  # row -> entry
    reference_extras: dict = dataclasses.field(default_factory=dict)  # label row -> entry
    prediction_extras_path: Path | None = None


def read_vehicle_extras(path: Path, reference: bool) -> dict[int, dict]:
    """Per-vehicle extras of a frame, by label row (see the module docstring)."""
    try:
        document = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(path, f"not a readable JSON file ({exc})") from None
    entries = document.get("vehicles") if isinstance(document, dict) else document
    if not isinstance(entries, list):
        raise InputError(path, "expected a list of vehicles (or an object with 'vehicles')")
    extras: dict[int, dict] = {}
    for position, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise InputError(path, f"vehicle {position} is not an object")
        row = entry.get("label_row") if reference else entry.get("row", position)
        if row is None:
            continue  # a rendered vehicle too hidden to get a label row
        if not isinstance(row, int) or row < 0:
            raise InputError(path, f"vehicle {position}: row must be a non-negative integer")
        extras[row] = entry
    return extras


def resolve_label_root(root: str | Path) -> Path:
    """``ROOT/training`` when it holds ``label_2``, else ``ROOT`` itself (which must)."""
    root = Path(root)
    for candidate in (root / "training", root):
        if (candidate / "label_2").is_dir():
            return candidate
    raise InputError(root, "no label_2/ folder (nor training/label_2/): not a KITTI layout")


def read_split(path: str | Path) -> list[str]:
    """Frame ids of a split file (KITTI ``ImageSets/val.txt``: one id per line; blank lines and
    ``#`` comments skipped). An id with a path separator, or a file with no id, is an input
    error naming the file and line."""
    path = Path(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        raise InputError(path, "split file not found") from None
    ids = []
    for number, line in enumerate(text.splitlines(), start=1):
        frame_id = line.split("#", 1)[0].strip()
        if not frame_id:
            continue
        try:
            check_frame_id(frame_id)
        except ValueError as exc:
            raise InputError(f"{path}:{number}", f"not a frame id: {exc}") from None
        ids.append(frame_id)
    if not ids:
        raise InputError(path, "the split file lists no frame id")
    return ids


#: What :func:`load_pairs` does with a reference frame that has no prediction file.
MISSING_POLICIES = ("miss", "refuse")


def missing_predictions(pred_dir: str | Path, gt_root: str | Path, frames=None) -> list[str]:
    """Reference frames (``frames``, default every ``label_2/*.txt`` of the reference root)
    without a prediction file ``pred_dir/label_2/<id>.txt``."""
    gt_dir = resolve_label_root(gt_root)
    reference = (
        sorted(p.stem for p in (gt_dir / "label_2").glob("*.txt"))
        if frames is None
        else list(frames)
    )
    labels_dir = Path(pred_dir) / "label_2"
    return [f for f in reference if not (labels_dir / f"{f}.txt").is_file()]


def load_pairs(
    pred_dir: str | Path, gt_root: str | Path, frames=None, missing: str = "miss"
) -> list[FramePair]:
    """The (prediction, reference) pairs of every reference frame.

    The reference frames are ``frames`` (default: every ``label_2/*.txt`` of ``gt_root``). A
    reference frame without a prediction file is never dropped: ``missing="miss"`` evaluates it
    with no predictions (its cars count as misses, as a failed frame should;
    :func:`evaluate_folder` lists them as ``missing_predictions``), ``"refuse"`` raises, like
    the KITTI devkit.

    Raises:
      InputError: no prediction folder or file, a predicted frame without reference labels, a
        prediction row without a score, or (``refuse``) a reference frame without predictions.
    """
    return _load_pairs(pred_dir, gt_root, frames, missing)[0]


def _load_pairs(pred_dir, gt_root, frames, missing) -> tuple[list[FramePair], list[str]]:
    """:func:`load_pairs` and the reference frames without a prediction file."""
    if missing not in MISSING_POLICIES:
        raise ValueError(f"missing must be one of {MISSING_POLICIES}, got {missing!r}")
    pred_dir = Path(pred_dir)
    labels_dir = pred_dir / "label_2"
    if not labels_dir.is_dir():
        raise InputError(pred_dir, "no label_2/ folder of predictions")
    predicted = sorted(p.stem for p in labels_dir.glob("*.txt"))
    if not predicted:
        raise InputError(labels_dir, "no prediction files (*.txt)")
    gt_dir = resolve_label_root(gt_root)
    absent = missing_predictions(pred_dir, gt_root, frames)
    if absent and missing == "refuse":
        shown = ", ".join(absent[:5]) + (", ..." if len(absent) > 5 else "")
        raise InputError(
            labels_dir,
            f"{len(absent)} reference frame(s) have no prediction file ({shown}); the devkit "
            "refuses such a folder (evaluate --allow-missing counts their cars as misses)",
        )
    if frames is not None:  # predictions outside the requested frames are not evaluated
        predicted = [f for f in predicted if f in set(frames)]
    frame_ids = sorted(set(predicted) | set(absent))
    pairs = []
    for frame_id in frame_ids:
        pred_path = labels_dir / f"{frame_id}.txt"
        predictions = read_labels(pred_path) if pred_path.is_file() else []
        for number, label in enumerate(predictions, start=1):
            if label.score is None:
                raise InputError(
                    f"{pred_path}:{number}", "prediction row has no score (16th field)"
                )
        gt_path = gt_dir / "label_2" / f"{frame_id}.txt"
        if not gt_path.is_file():
            raise InputError(gt_path, f"no reference labels for predicted frame {frame_id}")
        calib_path = gt_dir / "calib" / f"{frame_id}.txt"
        velodyne_path = gt_dir / "velodyne" / f"{frame_id}.bin"
        mesh_dir = pred_dir / "mesh"
        pred_extras_path = pred_dir / "vehicles" / f"{frame_id}.json"
        ref_extras_path = gt_dir / "vehicles" / f"{frame_id}.json"
        pairs.append(
            FramePair(
                frame_id=frame_id,
                predictions=predictions,
                references=read_labels(gt_path),
                calib=read_calib(calib_path) if calib_path.is_file() else None,
                velodyne_path=velodyne_path if velodyne_path.is_file() else None,
                mesh_dir=mesh_dir if mesh_dir.is_dir() else None,
                prediction_extras=read_vehicle_extras(pred_extras_path, reference=False)
                if pred_extras_path.is_file()
                else {},
                reference_extras=read_vehicle_extras(ref_extras_path, reference=True)
                if ref_extras_path.is_file()
                else {},
                prediction_extras_path=pred_extras_path,
            )
        )
    return pairs, absent


def _find_mesh(mesh_dir: Path | None, frame_id: str, row: int) -> Path | None:
    if mesh_dir is None:
        return None
    for suffix in MESH_SUFFIXES:
        path = mesh_dir / f"{frame_id}_{row}{suffix}"
        if path.is_file():
            return path
    return None


def _load_mesh(path: Path) -> tuple[np.ndarray, np.ndarray]:
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as exc:  # trimesh raises many types for unreadable files
        raise InputError(path, f"not a readable mesh ({exc})") from None
    if len(mesh.faces) == 0:
        raise InputError(path, "mesh has no faces")
    return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.faces)


@dataclasses.dataclass
class _MatchedVehicles:
    """Per matched pair: the reference's difficulty flags and every per-vehicle error."""

    in_level: dict = dataclasses.field(default_factory=lambda: {d: [] for d in DIFFICULTIES})
    position: list = dataclasses.field(default_factory=list)
    longitudinal: list = dataclasses.field(default_factory=list)
    lateral: list = dataclasses.field(default_factory=list)
    distance: list = dataclasses.field(default_factory=list)
    heading_deg: list = dataclasses.field(default_factory=list)
    pred_dimensions: list = dataclasses.field(default_factory=list)
    ref_dimensions: list = dataclasses.field(default_factory=list)
    velodyne_rmse: list = dataclasses.field(default_factory=list)
    type_rank: list = dataclasses.field(default_factory=list)  # None where not available
    keypoint_rms: list = dataclasses.field(default_factory=list)  # NaN where not available
    types: list = dataclasses.field(default_factory=list)  # (predicted top type, reference type)
    rows: list = dataclasses.field(default_factory=list)  # (frame id, pred row, ref row)


def _type_rank(pred_extra: dict | None, ref_extra: dict | None, where: Path | None) -> int | None:
    """Rank of the reference type in the predicted distribution (0 = top), or None."""
    if not pred_extra or not ref_extra:
        return None
    distribution, reference = pred_extra.get("type_distribution"), ref_extra.get("type")
    if distribution is None or reference is None:
        return None
    if not isinstance(distribution, dict) or not distribution:
        raise InputError(where, "type_distribution must be a non-empty {name: probability}")
    names = [str(name).lower() for name in distribution]
    if str(reference).lower() not in names:
        return None  # a reference type the model does not know: left out of type_n
    scores = np.array([[float(v) for v in distribution.values()]])
    return int(reference_rank(scores, [names.index(str(reference).lower())])[0])


def _top_type(pred_extra: dict | None) -> str | None:
    """The most probable type of a prediction's ``type_distribution``; None without one or when
    the maximum is shared (a uniform distribution, as without CNN, names no type)."""
    distribution = (pred_extra or {}).get("type_distribution")
    if not isinstance(distribution, dict) or not distribution:
        return None
    scores = {name: float(value) for name, value in distribution.items()}
    best = max(scores.values())
    winners = [name for name, value in scores.items() if value == best]
    return str(winners[0]) if len(winners) == 1 else None


def _keypoint_rms(pred_extra: dict | None, ref_extra: dict | None, where: Path | None) -> float:
    if not pred_extra or not ref_extra:
        return float("nan")
    pred, ref = pred_extra.get("keypoints_v"), ref_extra.get("keypoints_v")
    if pred is None or ref is None:
        return float("nan")
    pred, ref = np.asarray(pred, dtype=np.float64), np.asarray(ref, dtype=np.float64)
    if pred.shape != ref.shape or pred.ndim != 2 or pred.shape[1] != 3:
        raise InputError(
            where, f"keypoints_v {pred.shape} do not correspond to the reference's {ref.shape}"
        )
    return float(keypoint_rms(pred[None], ref[None])[0])


def _of_type(label: Label, types: Sequence[str]) -> bool:
    return label.type.lower() in types


def evaluate_pairs(
    pairs: Sequence[FramePair],
    match_iou: float = DEFAULT_MATCH_IOU,
    velodyne: bool = False,
    box_margin_m: float = 0.0,
    sigma_disparity_px: float = SIGMA_DISPARITY_PX,
    pose_types: Sequence[str] = DEFAULT_POSE_TYPES,
    per_vehicle: bool = False,
) -> dict:
    """Every metric, one summary per difficulty (module docstring); JSON-ready.

    ``per_vehicle=True`` adds ``results["vehicles"]``: one record per matched pair (frame, rows,
    distance, errors, Velodyne RMSE, difficulty flags), e.g. for error-vs-distance figures.
    """
    pose_types = tuple(t.lower() for t in pose_types)
    unknown = set(pose_types) - set(MATCH_TYPES)
    if unknown:
        raise ValueError(f"pose types must be among {', '.join(MATCH_TYPES)}; got {unknown}")
    matched = _MatchedVehicles()
    n_ref = {d: 0 for d in DIFFICULTIES}
    rig = next((pair.calib.rig for pair in pairs if pair.calib is not None), None)
    for pair in pairs:
        for label in pair.references:
            if _of_type(label, pose_types):
                for d in DIFFICULTIES:
                    n_ref[d] += within_level(label.truncated, label.occluded, label.bbox, d)
        pred_rows = [i for i, p in enumerate(pair.predictions) if _of_type(p, MATCH_TYPES)]
        ref_rows = [i for i, r in enumerate(pair.references) if _of_type(r, MATCH_TYPES)]
        matches = match_by_iou(
            np.array([pair.predictions[i].bbox for i in pred_rows]).reshape(-1, 4),
            np.array([pair.references[i].bbox for i in ref_rows]).reshape(-1, 4),
            match_iou,
        )
        matches = [
            (pred_rows[p], ref_rows[r])
            for p, r, _ in matches
            if _of_type(pair.references[ref_rows[r]], pose_types)
        ]
        if not matches:
            continue
        preds = [pair.predictions[p] for p, _ in matches]
        matched.rows.extend((pair.frame_id, p, r) for p, r in matches)
        refs = [pair.references[r] for _, r in matches]
        centre = (0.0, 0.0, 0.0) if pair.calib is None else -np.asarray(pair.calib.rig.offset)
        errors = position_errors(
            [p.location for p in preds], [r.location for r in refs], DEFAULT_UP, centre
        )
        matched.position.extend(errors.euclidean)
        matched.longitudinal.extend(errors.longitudinal)
        matched.lateral.extend(errors.lateral)
        matched.distance.extend(errors.distance)
        matched.heading_deg.extend(
            heading_errors_deg([p.rotation_y for p in preds], [r.rotation_y for r in refs])
        )
        matched.pred_dimensions.extend(p.dimensions for p in preds)
        matched.ref_dimensions.extend(r.dimensions for r in refs)
        for d in DIFFICULTIES:
            matched.in_level[d].extend(
                within_level(r.truncated, r.occluded, r.bbox, d) for r in refs
            )
        matched.velodyne_rmse.extend(
            _velodyne_rmse(pair, matches, box_margin_m) if velodyne else [None] * len(matches)
        )
        for p, r in matches:
            pred_extra, ref_extra = pair.prediction_extras.get(p), pair.reference_extras.get(r)
            where = pair.prediction_extras_path
            matched.type_rank.append(_type_rank(pred_extra, ref_extra, where))
            matched.keypoint_rms.append(_keypoint_rms(pred_extra, ref_extra, where))
            matched.types.append((_top_type(pred_extra), (ref_extra or {}).get("type")))
    frames_detections = [FrameObjects.from_labels(pair.predictions) for pair in pairs]
    frames_references = [FrameObjects.from_labels(pair.references) for pair in pairs]
    devkit = devkit_evaluation(frames_references, frames_detections)
    strict = devkit["blocks"][0]["R40"]
    results: dict = {"devkit": devkit}
    for d in DIFFICULTIES:
        keep = np.array(matched.in_level[d], dtype=bool)
        pick = lambda values, keep=keep: np.asarray(values, dtype=np.float64)[keep]  # noqa: E731
        summary = pose_summary(pick(matched.position), pick(matched.heading_deg))
        summary["n_gt"] = n_ref[d]
        summary["recall"] = None if n_ref[d] == 0 else 100.0 * summary["n"] / n_ref[d]
        summary.update(
            lateral_longitudinal_summary(pick(matched.lateral), pick(matched.longitudinal))
        )
        dims = dimension_errors(
            np.asarray(matched.pred_dimensions, dtype=np.float64).reshape(-1, 3)[keep],
            np.asarray(matched.ref_dimensions, dtype=np.float64).reshape(-1, 3)[keep],
        )
        summary.update({f"dim_{key}": value for key, value in dims.items()})
        rmse = rmse_summary([v for v, k in zip(matched.velodyne_rmse, keep, strict=True) if k])
        summary["velodyne_rmse_median_m"] = rmse["median_m"]
        summary["velodyne_rmse_mean_m"] = rmse["mean_m"]
        summary["velodyne_n"] = rmse["n"]
        ranks = np.array(
            [v for v, k in zip(matched.type_rank, keep, strict=True) if k and v is not None]
        )
        for k in (1, 2, 3):
            summary[f"type_top{k}"] = None if ranks.size == 0 else 100.0 * float(np.mean(ranks < k))
        summary["type_n"] = int(ranks.size)
        keypoint_values = pick(matched.keypoint_rms)
        summary["keypoint_rmse_m"] = keypoint_rmse(keypoint_values)
        summary["keypoint_n"] = int(np.count_nonzero(np.isfinite(keypoint_values)))
        summary["ap"] = strict["bbox"][d]
        summary["aos"] = strict["aos"][d]
        ap, aos = summary["ap"], summary["aos"]
        summary["os"] = None if aos is None or ap <= 0 else 100.0 * aos / ap
        summary["ap_bev"] = strict["bev"][d]
        summary["ap_3d"] = strict["3d"][d]
        summary["by_distance"] = distance_bin_summary(
            pick(matched.distance),
            pick(matched.position),
            pick(matched.heading_deg),
            rig,
            sigma_disparity_px,
        )
        results[d] = summary
    if per_vehicle:
        results["vehicles"] = [
            {
                "frame": frame_id,
                "pred_row": pred_row,
                "ref_row": ref_row,
                "distance_m": float(matched.distance[i]),
                "position_error_m": float(matched.position[i]),
                "heading_error_deg": float(matched.heading_deg[i]),
                "velodyne_rmse_m": matched.velodyne_rmse[i],
                "pred_type": matched.types[i][0],
                "ref_type": matched.types[i][1],
                **{d: bool(matched.in_level[d][i]) for d in DIFFICULTIES},
            }
            for i, (frame_id, pred_row, ref_row) in enumerate(matched.rows)
        ]
    results["settings"] = {
        "frames": len(pairs),
        "match_iou": match_iou,
        "match_types": list(MATCH_TYPES),
        "pose_types": list(pose_types),
        "position_error": "Euclidean error of label locations in the camera x-z plane",
        "heading_error": "|wrap(rotation_y_pred - rotation_y_ref)| in degrees",
        "detection": "KITTI devkit AP/AOS, class Car; ap, aos, os, ap_bev, ap_3d per "
        "difficulty: IoU > 0.7, 40 recall positions; devkit: every block of the devkit's "
        "printout (R11 and R40, overlaps 0.7/0.7/0.7 and 0.7/0.5/0.5)",
        "sigma_disparity_px": sigma_disparity_px,
        "rig_for_depth_sigma": None if rig is None else {"fx": rig.fx, "baseline_m": rig.baseline},
        "velodyne": velodyne,
        "box_margin_m": box_margin_m,
        "percentages": "t*, theta*, recall, type_top*, ap, aos, os are percent",
    }
    return results


def _velodyne_rmse(pair: FramePair, matches, box_margin_m: float) -> list[float | None]:
    if pair.velodyne_path is None or pair.calib is None:
        return [None] * len(matches)
    points = None
    values: list[float | None] = []
    for pred_row, ref_row in matches:
        mesh_path = _find_mesh(pair.mesh_dir, pair.frame_id, pred_row)
        if mesh_path is None:
            values.append(None)
            continue
        if points is None:
            points = pair.calib.velodyne_to_cam0(read_velodyne(pair.velodyne_path))
        vertices, faces = _load_mesh(mesh_path)
        pred, ref = pair.predictions[pred_row], pair.references[ref_row]
        rmse, _ = velodyne_surface_rmse(
            points,
            ref.location,
            ref.rotation_y,
            ref.dimensions,
            pred.location,
            pred.rotation_y,
            vertices,
            faces,
            box_margin_m,
        )
        values.append(rmse)
    return values


def evaluate_folder(
    pred_dir: str | Path, gt_root: str | Path, frames=None, missing: str = "miss", **kwargs
) -> dict:
    """:func:`load_pairs` then :func:`evaluate_pairs`; ``results["missing_predictions"]`` lists
    the reference frames that had no prediction file (evaluated as all misses)."""
    pairs, absent = _load_pairs(pred_dir, gt_root, frames, missing)
    results = evaluate_pairs(pairs, **kwargs)
    results["missing_predictions"] = absent
    return results
