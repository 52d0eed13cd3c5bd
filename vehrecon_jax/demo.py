"""The embedded default: rendered stereo frames of procedurally generated vehicles, and a demo run.

Nothing here reads ``../shared``. The vehicles are template vehicles (the parametric generator of
:mod:`vehrecon_jax.shape.templates`, drawn with a seed the shipped shape model was *not* learned
from) rendered by :mod:`vehrecon_jax.synth` into KITTI-layout frames with ground truth. The demo
then runs the full pipeline (stereo matching, ground plane, free space, stereo detector, SMC) on
those frames, evaluates against the ground-truth labels and writes pictures.

This is a smoke test of the whole method on data the code makes itself, not an accuracy claim:
template vehicles come from the same family as the default shape model. Accuracy is measured on
scenes rendered from real CAD meshes held out of learning (``experiments/``, the evaluation docs).
"""

from __future__ import annotations

import json
import logging
import time
from pathlib import Path

from vehrecon_jax.data.atomic import atomic_write_text

log = logging.getLogger(__name__)

#: Exemplar seed of the demo's vehicles (the shipped template ASM is learned from seed 0).
DEMO_VEHICLE_SEED = 12345


def template_vehicle_library(seed: int = DEMO_VEHICLE_SEED, parts: str = "geometric"):
    """Renderable template vehicles of ``template_exemplars(seed)`` (36), the demo's by default
    (``parts``: :data:`vehrecon_jax.synth.TEMPLATE_PARTS`)."""
    from vehrecon_jax.synth.vehicles import template_vehicle_library as library

    return library(seed, parts)


def make_demo_dataset(
    out: str | Path,
    frames: int = 3,
    seed: int = 0,
    min_vehicles: int = 2,
    max_vehicles: int = 4,
    light_layout: str = "one_colour",
    turn_around: bool = False,
    template_parts: str = "geometric",
) -> Path:
    """Renders ``frames`` KITTI-layout frames of template vehicles into ``out/training``
    (``light_layout``, ``turn_around``: :class:`~vehrecon_jax.synth.frame.SynthConfig`'s; with
    ``turn_around`` the same scenes with every vehicle turned round in place, for diagnostics;
    ``template_parts``: :data:`vehrecon_jax.synth.TEMPLATE_PARTS`, the same scenes with the
    vehicles' glass and lights labelled otherwise)."""
    from vehrecon_jax.synth.frame import SynthConfig
    from vehrecon_jax.synth.frame_job import FrameJob
    from vehrecon_jax.synth.vehicles import template_keypoints
    from vehrecon_jax.synth.writer import make_folders

    config = SynthConfig(
        min_vehicles=min_vehicles,
        max_vehicles=max_vehicles,
        lidar=True,
        light_layout=light_layout,
        turn_around=turn_around,
    )
    training = make_folders(Path(out))
    # a template vehicle's mesh vertices are its keypoints: exact ground-truth keypoints
    library = template_vehicle_library(parts=template_parts)
    job = FrameJob(library, config, training, seed, template_keypoints)
    for index in range(frames):
        job(index)
    atomic_write_text(
        Path(out) / "synth.json",
        json.dumps(
            {
                "generator": "vehrecon_jax.demo.make_demo_dataset",
                "frames": frames,
                "seed": seed,
                "vehicles": f"template_exemplars(seed={DEMO_VEHICLE_SEED})",
                "light_layout": light_layout,
                "turn_around": turn_around,
                "template_parts": template_parts,
            },
            indent=1,
        ),
    )
    return training


def demo_config(config=None):
    """The demo's config: the package default (the paper's Full energy with the shipped CNN,
    ``[cnn] weights = "shipped"``, its seeds refined: variant ``full_refine``)."""
    from vehrecon_jax.config import load_config

    return config or load_config()


def run_demo(
    out: str | Path,
    frames: int = 3,
    seed: int = 0,
    config=None,
    light_layout: str = "one_colour",
    template_parts: str = "geometric",
) -> dict:
    """Renders the embedded scenes, reconstructs them, evaluates and draws; returns the metrics.

    Writes ``out/scenes/training/...`` (KITTI layout with ground truth),
    ``out/reconstruction/{label_2,json,pictures}`` and ``out/metrics.json``.
    """
    from vehrecon_jax.data.kitti import KittiDataset
    from vehrecon_jax.eval.kitti_results import evaluate_folder
    from vehrecon_jax.eval.tables import markdown_report
    from vehrecon_jax.pipeline import reconstructor_for
    from vehrecon_jax.runs.frames import process_frame

    out = Path(out)
    config = demo_config(config)
    started = time.perf_counter()
    root = make_demo_dataset(
        out / "scenes",
        frames=frames,
        seed=seed,
        light_layout=light_layout,
        template_parts=template_parts,
    )
    log.info("rendered %d frames in %.1f s", frames, time.perf_counter() - started)
    reconstructor = reconstructor_for(config)
    prediction = out / "reconstruction"
    dataset = KittiDataset(root)
    seconds_per_vehicle = {}
    for frame in dataset.frames():
        summary = process_frame(reconstructor, frame, config, prediction, pictures=True)
        log.info(
            "frame %s: %d vehicles in %.1f s", frame.id, summary["vehicles"], summary["seconds"]
        )
        seconds_per_vehicle[frame.id] = summary["seconds"] / max(summary["vehicles"], 1)
    metrics = evaluate_folder(
        prediction, root, velodyne=True, pose_types=("car", "van", "truck"), per_vehicle=True
    )
    atomic_write_text(out / "metrics.json", json.dumps(metrics, indent=2, default=float) + "\n")
    print(vehicle_table(metrics["vehicles"], seconds_per_vehicle))
    print(markdown_report(metrics))
    print(f"\nscenes: {root}\nreconstruction: {prediction}\npictures: {prediction / 'pictures'}")
    return metrics


def vehicle_table(vehicles: list[dict], seconds_per_vehicle: dict[str, float]) -> str:
    """Markdown table, one row per matched vehicle: types, errors against the scene's ground
    truth, distance, and the frame's reconstruction time divided by its vehicles."""
    lines = [
        "### Per vehicle (matched to the ground truth by 2D box IoU)",
        "",
        "| frame | vehicle | type (true) | type (fitted) | distance [m] | position error [m]"
        " | heading error [°] | s per vehicle |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for v in vehicles:
        seconds = seconds_per_vehicle.get(v["frame"], float("nan"))
        lines.append(
            f"| {v['frame']} | {v['ref_row']} | {v['ref_type'] or '-'} | {v['pred_type'] or '-'}"
            f" | {v['distance_m']:.1f} | {v['position_error_m']:.2f}"
            f" | {v['heading_error_deg']:.1f} | {seconds:.1f} |"
        )
    return "\n".join(lines) + "\n"
