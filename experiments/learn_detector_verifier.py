"""Learn the stereo detector's verifier (:mod:`vehrecon_jax.detect.verifier`) on rendered
scenes of the learning meshes only (issue 17).

    python experiments/learn_detector_verifier.py --root SCENES [--held-out split.json] \\
        --out vehrecon_jax/assets/detector_verifier.json [--min-precision 0.9] \\
        [--config RULES.toml] [--threshold-root MORE_SCENES] [--drop-features a,b] [--appearance]

Every frame runs the scene layout and the stereo detector without verifier; each detection is a
vehicle when it has a partner among the frame's labelled vehicles at IoU >= 0.5 (the one-to-one
pairing of the pose tables). The logistic regression is fitted on the first frames and its
threshold chosen on the last ``--val-fraction`` of them (and on every frame of
``--threshold-root``, if given): the lowest with the wanted precision there. ``--held-out``
(the ``split.json`` of ``experiments/cad_split.py``) refuses scenes that show a held-out mesh.
``--drop-features`` leaves features out of the regression (the shipped verifier does not read
``box_width_m``: see ``data_cards/detector_verifier.md``). ``--appearance`` adds the CNN's
heatmap peaks on each candidate's crop (:mod:`vehrecon_jax.cnn.appearance`) and makes a verifier
for ``[detect] appearance_verifier`` (applied after the CNN stage; data card
``data_cards/detector_appearance_verifier.md``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import numpy as np
from tqdm import tqdm

from vehrecon_jax.cnn.appearance import APPEARANCE_FEATURES, prediction_appearance
from vehrecon_jax.cnn.test_time import TestTimeAugmentation
from vehrecon_jax.config import load_config
from vehrecon_jax.data.kitti import KittiDataset
from vehrecon_jax.detect.stereo_detector import CLUSTER_FEATURES, detect_vehicles
from vehrecon_jax.detect.verifier import choose_threshold, fit_verifier
from vehrecon_jax.eval.detector import VEHICLE_TYPES
from vehrecon_jax.eval.matching import match_by_iou
from vehrecon_jax.pipeline.cache import load_cnn
from vehrecon_jax.pipeline.frame import Reconstructor
from vehrecon_jax.runs.term_weights import check_split, scene_models
from vehrecon_jax.stereo.scene_layout import scene_layout


def labelled_detections(root: Path, config, frames: int | None, columns, cnn=None):
    """(frame id per row, features (N, F) of ``columns`` of the candidates' features, is_vehicle
    (N,)) of the detector on ``root``. The features are CLUSTER_FEATURES, followed by the CNN's
    APPEARANCE_FEATURES when ``cnn`` (a Reconstructor with a CNN) is given: then only the
    candidates with stereo points (those the frame runs the CNN on; the others are skipped there
    before any verifier) are rows."""
    dataset = KittiDataset(root)
    ids, rows, vehicle = [], [], []
    for frame in tqdm([f for f in dataset.frames() if f.has_labels][:frames], unit="frame"):
        left, right = frame.load_stereo()
        rig = frame.load_calib().rig
        layout = scene_layout(left, right, rig, config.stereo, config.scene)
        detections = detect_vehicles(layout, rig, config.detect)
        labels = [x for x in frame.load_labels() if x.type.lower() in VEHICLE_TYPES]
        boxes = np.array([d.box for d in detections], dtype=np.float64).reshape(-1, 4)
        gt = np.array([x.bbox for x in labels], dtype=np.float64).reshape(-1, 4)
        matched = {d for d, _, _ in match_by_iou(boxes, gt, 0.5)}
        features = {i: list(d.features) for i, d in enumerate(detections)}
        if cnn is not None:
            # the frame's own path: the points, then the CNN on the own boxes
            kept, points, _ = cnn.vehicle_points(layout, detections, left.shape[:2])
            predictions = cnn.predict_cnn(left, right, rig, layout, points)
            features = {
                i: features[i] + list(prediction_appearance(p))
                for i, p in zip(kept, predictions, strict=True)
            }
        for index in sorted(features):
            ids.append(frame.id)
            rows.append(features[index])
            vehicle.append(index in matched)
    width = len(CLUSTER_FEATURES) + (len(APPEARANCE_FEATURES) if cnn is not None else 0)
    features = np.array(rows, dtype=np.float64).reshape(len(vehicle), width)
    return ids, features[:, columns], np.array(vehicle, dtype=bool)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--root", type=Path, required=True, help="rendered learning scenes")
    parser.add_argument("--out", type=Path, required=True, help="the verifier JSON")
    parser.add_argument("--held-out", type=Path, help="split.json: refuse held-out meshes")
    parser.add_argument("--frames", type=int, help="the first N frames (default: all)")
    parser.add_argument("--min-precision", type=float, default=0.9)
    parser.add_argument("--val-fraction", type=float, default=0.25)
    parser.add_argument("--l2", type=float, default=1.0, help="L2 penalty of the weights")
    parser.add_argument(
        "--config", type=Path, help="TOML config (its [detect] rules make the candidates)"
    )
    parser.add_argument(
        "--threshold-root",
        type=Path,
        help="more rendered learning scenes whose detections join the last --val-fraction "
        "frames for choosing the threshold (more frames, a steadier precision)",
    )
    parser.add_argument(
        "--drop-features",
        default="",
        help="comma-separated CLUSTER_FEATURES the verifier must not read (e.g. box_width_m, "
        "which depends on the car's heading to the camera)",
    )
    parser.add_argument(
        "--appearance",
        action="store_true",
        help="also read the CNN's heatmap peaks on each candidate's crop (APPEARANCE_FEATURES; "
        "the config's CNN): a verifier for [detect] appearance_verifier, applied after the CNN",
    )
    args = parser.parse_args(argv)
    available = CLUSTER_FEATURES + (APPEARANCE_FEATURES if args.appearance else ())
    dropped = [n.strip() for n in args.drop_features.split(",") if n.strip()]
    unknown = sorted(set(dropped) - set(available))
    if unknown:
        parser.error(f"--drop-features: unknown {unknown} (known: {', '.join(available)})")
    names = tuple(n for n in available if n not in dropped)
    if not names:
        parser.error("--drop-features: every feature dropped, nothing left to learn from")
    columns = [available.index(n) for n in names]
    if args.held_out is not None:
        check_split(args.root, args.held_out)
        if args.threshold_root is not None:
            check_split(args.threshold_root, args.held_out)
    config = load_config(args.config)
    cnn = None
    if args.appearance:
        if not config.cnn.enabled:
            parser.error("--appearance reads the CNN's heatmaps, but the config turns it off")
        # without the verifier being learned (its asset may not exist yet), and with the own
        # box only: the heatmaps, all the verifier reads, are those of the own box anyway
        cnn = Reconstructor(
            dataclasses.replace(
                config, detect=dataclasses.replace(config.detect, appearance_verifier="")
            ),
            cnn=load_cnn(config).with_test_time(TestTimeAugmentation()),
        )
    ids, features, vehicle = labelled_detections(args.root, config, args.frames, columns, cnn)
    frame_ids = sorted(set(ids))
    n_val = max(1, int(round(args.val_fraction * len(frame_ids))))
    val_frames = set(frame_ids[-n_val:])
    val = np.array([i in val_frames for i in ids])
    models = scene_models(args.root)
    provenance = {
        "command": " ".join(["python", "experiments/learn_detector_verifier.py", *sys.argv[1:]]),
        "root": str(args.root),
        "frames": len(frame_ids),
        "fit_frames": len(frame_ids) - n_val,
        "threshold_frames": n_val,
        "detections": int(len(vehicle)),
        "vehicle_detections": int(vehicle.sum()),
        "cad_models": sorted({m for f in frame_ids for m in models.get(f, [])}),
        "min_precision": args.min_precision,
        "l2": args.l2,
        "dropped_features": dropped,
        "appearance": bool(args.appearance),
        "cnn": (
            {
                "weights": config.cnn.weights,
                "weights_name": Path(config.cnn.weights_path).name,
                "heatmap_size": config.energy.heatmap_size,
            }
            if args.appearance
            else None
        ),
        "detect_rules": {
            k: v
            for k, v in dataclasses.asdict(config.detect).items()
            if k not in ("source", "label_types", "verifier", "appearance_verifier")
        },
    }
    verifier = fit_verifier(features[~val], vehicle[~val], names, args.l2, provenance)
    p_val = verifier.probability(features[val])
    y_val = vehicle[val]
    if args.threshold_root is not None:
        extra_ids, extra, extra_vehicle = labelled_detections(
            args.threshold_root, config, None, columns, cnn
        )
        p_val = np.concatenate([p_val, verifier.probability(extra)])
        y_val = np.concatenate([y_val, extra_vehicle])
        provenance.update(
            threshold_root=str(args.threshold_root),
            threshold_root_frames=len(set(extra_ids)),
            threshold_root_cad_models=sorted(
                {m for f in set(extra_ids) for m in scene_models(args.threshold_root).get(f, [])}
            ),
        )
    threshold = choose_threshold(p_val, y_val, args.min_precision)
    kept = p_val >= threshold
    provenance.update(
        threshold_set={
            "kept": int(kept.sum()),
            "of": int(len(y_val)),
            "precision_before": float(y_val.mean()),
            "precision_after": float(y_val[kept].mean()) if kept.any() else None,
            "vehicles_kept": f"{int((kept & y_val).sum())} of {int(y_val.sum())}",
        }
    )
    verifier = verifier._replace(threshold=threshold, provenance=provenance)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    verifier.save(args.out)
    print(f"threshold {threshold:.3f}: {provenance['threshold_set']}")
    for name, w, w2 in zip(
        names,
        verifier.weights[: len(names)],
        verifier.weights[len(names) :],
        strict=True,
    ):
        print(f"  {name:16s} {w:+.3f} {w2:+.3f}")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
