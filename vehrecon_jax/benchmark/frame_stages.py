"""The front of a frame's pipeline timed by stage (issues 17 and 21): stereo and scene layout,
then the stereo detector with and without its learned verifier.

Frames are rendered by the embedded default (:func:`vehrecon_jax.demo.make_demo_dataset`,
template vehicles; nothing read from ``../shared``) into a temporary folder, so the figures are
of KITTI-size images (1242 x 375) on this machine and nothing else. Per frame and stage the
median of ``repeats`` calls is taken; the stage's figure is the median over frames (and the
maximum, for the issue's per-frame bound).

Keys (under ``frame``): ``frames``, ``repeats``, ``image_shape``, ``scene_layout_s``
(disparity, points, ground, free space: :func:`vehrecon_jax.pipeline.stages.frame_layout`),
``detection_s.stereo`` (the default detector) and ``detection_s.stereo_verified`` (the rules the
shipped verifier was learned with, and the verifier), each ``{"median", "max",
"per_frame"}``, and ``detections`` (counts per detector over the frames).
"""

from __future__ import annotations

import dataclasses
import functools
import statistics
import tempfile
import time
from pathlib import Path

from vehrecon_jax.config import SHIPPED_VERIFIER, Config, DetectConfig


def verified_detect_config() -> DetectConfig:
    """The ``[detect]`` rules the shipped verifier was learned with (its provenance), with it on:
    what ``experiments/configs/detector/verified.toml`` sets."""
    from vehrecon_jax.detect.verifier import load_verifier

    rules = load_verifier(SHIPPED_VERIFIER).provenance.get("detect_rules", {})
    return dataclasses.replace(DetectConfig(**rules), verifier="shipped")


def _median_call(call, repeats: int) -> tuple[float, object]:
    seconds, value = [], None
    for _ in range(repeats):
        started = time.perf_counter()
        value = call()
        seconds.append(time.perf_counter() - started)
    return statistics.median(seconds), value


def _summary(per_frame: list[float]) -> dict:
    return {"median": statistics.median(per_frame), "max": max(per_frame), "per_frame": per_frame}


def bench_frame_stages(frames: int = 3, repeats: int = 3, seed: int = 0) -> dict:
    """Times scene layout and detection on ``frames`` rendered frames (see the module doc)."""
    from vehrecon_jax.data.kitti import KittiDataset
    from vehrecon_jax.demo import make_demo_dataset
    from vehrecon_jax.pipeline import stages

    if frames < 1 or repeats < 1:
        raise ValueError("need frames >= 1 and repeats >= 1")
    config = Config()
    detectors = {"stereo": config.detect, "stereo_verified": verified_detect_config()}
    layout_s, detect_s = [], {name: [] for name in detectors}
    counts = dict.fromkeys(detectors, 0)
    with tempfile.TemporaryDirectory(prefix="vehrecon_bench_frames_") as folder:
        make_demo_dataset(Path(folder), frames=frames, seed=seed)
        for frame in KittiDataset(Path(folder)).frames():
            left, right = frame.load_stereo()
            rig = frame.load_calib().rig
            seconds, layout = _median_call(
                functools.partial(stages.frame_layout, left, right, rig, config), repeats
            )
            layout_s.append(seconds)
            for name, detect in detectors.items():
                call = functools.partial(
                    stages.detect, layout, rig, detect, None, image_shape=left.shape[:2]
                )
                seconds, found = _median_call(call, repeats)
                detect_s[name].append(seconds)
                counts[name] += len(found)
    return {
        "frames": frames,
        "repeats": repeats,
        "image_shape": list(left.shape[:2]),
        "scene_layout_s": _summary(layout_s),
        "detection_s": {name: _summary(values) for name, values in detect_s.items()},
        "detections": counts,
    }
