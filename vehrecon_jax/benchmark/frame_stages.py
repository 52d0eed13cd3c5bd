"""The front of a frame's pipeline timed by stage (issues 17 and 21): stereo and scene layout,
then the stereo detector with and without its learned verifiers.

Frames are rendered by the embedded default (:func:`vehrecon_jax.demo.make_demo_dataset`,
template vehicles; nothing read from ``../shared``) into a temporary folder, so the figures are
of KITTI-size images (1242 x 375) on this machine and nothing else. Per frame and stage the
median of ``repeats`` calls is taken; the stage's figure is the median over frames (and the
maximum, for the issue's per-frame bound).

With a config, each frame is also reconstructed whole, cold then warm (``reconstruct``: the
pipeline's own stage timings per frame, ``scene_layout_s``, ``detection_s``, ``cnn_s``,
``inference_s``, and ``total_s``; ``warm_median``; ``vehicles`` fitted per frame; ``load_s``
for the shape model and CNN).

Keys (under ``frame``): ``frames``, ``repeats``, ``image_shape``, ``scene_layout_s``
(disparity, points, ground, free space: :func:`vehrecon_jax.pipeline.stages.frame_layout`),
``detection_s.stereo`` (the default detector), ``detection_s.stereo_verified`` (the rules the
shipped verifier was learned with, and the verifier) and ``detection_s.stereo_appearance`` (the
rules the shipped appearance verifier was learned with, the vehicles' points, a one-crop pass of
the shipped CNN and the verifier: ``experiments/configs/detector/appearance.toml``), each
``{"median", "max", "per_frame"}``, and ``detections`` (counts per detector over the frames).
"""

from __future__ import annotations

import dataclasses
import functools
import statistics
import tempfile
import time
from pathlib import Path

from vehrecon_jax.benchmark.timing import time_calls
from vehrecon_jax.config import (
    SHIPPED_APPEARANCE_VERIFIER,
    SHIPPED_VERIFIER,
    Config,
    DetectConfig,
)


def _shipped_rules(path, **switch) -> DetectConfig:
    """The ``[detect]`` rules the verifier at ``path`` was learned with (its provenance), with
    ``switch`` (the key that turns it on) set."""
    from vehrecon_jax.detect.verifier import load_verifier

    rules = load_verifier(path).provenance.get("detect_rules", {})
    return dataclasses.replace(DetectConfig(**rules), **switch)


def verified_detect_config() -> DetectConfig:
    """The rules the shipped verifier was learned with, with it on: what
    ``experiments/configs/detector/verified.toml`` sets."""
    return _shipped_rules(SHIPPED_VERIFIER, verifier="shipped")


def appearance_detect_config() -> DetectConfig:
    """The rules the shipped appearance verifier was learned with, with it and the shipped box
    correction on: what ``experiments/configs/detector/appearance.toml`` sets."""
    return _shipped_rules(
        SHIPPED_APPEARANCE_VERIFIER, appearance_verifier="shipped", box_correction="shipped"
    )


def _appearance_detection(reconstructor, layout, rig, left, right) -> list:
    """The detector stage of ``reconstructor`` (its ``[detect]`` with the appearance verifier):
    clusters, points, a one-crop CNN pass, the verifier."""
    detections = reconstructor.detect(layout, rig)
    return reconstructor.detector_output(left, right, rig, layout, detections)


def _summary(per_frame: list[float]) -> dict:
    return {"median": statistics.median(per_frame), "max": max(per_frame), "per_frame": per_frame}


def _reconstruct_timings(frames_data, config: Config, seed: int) -> dict:
    """Each frame reconstructed twice by the ``config``'s pipeline: cold (the first call in this
    process for its shapes: the first frame also loads the shape model and CNN and compiles the
    energy and sampler for its bucket) and warm (the same call again). Returns per-frame stage
    timings (``FrameResult.timings`` and ``total_s``) of both, and the vehicles fitted."""
    from vehrecon_jax.pipeline import reconstructor_for
    from vehrecon_jax.runs.frames import frame_key

    cold, warm, vehicles = [], [], []
    started = time.perf_counter()
    reconstructor = reconstructor_for(config)
    load_s = time.perf_counter() - started
    for frame_id, left, right, calib in frames_data:
        for runs in (cold, warm):
            started = time.perf_counter()
            result = reconstructor.reconstruct_frame(
                left, right, calib, key=frame_key(seed, frame_id)
            )
            runs.append(dict(result.timings, total_s=time.perf_counter() - started))
        vehicles.append(len(result.estimates))

    def by_stage(runs):
        return {stage: [r[stage] for r in runs] for stage in runs[0]}

    warm_stages = by_stage(warm)
    return {
        "variant": config.energy.variant,
        "cnn": config.cnn.weights or "none",
        "n_particles": config.sampler.n_particles,
        "n_iterations": config.sampler.n_iterations,
        "refine": config.sampler.refine,
        "load_s": load_s,
        "vehicles": vehicles,
        "cold": by_stage(cold),
        "warm": warm_stages,
        "warm_median": {stage: statistics.median(v) for stage, v in warm_stages.items()},
    }


def bench_frame_stages(
    frames: int = 3, repeats: int = 3, seed: int = 0, reconstruct: Config | None = None
) -> dict:
    """Times scene layout and detection on ``frames`` rendered frames (see the module doc);
    with ``reconstruct`` (a config) also the whole frame, cold and warm, under ``reconstruct``."""
    from vehrecon_jax.data.kitti import KittiDataset
    from vehrecon_jax.demo import make_demo_dataset
    from vehrecon_jax.pipeline import reconstructor_for, stages

    if frames < 1 or repeats < 1:
        raise ValueError("need frames >= 1 and repeats >= 1")
    config = Config()
    detectors = {"stereo": config.detect, "stereo_verified": verified_detect_config()}
    # the appearance verifier reads the CNN: its stage runs through a reconstructor (shape model
    # and CNN loaded here, not timed; the first call per frame compiles the CNN's batch size and
    # is not timed either)
    appearance = reconstructor_for(dataclasses.replace(config, detect=appearance_detect_config()))
    names = (*detectors, "stereo_appearance")
    layout_s, detect_s, counts = [], {name: [] for name in names}, dict.fromkeys(names, 0)
    frames_data = []
    with tempfile.TemporaryDirectory(prefix="vehrecon_bench_frames_") as folder:
        make_demo_dataset(Path(folder), frames=frames, seed=seed)
        for frame in KittiDataset(Path(folder)).frames():
            left, right = frame.load_stereo()
            calib = frame.load_calib()
            rig = calib.rig
            frames_data.append((frame.id, left, right, calib))
            timing = time_calls(
                functools.partial(stages.frame_layout, left, right, rig, config), repeats, warmup=0
            )
            layout = timing.output
            layout_s.append(timing.seconds)
            for name, detect in detectors.items():
                call = functools.partial(
                    stages.detect, layout, rig, detect, None, image_shape=left.shape[:2]
                )
                timing = time_calls(call, repeats, warmup=0)
                detect_s[name].append(timing.seconds)
                counts[name] += len(timing.output)
            call = functools.partial(_appearance_detection, appearance, layout, rig, left, right)
            timing = time_calls(call, repeats, warmup=1)
            detect_s["stereo_appearance"].append(timing.seconds)
            counts["stereo_appearance"] += len(timing.output)
    results = {
        "frames": frames,
        "repeats": repeats,
        "image_shape": list(left.shape[:2]),
        "scene_layout_s": _summary(layout_s),
        "detection_s": {name: _summary(values) for name, values in detect_s.items()},
        "detections": counts,
    }
    if reconstruct is not None:
        results["reconstruct"] = _reconstruct_timings(frames_data, reconstruct, seed)
    return results
