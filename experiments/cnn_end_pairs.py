"""Does a CNN tell a vehicle's two ends apart? Its viewpoint on crop pairs that differ in the end.

Two folders of ``vehrecon scene-crops`` with the same seed, meshes and settings, the second
rendered with ``--turn-around`` (every vehicle turned round in place): the same frames, each
vehicle seen from its other end at the same place, size and light. Crops of one frame are
paired in order when both folders hold the same number of crops of that frame and their
distances agree (a turned vehicle may change its own visibility or another's; such frames are
left out). For every pair the network's most likely viewpoint is read on both crops (one crop
each, the label box; no test-time crops). Reported, all and by the end the camera sees in the
first folder (front / rear / side, :func:`end_seen` of ``experiments/cnn_on_scenes.py``: within
30 deg of 0 or 180), also beyond 25 m:

- ``front_back`` the share of crops whose viewpoint is more than 90 deg from the truth;
- ``end_blind`` the share of pairs for which the network's two viewpoints lie within 90 deg of
  each other although the truths are 180 deg apart: it reads both ends the same (at least one of
  the two is then wrong by more than 90 deg); the failure of the demo's 33.1 m car
  (docs/results.md, Part 0l);
- ``vp22_5`` the share within 22.5 deg.

    python experiments/cnn_end_pairs.py --plain /tmp/val_cad --turned /tmp/val_cad_turned \\
        --weights vehrecon_jax/assets/cnn_narrow_scene_templates --json /tmp/end_pairs.json
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from cnn_on_scenes import FAR_M  # noqa: E402
from cnn_on_scenes import end_seen as end_seen_of  # noqa: E402

from vehrecon_jax.cnn.metrics import angular_error  # noqa: E402


def end_seen(viewpoint_deg) -> np.ndarray:
    """(N,) "front" / "rear" / "side" of true viewpoints in degrees (0: the front faces the
    camera): :func:`cnn_on_scenes.end_seen` of each."""
    return np.array([end_seen_of(v) for v in np.ravel(viewpoint_deg)], dtype=object)


def angular_difference_deg(a, b) -> np.ndarray:
    """|a - b| wrapped to [0, 180], angles in radians, result in degrees."""
    return np.degrees(angular_error(np.asarray(a, np.float64), np.asarray(b, np.float64)))


def pair_indices(plain: dict, turned: dict) -> tuple[np.ndarray, np.ndarray]:
    """Indices (i, j) of the paired crops: per frame held by both with equal crop counts and
    distances (to 1 mm), in the folders' order; other frames are left out."""
    first, second = [], []
    for frame in np.intersect1d(plain["frame"], turned["frame"]):
        i = np.flatnonzero(plain["frame"] == frame)
        j = np.flatnonzero(turned["frame"] == frame)
        if len(i) != len(j):
            continue
        if not np.allclose(plain["distance_m"][i], turned["distance_m"][j], atol=1e-3):
            continue
        first.append(i)
        second.append(j)
    if not first:
        return np.zeros(0, int), np.zeros(0, int)
    return np.concatenate(first), np.concatenate(second)


def pair_figures(mode_a, mode_b, truth_a, truth_b) -> dict:
    """Figures of pairs: predicted modes and truths (radians) of both crops of each pair."""
    n = len(mode_a)
    if n == 0:
        return {"pairs": 0}
    err_a, err_b = angular_difference_deg(mode_a, truth_a), angular_difference_deg(mode_b, truth_b)
    errors = np.concatenate([err_a, err_b])
    return {
        "pairs": int(n),
        "front_back": float(np.mean(errors > 90.0)),
        "end_blind": float(np.mean(angular_difference_deg(mode_a, mode_b) < 90.0)),
        "vp22_5": float(np.mean(errors <= 22.5)),
    }


def summarise(mode_a, mode_b, truth_a, truth_b, distance_m) -> dict:
    """:func:`pair_figures` of all pairs and by the end seen in the first crop, all and far."""
    ends = end_seen(np.degrees(truth_a))
    far = np.asarray(distance_m) > FAR_M
    out = {"all": pair_figures(mode_a, mode_b, truth_a, truth_b)}
    for end in ("front", "rear", "side"):
        for label, keep in ((end, ends == end), (f"{end} beyond {FAR_M:g} m", (ends == end) & far)):
            out[label] = pair_figures(mode_a[keep], mode_b[keep], truth_a[keep], truth_b[keep])
    return out


def predicted_modes(predictor, images: np.ndarray) -> np.ndarray:
    """(N,) most likely viewpoint (radians) of (N, S, S, 3) uint8 crops."""
    from vehrecon_jax.cnn.model import viewpoint_bin_centres

    _, probs, _ = predictor.run_crops(images.astype(np.float32) / 255.0)
    return np.asarray(viewpoint_bin_centres(probs.shape[-1]))[np.argmax(probs, axis=-1)]


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--plain", type=Path, required=True, help="scene-crops folder")
    parser.add_argument("--turned", type=Path, required=True, help="its --turn-around twin")
    parser.add_argument("--weights", type=Path, nargs="+", required=True, help="CNN weights")
    parser.add_argument("--json", type=Path, required=True, help="output JSON")
    args = parser.parse_args(argv)

    from vehrecon_jax.cnn.infer import CNNPredictor
    from vehrecon_jax.cnn.scene_crops import load_shards, read_manifest
    from vehrecon_jax.data.atomic import atomic_write_text

    manifests = [read_manifest(args.plain), read_manifest(args.turned)]
    settings = [dict(m["settings"]) for m in manifests]
    turns = [s.pop("turn_around", False) for s in settings]
    if turns != [False, True]:
        raise SystemExit(f"--plain must be rendered without --turn-around, --turned with: {turns}")
    for key in ("seed", "cad_models", "template_seed"):
        if manifests[0].get(key) != manifests[1].get(key):
            raise SystemExit(f"the two folders differ in {key}: not twins")
    if settings[0] != settings[1]:
        raise SystemExit("the two folders' settings differ beyond turn_around: not twins")
    plain, turned = load_shards(args.plain), load_shards(args.turned)
    i, j = pair_indices(plain, turned)
    if len(i) == 0:
        raise SystemExit("no frame pairs: the folders share no frame with the same crops")
    result = {
        "plain": str(args.plain),
        "turned": str(args.turned),
        "crops": [int(len(plain["images"])), int(len(turned["images"]))],
        "pairs": int(len(i)),
        "weights": {},
    }
    for weights in args.weights:
        predictor = CNNPredictor.from_weights(weights)
        mode_a = predicted_modes(predictor, plain["images"][i])
        mode_b = predicted_modes(predictor, turned["images"][j])
        result["weights"][str(weights)] = summarise(
            mode_a, mode_b, plain["viewpoint"][i], turned["viewpoint"][j], plain["distance_m"][i]
        )
        figures = result["weights"][str(weights)]
        print(
            f"{weights}: "
            + "; ".join(
                f"{k} n={v['pairs']} fb {100 * v.get('front_back', 0):.1f} % "
                f"blind {100 * v.get('end_blind', 0):.1f} %"
                for k, v in figures.items()
            )
        )
    atomic_write_text(args.json, json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
