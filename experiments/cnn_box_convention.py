"""Diagnostic: `vehrecon reconstruct` with the CNN cropped at each car's keypoint-extent box.

The crop renderer that trains the CNN boxes the ASM surface, which spans the keypoints; the
``labels`` detector (and KITTI's labels) give the visible silhouette, which also holds the
wheels below the lowest keypoints, mirrors and roof: on the held-out benchmark the label box is
1.02 x 1.17 (width x height) the box of the projected true keypoints
(``experiments/cnn_on_scenes.py``). A CNN that learned "the keypoints fill the crop" then draws its
keypoint and wireframe maps too large, and the image terms pull the model towards the camera.
This script tests that: it runs ``vehrecon reconstruct`` unchanged except that the CNN's left
and right crops (and so the boxes its heatmaps cover) are the boxes of the car's true projected
keypoints (P2 and P3 of the frame's calibration), clipped to the image. The true keypoints come
from ``training/vehicles/<id>.json`` of a root written by ``vehrecon synth``, so this is an
oracle experiment, not a method. Detections are matched to vehicles by their label box (exact).

    python experiments/cnn_box_convention.py reconstruct --root /tmp/b/bench --out /tmp/wkb \\
        --detector labels --config w_only.toml --asm /tmp/b/asm_learn.npz \\
        --cnn-weights vehrecon_jax/assets/cnn_narrow_cad_learn --frames 000000,000001

Every argument is passed to ``vehrecon``; ``--root`` must be a synth root and ``--detector``
``labels``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cnn_on_scenes import project  # noqa: E402

from vehrecon_jax import cli  # noqa: E402
from vehrecon_jax.cnn import infer  # noqa: E402
from vehrecon_jax.data.kitti import read_calib  # noqa: E402


def keypoint_boxes(root: Path) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]]]:
    """Label boxes (N, 4) of every labelled vehicle and their (left, right) keypoint boxes."""
    training = root / "training" if (root / "training").is_dir() else root
    label_boxes, boxes = [], []
    for path in sorted((training / "vehicles").glob("*.json")):
        calib = read_calib(training / "calib" / f"{path.stem}.txt")
        for vehicle in json.loads(path.read_text())["vehicles"]:
            if vehicle["bbox_visible"] is None or vehicle["label_row"] is None:
                continue
            points = np.asarray(vehicle["keypoints_cam0"], dtype=np.float64)
            pair = []
            for projection in (calib.P2, calib.P3):
                uv = project(points, projection)
                pair.append(np.concatenate([uv.min(axis=0), uv.max(axis=0)]))
            label_boxes.append(np.asarray(vehicle["bbox_visible"], dtype=np.float64))
            boxes.append(tuple(pair))
    if not boxes:
        raise SystemExit(f"{training / 'vehicles'}: no labelled vehicles (a synth root?)")
    return np.stack(label_boxes), boxes


def main(argv: list[str]) -> int:
    if "--root" not in argv:
        raise SystemExit("need --root (a root written by vehrecon synth)")
    label_boxes, boxes = keypoint_boxes(Path(argv[argv.index("--root") + 1]))
    original = infer.CNNPredictor.predict

    def predict(self, left, right, boxes_left, boxes_right, heatmap_size=None):
        if len(boxes_left) == 0:
            return original(self, left, right, boxes_left, boxes_right, heatmap_size)
        height, width = left.shape[:2]
        new_left, new_right = [], []
        for box in np.asarray(boxes_left, dtype=np.float64):
            distance = np.abs(label_boxes - box).sum(axis=1)
            i = int(np.argmin(distance))
            if distance[i] > 1.0:
                raise SystemExit(f"detection box {box} is no label box (--detector labels?)")
            for out, keypoint_box in zip((new_left, new_right), boxes[i], strict=True):
                clipped = keypoint_box.copy()
                clipped[[0, 2]] = np.clip(clipped[[0, 2]], -0.5, width - 0.5)
                clipped[[1, 3]] = np.clip(clipped[[1, 3]], -0.5, height - 0.5)
                out.append(clipped)
        return original(self, left, right, np.stack(new_left), np.stack(new_right), heatmap_size)

    infer.CNNPredictor.predict = predict
    return cli.main(argv)


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
