"""How good is a CNN on the crops of a rendered benchmark it is applied to (not on its own renders)?

For every labelled vehicle of a root written by ``vehrecon synth`` (its
``training/vehicles/<id>.json`` hold the true pose, type and keypoints), the left image is
cropped at the vehicle's label box (the visible silhouette, as the ``labels`` detector gives it)
and the CNN is run on the crop. Reported, also per distance bin:

- viewpoint: the error of the most likely viewpoint against the true one
  (:func:`~vehrecon_jax.geometry.viewpoint.viewpoint_azimuth` of the true state): share within
  22.5 deg, share beyond 157.5 deg (front and back confused) and the median;
- type: top-1 accuracy against the rendered mesh's type;
- keypoints: PCK@0.1, the share of the visible appearance keypoints whose heatmap maximum lies
  within 0.1 of the larger box side of the true projected keypoint (the metric of
  ``vehrecon eval-cnn``); visible = inside the box and no farther than 0.1 m + 1 % behind the
  surface that the frame's ground-truth disparity (``disp_occ_0``) shows at its pixel (the
  scene-crop rule, :mod:`vehrecon_jax.cnn.scene_crops`); and for the keypoints whose heatmap
  peak exceeds ``--peak`` (default 0.3), the distance of the peak from the true projected
  keypoint, as a fraction of the box width (median), and how many keypoints have such a peak;
- with ``--test-time``: viewpoint and type averaged over the default test-time crops of
  :mod:`vehrecon_jax.cnn.test_time` around the label box (as the pipeline runs the network);
- box convention: the ratio of the label box to the box of the true projected keypoints (the
  ASM's surface spans its keypoints; the crop renderer that trains the CNN boxes that surface),
  width and height, medians over untruncated, unoccluded vehicles.

    python experiments/cnn_on_scenes.py --root /tmp/b/bench \\
        --weights vehrecon_jax/assets/cnn_narrow_cad_learn --json /tmp/cnn_on_scenes.json
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import sys
from pathlib import Path

import cv2
import numpy as np

from vehrecon_jax.cnn.crops import crop_sample_grid, pixel_range_box
from vehrecon_jax.cnn.infer import CNNPredictor
from vehrecon_jax.cnn.test_time import TestTimeAugmentation
from vehrecon_jax.cnn.training_data import inside_box, zbuffer_visible
from vehrecon_jax.config import CNNConfig
from vehrecon_jax.data.atomic import atomic_write_text
from vehrecon_jax.data.kitti import read_calib, read_disparity_png
from vehrecon_jax.eval.pose import DISTANCE_BINS_M
from vehrecon_jax.geometry.viewpoint import viewpoint_azimuth
from vehrecon_jax.shape.topology import APPEARANCE
from vehrecon_jax.stereo.disparity import compute_disparity


def angular_error_deg(a, b) -> float:
    return float(np.degrees(np.abs((a - b + np.pi) % (2 * np.pi) - np.pi)))


def project(points_cam0: np.ndarray, projection: np.ndarray) -> np.ndarray:
    h = np.c_[points_cam0, np.ones(len(points_cam0))] @ projection.T
    return h[:, :2] / h[:, 2:]


def peak_positions(heatmaps: np.ndarray, box) -> tuple[np.ndarray, np.ndarray]:
    """(C, 2) image positions of each channel's maximum and (C,) the maxima; heatmaps (S, S, C)."""
    size = heatmaps.shape[0]
    us, vs = crop_sample_grid(box, size)
    flat = heatmaps.reshape(-1, heatmaps.shape[-1])
    index = flat.argmax(axis=0)
    return np.stack([us[index % size], vs[index // size]], axis=1), flat.max(axis=0)


def keypoint_visibility(points_c: np.ndarray, uv: np.ndarray, depth: np.ndarray, box) -> np.ndarray:
    """(K,) bool: inside ``box`` and not behind the surface at the keypoint's own pixel (the
    scene-crop rule, :func:`~vehrecon_jax.cnn.training_data.zbuffer_visible`)."""
    return zbuffer_visible(points_c, uv, depth, neighbourhood=0) & inside_box(uv, box)


#: How near (deg) the true viewpoint must be to 0 (front seen) or 180 (rear seen) to count as
#: an end-on view in :func:`end_seen`.
END_ON_DEG = 30.0
#: Distance [m] beyond which an end-on view counts as far in the by-end-seen summary.
FAR_M = 25.0


def end_seen(viewpoint_deg: float) -> str:
    """ "front" if the true viewpoint (deg; 0 = the vehicle's front faces the camera) is within
    :data:`END_ON_DEG` of 0, "rear" if within it of 180, else "side"."""
    v = float(viewpoint_deg) % 360.0
    if min(v, 360.0 - v) < END_ON_DEG:
        return "front"
    if abs(v - 180.0) < END_ON_DEG:
        return "rear"
    return "side"


def by_end_seen(records: list[dict]) -> dict:
    """:func:`summary` of the records by the end the camera sees, all and beyond :data:`FAR_M`
    (front/back confusions gather at far end-on views; docs/results.md, Part 0l)."""
    out = {}
    for end in ("front", "rear", "side"):
        of_end = [r for r in records if end_seen(r["true_viewpoint_deg"]) == end]
        out[end] = summary(of_end)
        out[f"{end} beyond {FAR_M:g} m"] = summary([r for r in of_end if r["distance_m"] > FAR_M])
    return out


def vehicle_records(root: Path, cnn: CNNPredictor, peak: float) -> list[dict]:
    training = root / "training"
    folder = training / "vehicles"
    if not folder.is_dir():
        raise SystemExit(f"{folder}: not found (a root written by `vehrecon synth`?)")
    records = []
    for path in sorted(folder.glob("*.json")):
        frame = path.stem
        calib = read_calib(training / "calib" / f"{frame}.txt")
        image = cv2.imread(str(training / "image_2" / f"{frame}.png"))
        if image is None:
            raise SystemExit(f"{training / 'image_2' / f'{frame}.png'}: cannot read")
        image = cv2.cvtColor(image, cv2.COLOR_BGR2RGB)
        disparity = read_disparity_png(training / "disp_occ_0" / f"{frame}.png")
        rig = calib.rig
        stereo = None
        if cnn.needs_disparity:  # the depth channel from the pipeline's own matcher, not disp_occ_0
            right = cv2.cvtColor(
                cv2.imread(str(training / "image_3" / f"{frame}.png")), cv2.COLOR_BGR2RGB
            )
            stereo = compute_disparity(image, right)
        with np.errstate(divide="ignore"):
            depth = np.where(disparity > 0, rig.fx * rig.baseline / disparity, np.inf)
        for vehicle in json.loads(path.read_text())["vehicles"]:
            if vehicle["bbox_visible"] is None or vehicle["label_row"] is None:
                continue
            b = [int(x) for x in vehicle["bbox_visible"]]
            box = pixel_range_box(b[0], b[1], b[2] + 1, b[3] + 1)
            inputs = cnn.input_crops(image, [box], stereo, rig.fx * rig.baseline)
            heat, viewpoint, types = cnn.run_crops(inputs)
            if cnn.test_time.active:  # the distributions the pipeline uses (heatmaps unchanged)
                (p,) = cnn.predict(image, image, [box], [box], None, stereo, rig.fx * rig.baseline)
                viewpoint, types = p.viewpoint_probs[None], p.type_probs[None]
            mode = (np.argmax(viewpoint[0]) + 0.5) * 2 * np.pi / viewpoint.shape[-1]
            t = np.asarray(vehicle["translation_g"], dtype=np.float64)
            truth = float(viewpoint_azimuth(t, float(vehicle["heading_g"])))
            keypoints = np.asarray(vehicle["keypoints_cam0"], dtype=np.float64)
            uv_all = project(keypoints, calib.P2)
            uv = uv_all[APPEARANCE]
            positions, maxima = peak_positions(heat[0][..., : len(APPEARANCE)], box)
            strong = maxima > peak
            width = box[2] - box[0]
            visible = keypoint_visibility(
                keypoints[APPEARANCE] + np.asarray(rig.offset), uv, depth, box
            )
            near = np.linalg.norm(positions - uv, axis=1) <= 0.1 * max(width, box[3] - box[1])
            record = {
                "frame": frame,
                "label_row": int(vehicle["label_row"]),
                "distance_m": float(np.hypot(*t)),
                "viewpoint_error_deg": angular_error_deg(mode, truth),
                "true_viewpoint_deg": float(np.degrees(truth) % 360.0),
                "type_correct": cnn.type_names[int(np.argmax(types[0]))] == vehicle["type"],
                "strong_peaks": int(strong.sum()),
                "pck_correct": int(np.sum(near & visible)),
                "pck_total": int(np.sum(visible)),
                "peak_error_box": (
                    float(np.median(np.linalg.norm(positions[strong] - uv[strong], axis=1)) / width)
                    if strong.any()
                    else None
                ),
            }
            if float(vehicle["truncation"]) == 0 and float(vehicle["occluded_fraction"]) < 0.01:
                extent = uv_all.max(axis=0) - uv_all.min(axis=0)
                record["box_over_keypoint_extent_wh"] = [
                    (b[2] - b[0] + 1) / extent[0],
                    (b[3] - b[1] + 1) / extent[1],
                ]
            records.append(record)
    return records


def summary(records: list[dict]) -> dict:
    if not records:
        return {"n": 0}
    errors = np.array([r["viewpoint_error_deg"] for r in records])
    peaks = [r["peak_error_box"] for r in records if r["peak_error_box"] is not None]
    ratios = np.array(
        [r["box_over_keypoint_extent_wh"] for r in records if "box_over_keypoint_extent_wh" in r]
    )
    return {
        "n": len(records),
        "viewpoint_within_22_5_pct": 100 * float(np.mean(errors < 22.5)),
        "viewpoint_front_back_pct": 100 * float(np.mean(errors > 157.5)),
        "viewpoint_median_error_deg": float(np.median(errors)),
        "type_top1_pct": 100 * float(np.mean([r["type_correct"] for r in records])),
        "keypoint_pck_0_1_pct": 100
        * sum(r["pck_correct"] for r in records)
        / max(sum(r["pck_total"] for r in records), 1),
        "visible_keypoints_per_vehicle_mean": float(np.mean([r["pck_total"] for r in records])),
        "vehicles_with_strong_peaks_pct": 100 * len(peaks) / len(records),
        "strong_peaks_per_vehicle_mean": float(np.mean([r["strong_peaks"] for r in records])),
        "peak_error_box_median": float(np.median(peaks)) if peaks else None,
        "box_over_keypoint_extent_median_wh": (
            np.median(ratios, axis=0).round(3).tolist() if len(ratios) else None
        ),
        "box_ratio_n": len(ratios),
    }


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, required=True, help="root written by vehrecon synth")
    parser.add_argument("--weights", type=Path, required=True, help="CNN weights folder")
    parser.add_argument("--peak", type=float, default=0.3, help="heatmap peak that counts")
    parser.add_argument("--json", type=Path, help="write the summary and per-vehicle records")
    parser.add_argument(
        "--test-time",
        action="store_true",
        help="viewpoint and type averaged over the package's default test-time crops "
        "([cnn] test_time_*, as the pipeline runs the network); default: the label box only",
    )
    args = parser.parse_args(argv)
    cnn = CNNPredictor.from_weights(args.weights)
    if args.test_time:
        cnn = cnn.with_test_time(TestTimeAugmentation.of_config(CNNConfig()))
    records = vehicle_records(args.root, cnn, args.peak)
    result = {
        "command": " ".join(["python", "experiments/cnn_on_scenes.py", *(argv or sys.argv[1:])]),
        "weights": str(args.weights),
        "test_time": dataclasses.asdict(cnn.test_time),
        "all": summary(records),
        "by_distance": {},
    }
    for lo, hi in ((0.0, DISTANCE_BINS_M[0][0]), *DISTANCE_BINS_M):
        inside = [r for r in records if lo <= r["distance_m"] < hi]
        result["by_distance"][f"{lo:g}-{hi:g} m"] = summary(inside)
    result["by_end_seen"] = by_end_seen(records)
    print(json.dumps({k: result[k] for k in ("all", "by_distance", "by_end_seen")}, indent=1))
    if args.json:
        atomic_write_text(args.json, json.dumps({**result, "vehicles": records}, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
